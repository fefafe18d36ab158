"""Interleaved A/B of the renderer's CPU time: another revision's graphnav vs this one.

Loads the ``graphnav`` package of a reference checkout (e.g. ``git worktree add
/tmp/ref REV``) as a separate package, ``graphnav_ref`` (a copy in a temporary folder
with its ``graphnav`` imports renamed, so that its camera, relief painting, sensor
output and render maps are all the reference's), builds one CeilingCamera of each on the
realistic lab (graphnav/configs/lab_realistic.toml) and renders the frames of
experiments/bench_render.py's arc alternately, printing the PSNR of this revision's images
against the reference's (min / median; the pixel noise is the same draw on both sides)
and each one's CPU time per frame (time.thread_time, one OpenCV thread; interleaving
frame by frame makes the two see the same machine load). The reference camera gets this
revision's [sensors.camera] (options it does not know fall back to its defaults' paths).
Usage:

    PYTHONPATH=$PWD .venv/bin/python experiments/render_ab.py REF_CHECKOUT [--frames 300]
"""

from __future__ import annotations

import argparse
import importlib
import re
import shutil
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np
from bench_render import REALISTIC, arc_pose

import graphnav.sim.render.camera as camera_module
from graphnav import config


def load_reference_camera(checkout: Path, tmp: Path):
    """The reference checkout's graphnav.sim.render.camera module, imported as graphnav_ref."""
    src = checkout / "graphnav"
    if not (src / "sim" / "render" / "camera.py").is_file():
        raise SystemExit(f"{checkout}: no graphnav/sim/render/camera.py (give a checkout's root)")
    dst = tmp / "graphnav_ref"
    shutil.copytree(src, dst, ignore=shutil.ignore_patterns("__pycache__"))
    pattern = re.compile(r"\b(from|import) graphnav\b")
    for path in dst.rglob("*.py"):
        path.write_text(pattern.sub(r"\1 graphnav_ref", path.read_text()))
    sys.path.insert(0, str(tmp))
    return importlib.import_module("graphnav_ref.sim.render.camera")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("reference", help="a checkout holding the reference graphnav/ package")
    ap.add_argument("--frames", type=int, default=300)
    args = ap.parse_args()
    ref = load_reference_camera(Path(args.reference), Path(tempfile.mkdtemp(prefix="ab-")))
    cv2.setNumThreads(1)
    real = config.load(REALISTIC)
    cams = {
        "reference": ref.CeilingCamera(real.world, real.sensors.camera),
        "this": camera_module.CeilingCamera(real.world, real.sensors.camera),
    }
    rngs = {k: np.random.default_rng(0) for k in cams}
    for k, c in cams.items():
        c.render(0.0, 0.0, 0.0, rngs[k], t_s=0.0)  # warm-up (noise bank)
    cpu: dict[str, list[float]] = {k: [] for k in cams}
    psnr: list[float] = []
    for i in range(args.frames):
        t_s = 1.0 + i / real.sensors.camera.rate_hz
        x, y, th = (float(v[0]) for v in arc_pose(np.array([t_s])))
        out = {}
        for k, c in cams.items():
            c0 = time.thread_time()
            out[k] = c.render(x, y, th, rngs[k], t_s=t_s, pose_at=arc_pose)
            cpu[k].append(time.thread_time() - c0)
        mse = np.mean((out["reference"].astype(float) - out["this"]) ** 2)
        psnr.append(float("inf") if mse == 0.0 else 10.0 * np.log10(255.0**2 / mse))
    print(f"{args.frames} frames, PSNR this vs reference: min {min(psnr):.1f} dB, "
          f"median {np.median(psnr):.1f} dB")  # fmt: skip
    for k, v in cpu.items():
        ms = 1e3 * np.asarray(v)
        print(f"{k:<10} median {np.median(ms):6.2f} ms/frame ({1e3 / np.median(ms):4.0f} fps), "
              f"p10 {np.percentile(ms, 10):6.2f} ms")  # fmt: skip


if __name__ == "__main__":
    main()
