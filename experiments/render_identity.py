"""Bit-identity check of the ceiling renderer between two revisions of graphnav.

Renders the camera frames of short drives through ``graphnav.sim.world.World`` (the
closed loop's renderer call: true pose, chassis tilt, pose history, pixel-noise and
auto-exposure state carried from frame to frame) and saves them, or compares two saved
sets with ``np.array_equal``. Drives (each ``--frames`` camera ticks, scripted commands:
forward speed and a sinusoidal yaw rate) on graphnav/configs/paper_known_depth.toml
(the realistic lab), from the origin and from three points in the relief area:
"lab" at 0.15 m/s, "fast" at 0.5 m/s (more motion-blur sub-exposures), and the lab at
0.15 m/s with ``antialias = "supersample"`` (the relief on a 2x render) and with
``motion_blur = "warp"``. Usage, the reference from another checkout (no work tree
changes needed, the script imports whatever graphnav is on PYTHONPATH):

    PYTHONPATH=/work/main .venv/bin/python experiments/render_identity.py --out /tmp/ref.npz
    PYTHONPATH=$PWD .venv/bin/python experiments/render_identity.py --out /tmp/new.npz
    .venv/bin/python experiments/render_identity.py --compare /tmp/ref.npz /tmp/new.npz
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

CONFIG = Path(__file__).resolve().parents[1] / "graphnav" / "configs" / "paper_known_depth.toml"
STARTS = ((0.0, 0.0, 0.0), (2.0, -1.5, 0.7), (-3.0, 2.5, 2.0), (1.0, 4.0, -1.2))
VARIANTS = {
    "lab": (0.15, []),
    "fast": (0.5, []),
    "supersample": (0.15, ['sensors.camera.antialias="supersample"']),
    "warp": (0.15, ['sensors.camera.motion_blur="warp"']),
}


def drive(overrides: list[str], v_mps: float, start: tuple, frames: int) -> np.ndarray:
    """Camera images (frames, H, W) of one scripted drive from ``start`` (x, y, theta)."""
    from graphnav import config
    from graphnav.core.measurements import ControlCommand
    from graphnav.sim.world import CameraFrame, World

    cfg = config.apply_overrides(config.load(CONFIG), overrides)
    world = World(cfg, seed=0)
    x0, y0, th0 = start
    world.displace(x0, y0, th0)  # the robot frame is the world frame at the start
    out: list[np.ndarray] = []
    rate = cfg.sensors.camera.rate_hz
    t = 0.0
    while len(out) < frames:
        t += 1.0 / rate
        cmd = ControlCommand(t, v_mps, 0.3 * math.sin(0.8 * t))
        for s in world.advance(t, cmd):
            if isinstance(s, CameraFrame) and len(out) < frames:
                out.append(s.image)
    return np.stack(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path)
    ap.add_argument("--frames", type=int, default=15, help="camera frames per drive")
    ap.add_argument("--compare", type=Path, nargs=2)
    args = ap.parse_args()
    if args.compare:
        a, b = (np.load(p) for p in args.compare)
        bad = 0
        for k in sorted(a.files):
            same = k in b.files and a[k].shape == b[k].shape and np.array_equal(a[k], b[k])
            n_diff = 0 if same or k not in b.files else int(np.count_nonzero(a[k] != b[k]))
            print(f"{k:<18} {a[k].shape} {'identical' if same else f'DIFFERS ({n_diff} px)'}")
            bad += not same
        print("ALL IDENTICAL" if bad == 0 else f"{bad} drives differ")
        raise SystemExit(1 if bad else 0)
    import graphnav

    print("graphnav from", graphnav.__file__)
    res = {}
    for name, (v, ov) in VARIANTS.items():
        for i, start in enumerate(STARTS):
            res[f"{name}_{i}"] = drive(ov, v, start, args.frames)
    np.savez_compressed(args.out, **res)
    n = sum(len(r) for r in res.values())
    print(f"{n} frames -> {args.out}")


if __name__ == "__main__":
    main()
