"""Benchmark of the ceiling renderer (graphnav.sim.render.camera.CeilingCamera).

Prints frames/s at 640x480 on ONE core (cv2.setNumThreads(1)), the median over N
frames of a drive along a 1 m-radius arc at 0.15 m/s (the paper's speed class), for:
the ideal lab with 2x supersampling and with the prefilter, each
realistic-lab source alone (on top of the prefilter, figures of
graphnav/configs/lab_realistic.toml), and all sources on (that file's
[sensors.camera] and [world]; its ``motion_blur``, the default "fold", and the
other modes). "fps cpu" is from time.process_time, what one
uncontended core would do on a shared machine; "fps wall" from perf_counter. Usage:

    .venv/bin/python experiments/bench_render.py [--frames 300] [--texture-size-m 24]
        [--only NAME-PART]
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import cv2
import numpy as np

# this checkout's graphnav, not whichever the venv's editable install points at
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from graphnav import config  # noqa: E402
from graphnav.config.sim import CameraParams, WorldParams  # noqa: E402
from graphnav.sim.render.camera import CeilingCamera  # noqa: E402

__all__ = [
    "RADIUS_M",
    "REALISTIC",
    "SPEED_MPS",
    "arc_pose",
    "bench",
    "configurations",
    "main",
]

REALISTIC = Path(__file__).resolve().parents[1] / "graphnav" / "configs" / "lab_realistic.toml"
SPEED_MPS = 0.15
RADIUS_M = 1.0


def arc_pose(t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pose on the benchmark arc at times t_s (vectorised; also the pose history)."""
    a = SPEED_MPS / RADIUS_M * np.asarray(t_s, dtype=float)
    return RADIUS_M * np.sin(a), RADIUS_M * (1.0 - np.cos(a)), a


def bench(cam: CeilingCamera, frames: int, rate_hz: float, seed: int = 0) -> tuple[float, float]:
    """(wall fps, CPU fps): median over ``frames`` renders along the arc."""
    rng = np.random.default_rng(seed)
    timed = cam.needs_pose_history
    cam.render(0.0, 0.0, 0.0, rng, t_s=0.0)  # warm-up (noise bank)
    wall = np.empty(frames)
    cpu = np.empty(frames)
    for i in range(frames):
        t_s = 1.0 + i / rate_hz
        x, y, th = (float(v[0]) for v in arc_pose(np.array([t_s])))
        t0, c0 = time.perf_counter(), time.process_time()
        cam.render(x, y, th, rng, t_s=t_s, pose_at=arc_pose if timed else None)
        wall[i], cpu[i] = time.perf_counter() - t0, time.process_time() - c0
    return 1.0 / float(np.median(wall)), 1.0 / max(float(np.median(cpu)), 1e-9)


def configurations(
    world: WorldParams, real_world: WorldParams, real_cam: CameraParams
) -> list[tuple[str, WorldParams, CameraParams]]:
    """(name, world, camera) of every benchmarked configuration."""
    base = CameraParams()
    r = real_cam
    rep = dataclasses.replace
    return [
        ("ideal, supersample 2x", world, rep(base, antialias="supersample", supersample=2)),
        ("ideal, prefilter", world, base),
        ("distortion", world, rep(base, distortion_k1=r.distortion_k1,
                                  distortion_k2=r.distortion_k2, distortion_p1=r.distortion_p1,
                                  distortion_p2=r.distortion_p2, distortion_k3=r.distortion_k3)),
        ("mount yaw + lever arm", world, rep(base, mount_yaw_rad=r.mount_yaw_rad,
                                             lever_arm_x_m=r.lever_arm_x_m,
                                             lever_arm_y_m=r.lever_arm_y_m)),
        ("relief", rep(world, relief_random_count=real_world.relief_random_count,
                       relief_area_m=real_world.relief_area_m), base),
        ("tiles texture", rep(world, texture="tiles"), base),
        ("photometry (vign+flicker+AE)", world, rep(base, vignetting=r.vignetting,
                                                    flicker_hz=r.flicker_hz,
                                                    flicker_depth=r.flicker_depth,
                                                    ae_target_grey=r.ae_target_grey,
                                                    ae_step_db=r.ae_step_db)),
        ("motion blur (exposure)", world, rep(base, exposure_time_s=r.exposure_time_s)),
        ("rolling shutter", world, rep(base, readout_time_s=r.readout_time_s)),
        ("ALL sources (lab_realistic)", rep(real_world, texture_size_m=world.texture_size_m),
         real_cam),
        ("ALL sources, motion_blur=exact", rep(real_world, texture_size_m=world.texture_size_m),
         rep(real_cam, motion_blur="exact")),
        ("ALL sources, motion_blur=warp", rep(real_world, texture_size_m=world.texture_size_m),
         rep(real_cam, motion_blur="warp")),
        ("ALL sources, motion_blur=mid", rep(real_world, texture_size_m=world.texture_size_m),
         rep(real_cam, motion_blur="mid")),
    ]  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--texture-size-m", type=float, default=24.0)
    ap.add_argument("--only", default="", help="run only configurations whose name has this")
    args = ap.parse_args()
    cv2.setNumThreads(1)
    real = config.load(REALISTIC)
    world = WorldParams(texture_size_m=args.texture_size_m)
    print(f"{'configuration':<32} {'fps wall':>9} {'fps cpu':>8} {'ms cpu':>7}")
    textures: dict[str, np.ndarray] = {}
    for name, w, c in configurations(world, real.world, real.sensors.camera):
        if args.only and args.only not in name:
            continue
        key = w.texture
        cam = CeilingCamera(w, c, texture=textures.get(key))
        textures.setdefault(key, cam.ceiling.texture)
        fps_wall, fps_cpu = bench(cam, args.frames, c.rate_hz)
        print(f"{name:<32} {fps_wall:>9.0f} {fps_cpu:>8.0f} {1e3 / fps_cpu:>7.2f}")
    print("(640x480, one OpenCV thread; CPU time of this process)")


if __name__ == "__main__":
    main()
