"""Per-update latency (and accuracy) of the GTSAM smoother on a simulated run.

Drives the simulator open loop with the config's scripted drive ([run].script),
ideal vision (30 Hz keyframes), feeds every sample to the smoother and prints, per
back-end kind, the median / p95 / p99 / max wall time of one keyframe update
(factor building + GTSAM update + bookkeeping; and the process CPU time of
each, which other processes' load does not inflate) and the L2 RMS of estimate(t) and
of the smoothed keyframes vs truth. Wall times include the machine's load: the
1-minute load average is printed alongside.

    .venv/bin/python experiments/bench_smoother.py [--duration 60] [--lag 2.0]
        [--kinds incremental,batch] [--estimate-depth] [--covariance-every N]
        [--config graphnav/configs/x.toml]

With --covariance-every N, estimate() (called at the ground-truth rate) computes the
newest pose's marginal every N keyframes; that time is in "wall_s" and in the
"cov_*" rows (per estimate() call that computed it), not in the update latencies.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import sys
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
    args = ap.parse_args()
    cfg = gconfig.load(args.config) if args.config else gconfig.from_dict({})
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
