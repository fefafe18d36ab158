"""Per-update latency (and accuracy) of the GTSAM smoother on a simulated run.

Default: the config's scripted drive open loop, ideal vision (30 Hz keyframes); per
back-end kind the median / p95 / p99 / max wall time of one keyframe update (and its
process CPU time, robust to other processes' load), the L2 RMS of estimate(t) and of
the smoothed keyframes vs truth, and the 1-minute load average. With
--covariance-every N the newest pose's marginal is computed every N keyframes (its
time in "wall_s" and the "cov_*" rows, not in the update latencies).

    .venv/bin/python experiments/bench_smoother.py [--duration 60] [--lag 2.0]
        [--kinds incremental,batch] [--estimate-depth] [--covariance-every N]
        [--config graphnav/configs/x.toml]

A/B of two checkouts on the closed loop's own estimator input: --record FILE.pkl
(with --config, --duration) runs the closed loop with the smoother (one OpenCV
thread) and pickles the smoother's arguments and every feed / estimate call;
``PYTHONPATH=CHECKOUT python CHECKOUT/experiments/bench_smoother.py --replay FILE.pkl``
feeds them to fresh smoothers (3 times) and prints the thread CPU time per camera
frame (best of 3), the update latencies and a digest of every estimate (pose, twist,
P_pose): equal digests mean bit-identical estimates.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import math
import os
import pickle
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # this checkout's packages

from graphnav import config as gconfig  # noqa: E402
from graphnav.core.measurements import (  # noqa: E402
    ControlCommand,
    EncoderSample,
    GroundTruthSample,
    GyroSample,
    VisionSample,
)
from graphnav.estimators.smoother import build_smoother  # noqa: E402
from graphnav.sim.runner import command_at as script_command_at  # noqa: E402
from graphnav.sim.world import World  # noqa: E402


def command_at(cfg: gconfig.Config, t_s: float) -> ControlCommand:
    """The scripted command at ``t_s`` (graphnav.sim.runner.command_at; (0, 0) after it)."""
    v_mps, omega_radps, _ = script_command_at(cfg.run.script, t_s)
    return ControlCommand(t_s, v_mps, omega_radps)


def bench(cfg: gconfig.Config) -> dict[str, float]:
    world = World(cfg, render=False)
    sm = build_smoother(cfg)
    step = 1.0 / 30.0
    err2, truth, cov_cpu = [], [], []
    t_wall = time.perf_counter()
    for i in range(int(round(cfg.run.duration_s / step))):
        for s in world.advance((i + 1) * step, command_at(cfg, i * step)):
            if isinstance(s, GroundTruthSample):
                truth.append(s)
                if sm.update_latencies_s:
                    c0 = time.process_time()
                    n_cov = sm._cov_k
                    e = sm.estimate(s.t_s)
                    if sm._cov_k != n_cov:
                        cov_cpu.append(time.process_time() - c0)
                    err2.append((e.x_m - s.x_m) ** 2 + (e.y_m - s.y_m) ** 2)
            elif isinstance(s, EncoderSample | GyroSample | VisionSample):
                sm.feed(s)
    wall = time.perf_counter() - t_wall
    tt = np.array([g.t_s for g in truth])
    xs, ys = np.array([g.x_m for g in truth]), np.array([g.y_m for g in truth])
    sm_err2 = [
        (e.x_m - np.interp(e.t_s, tt, xs)) ** 2 + (e.y_m - np.interp(e.t_s, tt, ys)) ** 2
        for e in sm.smoothed()
        if tt[0] <= e.t_s <= tt[-1]
    ]
    lat = np.array(sm.update_latencies_s) * 1e3
    cpu = np.array(sm.update_cpu_s) * 1e3
    return {
        "cpu_median_ms": float(np.median(cpu)),
        "cpu_p99_ms": float(np.percentile(cpu, 99)),
        "updates": float(len(lat)),
        "median_ms": float(np.median(lat)),
        "p95_ms": float(np.percentile(lat, 95)),
        "p99_ms": float(np.percentile(lat, 99)),
        "max_ms": float(lat.max()),
        "rms_est_mm": 1e3 * math.sqrt(float(np.mean(err2))),
        "rms_smoothed_mm": 1e3 * math.sqrt(float(np.mean(sm_err2))),
        "d_star_m": sm.estimate().d_star_m,
        "cov_calls": float(len(cov_cpu)),
        "cov_cpu_median_ms": 1e3 * float(np.median(cov_cpu)) if cov_cpu else math.nan,
        "wall_s": wall,
    }


def record(cfg: gconfig.Config, duration_s: float, out: Path) -> int:
    """Run the closed loop of ``cfg`` with the smoother for ``duration_s`` and pickle
    its constructor arguments and feed / estimate calls to ``out``; the call count."""
    import cv2

    from graphnav.estimators.smoother.smoother import Smoother
    from graphnav.runtime.closed_loop import run_closed_loop

    calls: list[tuple[str, object]] = []
    init, feed, estimate = Smoother.__init__, Smoother.feed, Smoother.estimate
    args: list[tuple] = []

    def init_rec(self, *a) -> None:
        args.append(a)
        init(self, *a)

    def feed_rec(self, sample) -> None:
        calls.append(("feed", sample))
        feed(self, sample)

    def estimate_rec(self, t_s=None):
        calls.append(("estimate", t_s))
        return estimate(self, t_s)

    Smoother.__init__, Smoother.feed, Smoother.estimate = init_rec, feed_rec, estimate_rec
    cv2.setNumThreads(1)
    cfg = gconfig.override(cfg, "estimator.backend", "smoother")
    with tempfile.TemporaryDirectory(prefix="bench-smoother-") as tmp:
        run_closed_loop(cfg, Path(tmp) / "run", max_duration_s=duration_s, progress=False)
    with out.open("wb") as f:
        pickle.dump({"args": args[0], "calls": calls}, f)
    return len(calls)


def replay(path: Path, repeats: int = 3) -> None:
    """Feed the recorded calls of ``path`` to fresh smoothers; print the figures of the
    module docstring."""
    from graphnav.estimators.smoother.smoother import Smoother

    with path.open("rb") as f:
        rec = pickle.load(f)
    frames = sum(1 for k, x in rec["calls"] if k == "feed" and isinstance(x, VisionSample))
    best, digest, sm = math.inf, "", None
    for _ in range(repeats):
        sm = Smoother(*rec["args"])
        h = hashlib.sha1()
        c0 = time.thread_time()
        for kind, x in rec["calls"]:
            if kind == "feed":
                sm.feed(x)
                continue
            e = sm.estimate(x)
            h.update(np.array([e.x_m, e.y_m, e.theta_rad, e.v_mps, e.omega_radps]).tobytes())
            h.update(np.asarray(e.P_pose, dtype=float).tobytes())
        best = min(best, time.thread_time() - c0)
        digest = h.hexdigest()[:12]
    cpu = np.array(sm.update_cpu_s) * 1e6
    print(
        f"replay {path.name}: {frames} camera frames, {len(cpu)} keyframe updates, "
        f"load avg {os.getloadavg()[0]:.2f}\n"
        f"cpu per frame {1e3 * best / max(frames, 1):.3f} ms (best of {repeats}); "
        f"update cpu median {np.median(cpu):.0f} us, p95 {np.percentile(cpu, 95):.0f} us; "
        f"estimate digest {digest}"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default=None, help="TOML config (default: built-in defaults)")
    ap.add_argument("--duration", type=float, default=60.0, help="simulated seconds")
    ap.add_argument("--lag", type=float, default=2.0, help="smoother lag [s]")
    ap.add_argument("--kinds", default="incremental", help="comma list: incremental,batch")
    ap.add_argument("--estimate-depth", action="store_true", help="unknown d*, start 50 %% off")
    ap.add_argument(
        "--covariance-every",
        type=int,
        default=None,
        help="P_pose every N keyframes (0: never; default: the config's)",
    )
    ap.add_argument("--record", type=Path, help="record the closed loop's smoother calls")
    ap.add_argument("--replay", type=Path, help="time a --record file on this checkout")
    args = ap.parse_args()
    if args.replay:
        return replay(args.replay)
    cfg = gconfig.load(args.config) if args.config else gconfig.from_dict({})
    if args.record:
        n = record(cfg, args.duration, args.record)
        return print(f"wrote {args.record}: {n} calls of {args.duration:g} s of closed loop")
    cfg = gconfig.override(cfg, "vision.mode", "ideal")
    cfg = gconfig.override(cfg, "run.duration_s", args.duration)
    cfg = gconfig.override(cfg, "estimator.smoother.lag_s", args.lag)
    if args.covariance_every is not None:
        cfg = gconfig.override(
            cfg, "estimator.smoother.covariance_every_n_keyframes", args.covariance_every
        )
    if args.estimate_depth:
        cfg = gconfig.override(cfg, "estimator.depth.estimate", True)
        cfg = gconfig.override(cfg, "estimator.depth.initial_m", 1.5 * cfg.world.d_star_m)
    print(
        f"smoother bench: {args.duration:.0f} s sim, lag {args.lag} s, 30 Hz keyframes, "
        f"chunk {cfg.estimator.smoother.marginalize_every_s} s, "
        f"load avg {os.getloadavg()[0]:.2f} on {os.cpu_count()} cpus"
    )
    cols = ["updates", "median_ms", "p95_ms", "p99_ms", "max_ms", "cpu_median_ms"]
    cols += ["cpu_p99_ms", "rms_est_mm", "rms_smoothed_mm", "d_star_m", "wall_s"]
    cols += ["cov_calls", "cov_cpu_median_ms"]
    kinds = args.kinds.split(",")
    rows = {}
    for kind in kinds:
        sp = dataclasses.replace(cfg.estimator.smoother, kind=kind)
        est = dataclasses.replace(cfg.estimator, smoother=sp)
        rows[kind] = bench(dataclasses.replace(cfg, estimator=est))
    print(f"{'metric':<18}" + "".join(f"{k:>14}" for k in kinds))
    for c in cols:
        print(f"{c:<18}" + "".join(f"{rows[k][c]:>14.3f}" for k in kinds))


if __name__ == "__main__":
    main()
