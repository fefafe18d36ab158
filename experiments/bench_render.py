"""Benchmark of the ceiling renderer (graphnav.sim.camera.CeilingCamera).

Prints a table of frames/s at 640x480 on ONE core (cv2.setNumThreads(1)): median
over N frames of a drive along a curved path, for several supersampling factors
and both pixel-noise modes. Usage:

    .venv/bin/python experiments/bench_render.py [--frames 300] [--texture-size-m 24]
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import time

import cv2
import numpy as np

from graphnav.sim.camera import CeilingCamera
from graphnav.sim.params import CameraParams, WorldParams


def bench(cam: CeilingCamera, frames: int, seed: int = 0) -> tuple[float, float]:
    """Median frames/s of ``cam.render`` over ``frames`` poses on a 1 m-radius arc.

    Returns (wall-clock fps, CPU-time fps); the CPU-time figure is what one
    uncontended core would do when the machine is shared.
    """
    rng = np.random.default_rng(seed)
    cam.render(0.0, 0.0, 0.0, rng)  # warm-up (noise bank)
    wall = np.empty(frames)
    cpu = np.empty(frames)
    for i in range(frames):
        a = 0.01 * i
        t0, c0 = time.perf_counter(), time.process_time()
        cam.render(math.sin(a), 1.0 - math.cos(a), a, rng)
        wall[i], cpu[i] = time.perf_counter() - t0, time.process_time() - c0
    return 1.0 / float(np.median(wall)), 1.0 / max(float(np.median(cpu)), 1e-9)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--texture-size-m", type=float, default=24.0)
    args = ap.parse_args()
    cv2.setNumThreads(1)
    world = WorldParams(texture_size_m=args.texture_size_m)
    base = CameraParams()
    t0 = time.perf_counter()
    cam = CeilingCamera(world, base)
    print(f"texture {cam.ceiling.texture.shape} generated in {time.perf_counter() - t0:.2f} s")
    print(f"{'supersample':>11} {'noise':>6} {'blur_px':>7} {'fps wall':>9} {'fps cpu':>8}")
    for ss in (1, 2, 3):
        for bank in (True, False):
            params = dataclasses.replace(base, supersample=ss, pixel_noise_bank=bank)
            # Same texture (patches already painted; none by default).
            c = CeilingCamera(world, params, texture=cam.ceiling.texture)
            fps_wall, fps_cpu = bench(c, args.frames)
            noise = "bank" if bank else "fresh"
            print(
                f"{ss:>11} {noise:>6} {params.blur_sigma_px:>7.2f} {fps_wall:>9.0f} {fps_cpu:>8.0f}"
            )
    print("(default config: supersample 2, noise bank)")


if __name__ == "__main__":
    main()
