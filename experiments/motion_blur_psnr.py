"""PSNR of the motion-blur approximations against the exact sub-exposure renders.

Renders frames of the realistic lab (graphnav/configs/lab_realistic.toml: every
source on; ``motion_blur`` "exact" vs ``--mode``, "fold", "warp" or "mid",
graphnav.sim.render.camera; ``--fold-max-px``: its fold_max_blur_px)
along arcs of the given speeds (m/s) and turn rates (rad/s), noise-free (``render``
without rng: optics blur and photometry on; ``render_clean``: neither), and prints the
PSNR per motion (min / median over the frames), and the median CPU time per ``render``
of each mode, interleaved frame by frame (time.process_time, one OpenCV thread). Usage:

    .venv/bin/python experiments/motion_blur_psnr.py [--frames 30] [--mode fold|warp|mid]
        [--fold-max-px PX]
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # this checkout's packages

from graphnav import config  # noqa: E402
from graphnav.sim.render.camera import CeilingCamera  # noqa: E402

REALISTIC = Path(__file__).resolve().parents[1] / "graphnav" / "configs" / "lab_realistic.toml"
# (speed m/s, turn rate rad/s): the paper's speed class on the bench arc
# (experiments/bench_render.py), a turn on the spot and faster drives (the controller's
# limits in default.toml are 0.75 m/s, 1.5 rad/s)
MOTIONS = [(0.15, 0.15), (0.0, 0.5), (0.3, 0.3), (0.5, 0.0), (0.35, 0.1), (0.0, 0.3)]


def psnr_db(a: np.ndarray, b: np.ndarray) -> float:
    """PSNR [dB] of two uint8 images (peak 255); inf when identical."""
    mse = float(np.mean((a.astype(np.float64) - b.astype(np.float64)) ** 2))
    return float("inf") if mse == 0.0 else 10.0 * np.log10(255.0**2 / mse)


def arc(v_mps: float, w_radps: float):
    """Pose history of a constant-twist drive from the origin (vectorised)."""

    def pose_at(t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        t = np.asarray(t_s, dtype=float)
        th = w_radps * t
        if w_radps == 0.0:
            return v_mps * t, np.zeros_like(t), th
        r = v_mps / w_radps
        return r * np.sin(th), r * (1.0 - np.cos(th)), th

    return pose_at


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=30)
    ap.add_argument("--mode", choices=("fold", "warp", "mid"), default="fold")
    ap.add_argument("--fold-max-px", type=float, default=None,
                    help="fold_max_blur_px of the compared camera")  # fmt: skip
    args = ap.parse_args()
    cv2.setNumThreads(1)
    real = config.load(REALISTIC)
    cam_p = real.sensors.camera
    fold_max = {} if args.fold_max_px is None else {"fold_max_blur_px": args.fold_max_px}
    exact = CeilingCamera(
        real.world, dataclasses.replace(cam_p, motion_blur="exact"), str(REALISTIC.parent)
    )
    warp = CeilingCamera(
        real.world, dataclasses.replace(cam_p, motion_blur=args.mode, **fold_max),
        str(REALISTIC.parent),
        texture=exact.ceiling.texture,
    )  # fmt: skip
    head = ("v m/s", 6), ("w rad/s", 8), ("render min", 11), ("median", 7), ("clean min", 10)
    print(
        " ".join(f"{h:>{n}}" for h, n in head),
        f"{'median':>7} {'exact ms':>9} {args.mode + ' ms':>8}",
    )
    for v, w in MOTIONS:
        pose_at = arc(v, w)
        full, clean = [], []
        cpu: dict[str, list[float]] = {"exact": [], "warp": []}
        for i in range(args.frames):
            t_s = 1.0 + i / cam_p.rate_hz
            x, y, th = (float(q[0]) for q in pose_at(np.array([t_s])))
            kw = {"t_s": t_s, "pose_at": pose_at}
            imgs = []
            for name, cam in (("exact", exact), ("warp", warp)):
                c0 = time.process_time()
                imgs.append(cam.render(x, y, th, **kw))
                cpu[name].append(time.process_time() - c0)
            full.append(psnr_db(*imgs))
            clean.append(
                psnr_db(exact.render_clean(x, y, th, **kw), warp.render_clean(x, y, th, **kw))
            )
        ms_e, ms_w = (1e3 * float(np.median(cpu[k])) for k in ("exact", "warp"))
        print(
            f"{v:>6.2f} {w:>8.2f} {min(full):>11.1f} {np.median(full):>7.1f} "
            f"{min(clean):>10.1f} {np.median(clean):>7.1f} {ms_e:>9.2f} {ms_w:>8.2f}"
        )


if __name__ == "__main__":
    main()
