"""Same samples? The vision front-end of two code trees on the same rendered frames.

Three steps (an optimisation of the front-end should give the same
VisionSamples, bit for bit or to float rounding):

1. ``capture``: run the closed loop of a config for ``--duration`` s and store every
   camera frame the front-end saw plus the calibrated copy it was told (K,
   dist_coeffs, mount yaw, lever arm, d*) in one .npz;
2. ``replay``: run ``vision.frontend.Frontend`` of the code tree on PYTHONPATH over
   those frames ([vision] of the config, anchor re-seed off, d* constant = the
   calibrated d*, so the result depends on the front-end alone) and store every
   VisionSample field;
3. ``compare``: the largest absolute difference of each field between two replays.

    PYTHONPATH=$PWD .venv/bin/python experiments/frontend_equivalence.py capture \
        graphnav/configs/paper_known_depth.toml /tmp/frames.npz --duration 10
    PYTHONPATH=/path/to/main .venv/bin/python experiments/frontend_equivalence.py \
        replay /tmp/frames.npz /tmp/main.npz          (and again with PYTHONPATH=$PWD)
    .venv/bin/python experiments/frontend_equivalence.py compare /tmp/main.npz /tmp/new.npz
"""

from __future__ import annotations

import argparse
import dataclasses
import pickle
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

__all__ = [
    "capture",
    "compare",
    "main",
    "replay",
]


def capture(config: Path, out: Path, duration_s: float) -> None:
    """Closed loop of ``config``; store the frames the front-end processed."""
    import graphnav.runtime.closed_loop as pl  # the loop's module: it looks make_frontend up
    from graphnav import config as config_mod

    cfg = config_mod.load(config)
    frames: list[np.ndarray] = []
    times: list[float] = []
    calib_box: list = []
    orig = pl.make_frontend

    def make_frontend(cfg_, calib, estimator):
        fe = orig(cfg_, calib, estimator)
        calib_box.append(calib)
        process = fe.process

        def recording(frame):
            frames.append(np.array(frame.image, copy=True))
            times.append(float(frame.t_s))
            return process(frame)

        fe.process = recording
        return fe

    pl.make_frontend = make_frontend
    with tempfile.TemporaryDirectory(prefix="graphnav-equiv-") as tmp:
        pl.run_closed_loop(cfg, Path(tmp) / "run", max_duration_s=duration_s, progress=False)
    c = calib_box[0]
    v = cfg.vision  # [vision] of the config (VisionParams), replayed as is
    np.savez_compressed(
        out,
        images=np.stack(frames),
        t_s=np.array(times),
        K=np.asarray(c.K, float),
        dist_coeffs=np.asarray(c.dist_coeffs, float),
        mount_yaw_rad=float(c.mount_yaw_rad),
        lever_arm_m=np.asarray(c.lever_arm_m, float),
        d_star_m=float(c.d_star_m),
        vision_params_pickle=np.frombuffer(pickle.dumps(v), dtype=np.uint8),
    )
    print(f"{len(frames)} frames of {config} -> {out}")


def replay(frames_npz: Path, out: Path, overrides: dict[str, str] | None = None) -> None:
    """The front-end on PYTHONPATH over the captured frames; every sample field stored.
    ``overrides``: [vision] fields to replace (e.g. discrete_method)."""
    import cv2

    from graphnav.core.measurements import CameraFrame
    from vision.frontend import Frontend
    from vision.params import VisionParams

    cv2.setNumThreads(1)
    d = np.load(frames_npz)
    d_star_m = float(d["d_star_m"])
    params = pickle.loads(d["vision_params_pickle"].tobytes())  # the config's [vision]
    assert isinstance(params, VisionParams)
    if overrides:
        params = dataclasses.replace(params, **overrides)
    images = d["images"]
    fe = Frontend(
        params,
        d["K"],
        (images.shape[2], images.shape[1]),
        dist_coeffs=d["dist_coeffs"],
        mount_yaw_rad=float(d["mount_yaw_rad"]),
        lever_arm_m=tuple(d["lever_arm_m"]),
        d_star_callback=lambda _t: d_star_m,
    )
    rows = []
    cpu = []
    for i, (t_s, img) in enumerate(zip(d["t_s"], images, strict=True)):
        c0 = time.thread_time()
        s = fe.process(CameraFrame(float(t_s), i, img))
        cpu.append(time.thread_time() - c0)
        rows.append(dataclasses.asdict(s))
    fields = {}
    for k in rows[0]:
        vals = [r[k] for r in rows]
        if all(isinstance(x, (bool, int, float, np.floating, np.integer)) for x in vals):
            fields[k] = np.array(vals, dtype=float)
        else:
            fields[k] = np.array([str(x) for x in vals])
    np.savez(out, **fields)
    ms = 1e3 * np.array(cpu[1:])
    print(f"{len(rows)} samples -> {out}; thread CPU median {np.median(ms):.3f} ms/frame")


def compare(a_npz: Path, b_npz: Path) -> int:
    """Print the largest difference per field; exit status 1 if a field differs in kind
    (valid flags, counts, strings, NaN pattern)."""
    a, b = np.load(a_npz), np.load(b_npz)
    bad = 0
    print(f"{'field':<26}{'max |a - b|':>14}  note")
    for k in a.files:
        x, y = a[k], b[k]
        if x.dtype.kind in "US":
            n = int(np.sum(x != y))
            print(f"{k:<26}{'':>14}  {n} of {x.size} strings differ")
            bad += n > 0
            continue
        nan_x, nan_y = np.isnan(x), np.isnan(y)
        if np.any(nan_x != nan_y):
            print(f"{k:<26}{'':>14}  NaN pattern differs in {int(np.sum(nan_x != nan_y))}")
            bad += 1
            continue
        diff = np.abs(x[~nan_x] - y[~nan_x])
        m = float(diff.max()) if diff.size else 0.0
        print(f"{k:<26}{m:>14.3g}")
    return 1 if bad else 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    c = sub.add_parser("capture")
    c.add_argument("config", type=Path)
    c.add_argument("out", type=Path)
    c.add_argument("--duration", type=float, default=10.0)
    r = sub.add_parser("replay")
    r.add_argument("frames", type=Path)
    r.add_argument("out", type=Path)
    r.add_argument("--discrete", help="[vision] discrete_method override")
    r.add_argument("--continuous", help="[vision] continuous_method override")
    m = sub.add_parser("compare")
    m.add_argument("a", type=Path)
    m.add_argument("b", type=Path)
    args = ap.parse_args()
    if args.cmd == "capture":
        capture(args.config, args.out, args.duration)
    elif args.cmd == "replay":
        over = {"discrete_method": args.discrete, "continuous_method": args.continuous}
        replay(args.frames, args.out, {k: v for k, v in over.items() if v})
    else:
        return compare(args.a, args.b)
    return 0


if __name__ == "__main__":
    sys.exit(main())
