"""Interleaved A/B of the renderer's CPU time: another revision's camera.py vs this one.

Loads a reference ``graphnav/sim/camera.py`` (e.g. /work/main's, or ``git show
REV:graphnav/sim/camera.py > /tmp/cam_ref.py``) as a separate module beside the
importable graphnav's (its imports, relief and render maps, come from the importable
graphnav: the reference must be compatible with them), builds one CeilingCamera of each
on the realistic lab (experiments/configs/lab_realistic.toml) and renders the frames of
experiments/bench_render.py's arc alternately, asserting equal images (bit-identity)
and printing each one's CPU time per frame (time.thread_time, one OpenCV thread;
interleaving frame by frame makes the two see the same machine load). Usage:

    PYTHONPATH=$PWD .venv/bin/python experiments/render_ab.py REF_CAMERA_PY [--frames 300]
"""

from __future__ import annotations

import argparse
import importlib.util
import time

import cv2
import numpy as np
from bench_render import REALISTIC, arc_pose

import graphnav.sim.camera as camera_module
from graphnav import config


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("reference")
    ap.add_argument("--frames", type=int, default=300)
    args = ap.parse_args()
    spec = importlib.util.spec_from_file_location("reference_camera", args.reference)
    ref = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(ref)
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
    for i in range(args.frames):
        t_s = 1.0 + i / real.sensors.camera.rate_hz
        x, y, th = (float(v[0]) for v in arc_pose(np.array([t_s])))
        out = {}
        for k, c in cams.items():
            c0 = time.thread_time()
            out[k] = c.render(x, y, th, rngs[k], t_s=t_s, pose_at=arc_pose)
            cpu[k].append(time.thread_time() - c0)
        if not np.array_equal(out["reference"], out["this"]):
            raise SystemExit(f"frame {i}: the images differ")
    print(f"{args.frames} frames, identical images")
    for k, v in cpu.items():
        ms = 1e3 * np.asarray(v)
        print(f"{k:<10} median {np.median(ms):6.2f} ms/frame ({1e3 / np.median(ms):4.0f} fps), "
              f"p10 {np.percentile(ms, 10):6.2f} ms")  # fmt: skip


if __name__ == "__main__":
    main()
