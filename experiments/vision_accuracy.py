"""Vision front-end accuracy on rendered images of the sim's 60 s scripted drive.

Drive: 2 s still, then 0.15 m/s with gentle arcs (omega 0, +0.12, -0.12, +0.05 rad/s),
d* = 2.22 m, 640x480 at 30 Hz. Reports omega / v RMS errors (v = v_over_d * d*), the
chained-pose drift (d* known) at the end as % of distance and in degrees, chain events
per metre, and the fraction of valid samples.

Renderer: ``graphnav.sim.render.camera.CeilingCamera`` (``--renderer sim``, default: the sim's
procedural texture and camera noise from the default config) or the vision tests' own
renderer ``tests/vision/ceiling_render.py`` (``--renderer test``, random rectangles).

    .venv/bin/python experiments/vision_accuracy.py [--duration 60] [--seed 0] [--renderer sim]
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))  # this checkout's packages, not the venv's install
sys.path.insert(0, str(REPO / "tests" / "vision"))

from ceiling_render import CeilingRenderer, scripted_truth  # noqa: E402

from graphnav.core.measurements import CameraFrame  # noqa: E402
from vision.frontend import Frontend  # noqa: E402
from vision.params import VisionParams  # noqa: E402


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2 * np.pi) - np.pi


def run_drive(
    duration_s: float = 60.0,
    seed: int = 0,
    params: VisionParams | None = None,
    patches_m: tuple[tuple[float, float, float, float], ...] = (),
    rate_hz: float = 30.0,
    d_star_m: float = 2.22,
    renderer: str = "sim",
) -> dict:
    """Render the scripted drive, run the front-end, return samples, truth and metrics.

    ``patches_m``: texture-less world rectangles (x0, y0, x1, y1) [m].
    """
    rng = np.random.default_rng(seed)
    if renderer == "sim":
        from graphnav.config.sim import CameraParams, Patch, WorldParams
        from graphnav.sim.render.camera import CeilingCamera

        world = WorldParams(
            d_star_m=d_star_m, textureless_patches=tuple(Patch(*p) for p in patches_m)
        )
        ceiling = CeilingCamera(world, CameraParams(rate_hz=rate_hz), str(REPO))
    else:
        ceiling = CeilingRenderer.make(rng, patches_m=patches_m, d_star_m=d_star_m)
    fe = Frontend(params or VisionParams(), ceiling.K, (640, 480))
    t = np.arange(0.0, duration_s + 1e-9, 1.0 / rate_hz)
    truth = scripted_truth(t)
    samples = []
    t_proc = 0.0
    for i, (ti, row) in enumerate(zip(t, truth, strict=True)):
        img = ceiling.render(row[0], row[1], row[2], rng)
        t0 = time.perf_counter()
        samples.append(fe.process(CameraFrame(float(ti), i, img)))
        t_proc += time.perf_counter() - t0
    return {"t": t, "truth": truth, "samples": samples, "d": d_star_m,
            "ms_per_frame": 1e3 * t_proc / len(t)}  # fmt: skip


def metrics(run: dict) -> dict:
    t, truth, samples, d = run["t"], run["truth"], run["samples"], run["d"]
    vel_ok = np.array([s.velocity_valid for s in samples])
    pose_ok = np.array([s.pose_valid for s in samples])
    om = np.array([s.omega_radps for s in samples])
    v = np.array([s.v_over_d_per_s for s in samples]) * d
    # Velocity is the mean over [t_{k-1}, t_k]: compare with the truth at the midpoint.
    mid = scripted_truth(t - 0.5 * (t[1] - t[0]))
    e_om = om[vel_ok] - mid[vel_ok, 4]
    e_v = v[vel_ok] - mid[vel_ok, 3]
    wx = np.array([s.world_x_over_d for s in samples]) * d
    wy = np.array([s.world_y_over_d for s in samples]) * d
    wth = np.array([s.world_theta_rad for s in samples])
    e_pos = np.hypot(wx - truth[:, 0], wy - truth[:, 1])
    e_th = np.abs(_wrap(wth - truth[:, 2]))
    steps = np.hypot(np.diff(truth[:, 0]), np.diff(truth[:, 1]))
    dist = float(steps.sum())
    last = int(np.flatnonzero(pose_ok)[-1]) if pose_ok.any() else 0
    chains = sum(s.chain_event for s in samples) - 1  # the first anchor is not a chain
    return {
        "distance_m": dist,
        "omega_rms_radps": float(np.sqrt(np.mean(e_om**2))),
        "v_rms_mps": float(np.sqrt(np.mean(e_v**2))),
        "pos_drift_end_pct": 100.0 * float(e_pos[last]) / dist,
        "pos_err_max_pct": 100.0 * float(np.nanmax(e_pos[pose_ok])) / dist,
        "theta_drift_end_deg": math.degrees(float(e_th[last])),
        "theta_err_max_deg": math.degrees(float(np.nanmax(e_th[pose_ok]))),
        "chain_events": chains,
        "chains_per_m": chains / dist,
        "pose_valid_frac": float(pose_ok.mean()),
        "velocity_valid_frac": float(vel_ok.mean()),
        "ms_per_frame": run["ms_per_frame"],
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--continuous", choices=["known_normal", "general", "planar"], default="known_normal"
    )
    ap.add_argument("--discrete", choices=["known_normal", "general"], default="known_normal")
    ap.add_argument("--renderer", choices=["sim", "test"], default="sim")
    args = ap.parse_args()
    params = VisionParams(continuous_method=args.continuous, discrete_method=args.discrete)
    m = metrics(run_drive(args.duration, args.seed, params, renderer=args.renderer))
    print(f"renderer={args.renderer} continuous={args.continuous} discrete={args.discrete}")
    print(f"{'metric':<24}{'value':>12}")
    for k, val in m.items():
        print(f"{k:<24}{val:>12.5g}")


if __name__ == "__main__":
    main()
