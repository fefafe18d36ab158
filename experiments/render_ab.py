"""Interleaved A/B of the renderer: another revision's graphnav vs this one, per bench case.

Loads the ``graphnav`` package of a reference checkout (e.g. the tag render-reference
checked out with ``git worktree add /tmp/ref render-reference``) as a separate package,
``graphnav_ref`` (a copy in a temporary folder with its ``graphnav`` imports renamed, so
that its camera, relief painting, sensor output and render maps are all the
reference's). For each configuration of experiments/bench_render.py (``--only``: those
whose name holds the text) it builds one CeilingCamera of each and renders the frames of
bench_render's arc alternately, and prints each one's median CPU time per frame
(time.thread_time, one OpenCV thread; interleaving frame by frame makes the two see the
same machine load) and the PSNR of this revision's images against the reference's
(min / median over the frames; the pixel noise is the same draw on both sides, so the
PSNR is that of the noise-free images but for clipping at 0 and 255). The reference
camera gets this revision's parameters (an option it does not know runs its own
default path: "fold" there is "exact"). ``--arc V W``: a constant-twist drive of V m/s and
W rad/s from the origin instead of bench_render's arc (faster drives reach the hand-over
of "fold" to "exact"); ``--reference-fold-max-px PX``: the reference camera's
``fold_max_blur_px`` (another threshold on the same frames). Usage (from experiments/):

    PYTHONPATH=.. ../.venv/bin/python render_ab.py REF_CHECKOUT [--frames 150] [--only ALL]
        [--arc V W] [--reference-fold-max-px PX]
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib
import re
import shutil
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np
from bench_render import REALISTIC, arc_pose, configurations
from motion_blur_psnr import arc as constant_twist
from motion_blur_psnr import psnr_db

import graphnav.sim.render.camera as camera_module
from graphnav import config
from graphnav.config.sim import WorldParams

__all__ = ["ab", "load_reference_camera", "main"]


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


def ab(ref_module, world, cam, frames: int, texture: np.ndarray | None, pose_at=arc_pose,
       ref_fold_max_px: float | None = None):  # fmt: skip
    """(reference ms, this ms, PSNR list, texture): interleaved renders along ``pose_at``
    (bench_render's arc by default); ``ref_fold_max_px``: the reference camera's
    fold_max_blur_px (None = this revision's parameters)."""
    ref_cam = cam if ref_fold_max_px is None else dataclasses.replace(
        cam, fold_max_blur_px=ref_fold_max_px
    )  # fmt: skip
    cams = {"reference": ref_module.CeilingCamera(world, ref_cam, texture=texture)}
    cams["this"] = camera_module.CeilingCamera(
        world, cam, texture=cams["reference"].ceiling.texture
    )
    rngs = {k: np.random.default_rng(0) for k in cams}
    for k, c in cams.items():
        c.render(0.0, 0.0, 0.0, rngs[k], t_s=0.0)  # warm-up (noise bank)
    timed = cams["this"].needs_pose_history
    cpu: dict[str, list[float]] = {k: [] for k in cams}
    psnr: list[float] = []
    for i in range(frames):
        t_s = 1.0 + i / cam.rate_hz
        x, y, th = (float(v[0]) for v in pose_at(np.array([t_s])))
        out = {}
        for k, c in cams.items():
            c0 = time.thread_time()
            out[k] = c.render(x, y, th, rngs[k], t_s=t_s, pose_at=pose_at if timed else None)
            cpu[k].append(time.thread_time() - c0)
        psnr.append(psnr_db(out["reference"], out["this"]))
    ms = [1e3 * float(np.median(cpu[k])) for k in ("reference", "this")]
    return ms[0], ms[1], psnr, cams["reference"].ceiling.texture


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("reference", help="a checkout holding the reference graphnav/ package")
    ap.add_argument("--frames", type=int, default=150)
    ap.add_argument("--only", default="", help="run only configurations whose name has this")
    ap.add_argument(
        "--arc",
        nargs=2,
        type=float,
        metavar=("V", "W"),
        help="drive at V m/s and W rad/s instead of bench_render's arc",
    )
    ap.add_argument("--reference-fold-max-px", type=float,
                    help="the reference camera's fold_max_blur_px")  # fmt: skip
    args = ap.parse_args()
    pose_at = arc_pose if args.arc is None else constant_twist(*args.arc)
    ref = load_reference_camera(Path(args.reference), Path(tempfile.mkdtemp(prefix="ab-")))
    cv2.setNumThreads(1)
    real = config.load(REALISTIC)
    world = WorldParams(texture_size_m=24.0)  # bench_render's default
    print(f"{'configuration':<32} {'ref ms':>7} {'this ms':>8} {'ref fps':>8} {'this fps':>9}"
          f" {'PSNR min':>9} {'median':>7}")  # fmt: skip
    textures: dict[str, np.ndarray] = {}
    for name, w, c in configurations(world, real.world, real.sensors.camera):
        if args.only and args.only not in name:
            continue
        r_ms, t_ms, psnr, tex = ab(ref, w, c, args.frames, textures.get(w.texture), pose_at,
                                   args.reference_fold_max_px)  # fmt: skip
        textures.setdefault(w.texture, tex)
        print(f"{name:<32} {r_ms:>7.2f} {t_ms:>8.2f} {1e3 / r_ms:>8.0f} {1e3 / t_ms:>9.0f}"
              f" {min(psnr):>9.1f} {np.median(psnr):>7.1f}", flush=True)  # fmt: skip
    print("(640x480, one OpenCV thread; CPU time of this thread, interleaved frame by frame)")


if __name__ == "__main__":
    main()
