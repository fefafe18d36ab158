"""Time per sample of the paper's EKF vs filterpy's ExtendedKalmanFilter.

Both run the SAME 6-state model (ekf_reference.model: nonlinear unicycle prediction,
true Jacobian, erratum-6 Q, the same H rows and R) on the SAME samples: one 60 s
scripted run of the simulator with ideal vision (graphnav.sim.World; seed 0). The
process is pinned to one core. Printed: median, p95, p99 time per sample [us] per
stream and overall, the ratio filterpy / ekf_reference, and the largest state
difference between the two filters (they implement the same maths).

    .venv/bin/python experiments/bench_ekf.py [--seed 0] [--repeats 3]

``--against TREE`` instead times this checkout's ``Ekf`` and that of another checkout
(its ekf_reference package, this checkout's graphnav) on the same samples in one
process, interleaved, thread CPU per sample (best of ``--repeats``), and says whether
their states and filtered histories are bit for bit the same.

No assertions: a benchmark prints a table (the machine may be shared).
"""

from __future__ import annotations

import argparse
import importlib
import math
import os
import sys
import time
from pathlib import Path

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # this checkout's packages

import graphnav.config as gconfig  # noqa: E402
from ekf_reference.ekf import Ekf  # noqa: E402
from ekf_reference.model import (  # noqa: E402
    encoder_rows,
    gyro_rows,
    motion_jacobian,
    motion_model,
    process_noise,
    rows_to_dense,
    vision_pose_rows,
    vision_velocity_rows,
)
from graphnav.core.measurements import (  # noqa: E402
    ControlCommand,
    EncoderSample,
    GroundTruthSample,
    GyroSample,
)
from graphnav.estimators.ekf import ekf_noise_from_config, ekf_options_from_config  # noqa: E402
from graphnav.sim.runner import command_at  # noqa: E402
from graphnav.sim.world import World  # noqa: E402


def simulate_samples(cfg: gconfig.Config, seed: int) -> list:
    """Estimator samples (no ground truth) of one scripted run, in time order."""
    world = World(cfg, seed, render=False)
    out: list = []
    step, t, k = 1.0 / cfg.sensors.camera.rate_hz, 0.0, 0
    while t < cfg.run.duration_s - 1e-9:
        v, w, end = command_at(cfg.run.script, t)
        k += 1
        t_next = min(k * step, end, cfg.run.duration_s)
        if t_next > t:
            out += [
                s
                for s in world.advance(t_next, ControlCommand(t, v, w))
                if not isinstance(s, GroundTruthSample)
            ]
            t = t_next
    return out


class _FilterpyEkf(ExtendedKalmanFilter):
    """filterpy's EKF with the nonlinear unicycle mean prediction."""

    dt_s = 0.0

    def predict_x(self, u=0) -> None:  # noqa: ARG002 - filterpy's signature
        self.x = motion_model(self.x, self.dt_s)


def run_filterpy(samples: list, noise, opt) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(per-sample ns, final x, final P) of the same model in filterpy."""
    fp = _FilterpyEkf(dim_x=6, dim_z=1)
    ref = Ekf(noise, opt)
    fp.x, fp.P = ref.x, ref.P
    d = opt.d_star_m
    t_prev = opt.t0_s
    times = np.empty(len(samples), dtype=np.int64)

    def residual(z, hx, angle):
        y = z - hx
        for i in angle:
            y[i] = math.remainder(y[i], 2.0 * math.pi)
        return y

    clock = time.perf_counter_ns
    for i, s in enumerate(samples):
        t0 = clock()
        dt = s.t_s - t_prev
        if dt > 0.0:
            fp.dt_s = dt
            fp.F = motion_jacobian(fp.x, dt)
            fp.Q = process_noise(fp.x, dt, noise.q_omega, noise.q_v, noise.q_bias)
            fp.predict()
            t_prev = s.t_s
        x = fp.x
        if isinstance(s, GyroSample):
            rows = gyro_rows(x, s.omega_radps, noise)
        elif isinstance(s, EncoderSample):
            rows = encoder_rows(x, s.omega_radps, s.v_mps, s.dt_s, noise)
        else:
            rows = []
            if s.velocity_valid:
                rows += vision_velocity_rows(x, s.omega_radps, s.v_over_d_per_s, d, noise)
            if s.pose_valid:
                rows += vision_pose_rows(
                    x, s.world_theta_rad, s.world_x_over_d, s.world_y_over_d, d, noise
                )
        if rows:
            z, hx, H, R = rows_to_dense(rows, 6)
            angle = [k for k, r in enumerate(rows) if r.angle]
            fp.update(
                z, HJacobian=lambda _x, H=H: H, Hx=lambda _x, hx=hx: hx, R=R,
                residual=lambda a, b, angle=angle: residual(a, b, angle),
            )  # fmt: skip
            fp.x[0] = math.remainder(fp.x[0], 2.0 * math.pi)
        times[i] = clock() - t0
    return times, fp.x, fp.P


def run_ours(samples: list, noise, opt) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    ekf = Ekf(noise, opt)
    times = np.empty(len(samples), dtype=np.int64)
    clock = time.perf_counter_ns
    for i, s in enumerate(samples):
        t0 = clock()
        ekf.feed(s)
        times[i] = clock() - t0
    return times, ekf.x, ekf.P


def _tree_ekf(tree: Path) -> type:
    """The ``Ekf`` class of checkout ``tree``'s ekf_reference (imported from there under
    its own name, then this checkout's modules put back; graphnav stays this one's)."""

    def ours() -> dict:
        return {k: m for k, m in sys.modules.items() if k.partition(".")[0] == "ekf_reference"}

    saved = ours()
    for k in saved:
        del sys.modules[k]
    sys.path.insert(0, str(tree))
    try:
        return importlib.import_module("ekf_reference.ekf").Ekf
    finally:
        sys.path.remove(str(tree))
        for k in ours():
            del sys.modules[k]
        sys.modules.update(saved)


def _replay_cpu_s(cls: type, samples: list, noise, opt) -> tuple[float, bytes]:
    """Thread CPU [s] of feeding ``samples`` to a new ``cls`` filter, and the bytes of its
    final state and filtered history."""
    ekf = cls(noise, opt)
    c0 = time.thread_time()
    for s in samples:
        ekf.feed(s)
    cpu = time.thread_time() - c0
    hist = [(e.t_s, e.x_m, e.y_m, e.theta_rad, e.v_mps, e.P_pose.tobytes()) for e in ekf.smoothed()]
    return cpu, ekf.x.tobytes() + ekf.P.tobytes() + repr(hist).encode()


def against(tree: Path, samples: list, noise, opt, repeats: int) -> None:
    """The ``--against`` table (module docstring)."""
    classes = {"this": Ekf, "other": _tree_ekf(tree)}
    best = dict.fromkeys(classes, math.inf)
    state = {}
    for _ in range(repeats):
        for name, cls in classes.items():
            cpu, state[name] = _replay_cpu_s(cls, samples, noise, opt)
            best[name] = min(best[name], cpu)
    n = len(samples)
    print(f"{n} samples (60 s scripted run, ideal vision); thread CPU us per sample, best of "
          f"{repeats}, interleaved; load average {os.getloadavg()[0]:.1f}")  # fmt: skip
    print(f"this {1e6 * best['this'] / n:.2f}  other ({tree}) {1e6 * best['other'] / n:.2f}  "
          f"ratio {best['this'] / best['other']:.3f}; state and history bit for bit the same: "
          f"{'yes' if state['this'] == state['other'] else 'NO'}")  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--repeats", type=int, default=3, help="take the fastest repeat per filter")
    ap.add_argument("--against", type=Path, help="another checkout: A/B of the two filters")
    args = ap.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    cfg = gconfig.from_dict({"vision": {"mode": "ideal"}})
    noise, opt = ekf_noise_from_config(cfg), ekf_options_from_config(cfg)
    samples = simulate_samples(cfg, args.seed)
    if args.against is not None:
        against(args.against, samples, noise, opt, args.repeats)
        return
    kinds = np.array([type(s).__name__ for s in samples])
    results = {}
    for name, fn in (("ekf_reference", run_ours), ("filterpy", run_filterpy)):
        best = None
        for _ in range(args.repeats):
            times, x, P = fn(samples, noise, opt)
            if best is None or np.median(times) < np.median(best[0]):
                best = (times, x, P)
        results[name] = best
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"{len(samples)} samples (60 s scripted run, ideal vision, seed {args.seed}); "
          f"1 core; load average {load:.1f}; best of {args.repeats}")  # fmt: skip
    print(f"{'stream':14s} {'n':>6s} | {'ekf_reference us: med':>22s} {'p95':>7s} {'p99':>7s} |"
          f" {'filterpy us: med':>17s} {'p95':>7s} {'p99':>7s} | {'ratio med':>9s}")  # fmt: skip
    for kind in ("GyroSample", "EncoderSample", "VisionSample", "all"):
        m = np.ones(len(samples), bool) if kind == "all" else kinds == kind
        a = results["ekf_reference"][0][m] / 1e3
        b = results["filterpy"][0][m] / 1e3
        pa, pb = np.percentile(a, [50, 95, 99]), np.percentile(b, [50, 95, 99])
        print(f"{kind:14s} {m.sum():6d} | {pa[0]:22.1f} {pa[1]:7.1f} {pa[2]:7.1f} |"
              f" {pb[0]:17.1f} {pb[1]:7.1f} {pb[2]:7.1f} | {pb[0] / pa[0]:9.2f}")  # fmt: skip
    dx = np.abs(results["ekf_reference"][1] - results["filterpy"][1]).max()
    dP = np.abs(results["ekf_reference"][2] - results["filterpy"][2]).max()
    print(f"final state max |diff| ekf_reference vs filterpy: x {dx:.2e}, P {dP:.2e}")


if __name__ == "__main__":
    main()
