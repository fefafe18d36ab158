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

``--by-blur``: "fold" forced (no hand-over to "exact") against "exact" on the realistic
lab and on the exposure-only camera (default.toml with lab_realistic's exposure: the
equivalence harness's "exposure" lab), on the arcs of BLUR_DRIVES, noise-free ``render``
frames binned by the frame's RMS image motion sqrt(12 (S_uu + S_vv)) [px] (the figure
``fold_max_blur_px`` bounds); prints min / median PSNR and the frame count per bin.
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
DEFAULT = REALISTIC.parent / "default.toml"
# --by-blur: arcs of 0.1-0.7 m/s and 0-0.75 rad/s (beyond the paper's drives, to fill
# the bins up to 1.5 px) and the bin edges [px] of RMS image motion
BLUR_DRIVES = [(0.1 * k, w) for k in range(1, 8) for w in (0.0, 0.25, 0.5, 0.75)]
BLUR_EDGES = (0.5, 0.75, 0.875, 1.0, 1.0625, 1.125, 1.25, 1.5)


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


def rms_motion_px(cam: CeilingCamera, x: float, y: float, th: float, **kw) -> float:
    """The RMS image motion [px] that a forced-"fold" camera ``cam`` folds into its filter
    for this frame (its motion covariance; the camera's internal frame render)."""
    cov = cam._render_frame(x, y, th, cam._tilt(0.0, 0.0), kw["t_s"], kw["pose_at"])[2]
    return float(np.sqrt(12.0 * (cov[0] + cov[1])))


def by_blur(frames: int) -> None:
    """The ``--by-blur`` table (module docstring)."""
    real = config.load(REALISTIC)
    ideal = config.load(DEFAULT)
    cams = {
        "lab_realistic": (real.world, real.sensors.camera, REALISTIC.parent),
        "exposure only": (ideal.world, dataclasses.replace(
            ideal.sensors.camera, exposure_time_s=real.sensors.camera.exposure_time_s),
            DEFAULT.parent),
    }  # fmt: skip
    print(f"{'camera':<14} {'RMS motion px':>14} {'frames':>7} {'min dB':>7} {'median dB':>10}")
    for name, (world, cam_p, base) in cams.items():
        exact = CeilingCamera(world, dataclasses.replace(cam_p, motion_blur="exact"), str(base))
        fold = CeilingCamera(
            world, dataclasses.replace(cam_p, motion_blur="fold", fold_max_blur_px=100.0),
            str(base), texture=exact.ceiling.texture,
        )  # fmt: skip
        rows: list[tuple[float, float]] = []
        for v, w in BLUR_DRIVES:
            pose_at = arc(v, w)
            for i in range(frames):
                t_s = 1.0 + 7 * i / cam_p.rate_hz
                x, y, th = (float(q[0]) for q in pose_at(np.array([t_s])))
                kw = {"t_s": t_s, "pose_at": pose_at}
                db = psnr_db(exact.render(x, y, th, **kw), fold.render(x, y, th, **kw))
                rows.append((rms_motion_px(fold, x, y, th, **kw), db))
        px, db = np.array(rows).T
        for lo, hi in zip(BLUR_EDGES[:-1], BLUR_EDGES[1:], strict=True):
            sel = db[(px >= lo) & (px < hi)]
            if sel.size:
                print(f"{name:<14} {f'{lo:.3f}-{hi:.3f}':>14} {sel.size:>7} "
                      f"{sel.min():>7.1f} {np.median(sel):>10.1f}")  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=30)
    ap.add_argument("--mode", choices=("fold", "warp", "mid"), default="fold")
    ap.add_argument("--fold-max-px", type=float, default=None,
                    help="fold_max_blur_px of the compared camera")  # fmt: skip
    ap.add_argument("--by-blur", action="store_true",
                    help="forced fold vs exact binned by RMS image motion")  # fmt: skip
    args = ap.parse_args()
    cv2.setNumThreads(1)
    if args.by_blur:
        by_blur(args.frames)
        return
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
