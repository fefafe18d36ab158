"""Equivalence of the renderer and the front-end with a reference tree (tag render-reference).

``record --out F.npz`` drives the fixed set through ``graphnav.sim.world.World`` with the
graphnav / vision on PYTHONPATH: per lab (LABS) and drive (DRIVES) the noise-free frames
(pixel_noise_std = 0) -> F.npz, the front-end's RMS errors against truth with noise on
(rotation, T/d, omega, v, valid fractions) -> F.json. ``compare REF NEW`` applies the
rule, prints a table per lab and check, exits 1 on FAIL. ``run`` records the reference
(a ``git worktree add --detach`` of --reference, or --reference-tree) and this tree in
subprocesses with their PYTHONPATH, then compares. ``capture`` / ``replay`` / ``samples``:
the front-ends of two trees on the same stored frames, sample by sample.

Rule (docs/design/equivalence.md): (a) every noise-free frame's PSNR against the reference
(at the reference's auto-exposure gain) >= 45 dB; (b) per lab and metric, the paired
differences new - ref over the n drives (same seeds, starts, speeds): mean m, standard
error SE = sd / sqrt(n). A check is within bound if |m| <= k SE, k = max(2, Bonferroni t
quantile at family-wise 5 % over the run's vision checks, n - 1 dof); all differences 0
(identical inputs, SE = 0) passes; a nonzero m with SE = 0 fails. The table also flags
|m| > 2 SE (the uncorrected bound).

    python experiments/render_equivalence.py run --reference-tree /work/ref
    python experiments/render_equivalence.py run --perturb-principal-point-px 1
    python experiments/render_equivalence.py run --set 'sensors.camera.motion_blur="mid"'
    PYTHONPATH=/work/ref python experiments/render_equivalence.py record --out /tmp/ref.npz
    python experiments/render_equivalence.py compare /tmp/ref.npz /tmp/new.npz
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import pickle
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np

__all__ = [
    "DRIVES",
    "LABS",
    "METRICS",
    "PSNR_MIN_DB",
    "DriveSpec",
    "capture",
    "compare",
    "compare_samples",
    "drive_metrics",
    "evaluate",
    "lab_overrides",
    "load_record",
    "main",
    "paired_check",
    "psnr_db",
    "record",
    "replay",
    "run",
    "save_record",
    "vision_bound",
]

REPO = Path(__file__).resolve().parents[1]
PSNR_MIN_DB = 45.0  # the lab's pixel noise (1.5 grey levels) alone costs 44.6 dB
FAMILY_ALPHA = 0.05
# (name, per-drive RMS metric); valid fractions guard against a renderer that loses tracks
METRICS = (
    ("rot_rms_rad", "discrete rotation"),
    ("Td_rms", "discrete T/d"),
    ("omega_rms_radps", "continuous omega"),
    ("v_rms_mps", "continuous v"),
    ("pose_valid_frac", "pose valid fraction"),
    ("velocity_valid_frac", "velocity valid fraction"),
)
LABS = (
    "ideal", "supersample", "realistic", "distortion", "mount", "relief", "tiles",
    "photometry", "exposure", "rolling_shutter",
)  # fmt: skip
REDUCED_LABS = ("ideal", "realistic")


@dataclasses.dataclass(frozen=True)
class DriveSpec:
    """One scripted drive: start pose (x, y [m], theta [rad]) by a wheels-locked
    displacement, forward speed [m/s], yaw rate 0.3 sin(0.8 t) [rad/s], run seed."""

    name: str
    start: tuple[float, float, float]
    v_mps: float
    seed: int


# the origin and seven points of the relief area (central 12 m x 12 m of the realistic lab)
_STARTS = (
    (0.0, 0.0, 0.0), (2.0, -1.5, 0.7), (-3.0, 2.5, 2.0), (1.0, 4.0, -1.2),
    (4.5, 3.0, 2.8), (-5.0, -4.0, -2.5), (-1.5, -5.0, 1.0), (5.0, -5.0, 0.3),
)  # fmt: skip
_SPEEDS = (("lab", 0.15), ("fast", 0.5))
DRIVES = tuple(
    DriveSpec(f"{sp}{i}", st, v, seed=2 * i + j)
    for i, st in enumerate(_STARTS)
    for j, (sp, v) in enumerate(_SPEEDS)
)
REDUCED_DRIVES = DRIVES[:6]
# (vision frames per drive, noise-free frames per drive, camera ticks between those)
FULL_SIZES, REDUCED_SIZES = (90, 5, 18), (40, 1, 20)


def _toml(v: Any) -> str:
    return json.dumps(v) if isinstance(v, str) else repr(v)


def lab_overrides(lab: str, configs: Path) -> tuple[Path, list[str]]:
    """(config file, overrides) of ``lab``: the ideal lab (default.toml), the realistic lab
    (paper_known_depth.toml), or one realistic source alone on the ideal lab with the
    figures of lab_realistic.toml (experiments/bench_render.py ``configurations``)."""
    from graphnav import config

    if lab == "realistic":
        return configs / "paper_known_depth.toml", []
    real = config.load(configs / "lab_realistic.toml")
    cam, world = real.sensors.camera, real.world
    fields = {
        "ideal": [],
        "supersample": [("sensors.camera.antialias", "supersample"),
                        ("sensors.camera.supersample", 2)],
        "distortion": [(f"sensors.camera.distortion_{k}", getattr(cam, f"distortion_{k}"))
                       for k in ("k1", "k2", "p1", "p2", "k3")],
        "mount": [(f"sensors.camera.{k}", getattr(cam, k))
                  for k in ("mount_yaw_rad", "lever_arm_x_m", "lever_arm_y_m")],
        "relief": [("world.relief_random_count", world.relief_random_count),
                   ("world.relief_area_m", world.relief_area_m)],
        "tiles": [("world.texture", "tiles"), ("world.tile_size_m", world.tile_size_m)],
        "photometry": [(f"sensors.camera.{k}", getattr(cam, k)) for k in (
            "vignetting", "flicker_hz", "flicker_depth", "ae_target_grey", "ae_step_db",
            "ae_gain_max")],
        "exposure": [("sensors.camera.exposure_time_s", cam.exposure_time_s)],
        "rolling_shutter": [("sensors.camera.readout_time_s", cam.readout_time_s)],
    }[lab]  # fmt: skip
    return configs / "default.toml", [f"{k}={_toml(v)}" for k, v in fields]


def _truth_interp(gt: np.ndarray, t: float) -> np.ndarray:
    """(x, y, theta) at true time ``t`` from ground truth rows (t, x, y, theta unwrapped),
    linear (100 Hz samples: < 1e-5 m from the exact arc at 0.5 m/s)."""
    return np.array([np.interp(t, gt[:, 0], gt[:, i]) for i in (1, 2, 3)])


def _rel(a: np.ndarray, b: np.ndarray) -> tuple[float, float, float]:
    """Pose b in the frame of pose a: (x, y [m], theta [rad])."""
    c, s = math.cos(a[2]), math.sin(a[2])
    dx, dy = b[0] - a[0], b[1] - a[1]
    return c * dx + s * dy, -s * dx + c * dy, math.remainder(b[2] - a[2], 2 * math.pi)


def _world(cfg, seed: int, perturb_cx_px: float):
    """World of ``cfg``; with ``perturb_cx_px`` its renderer's principal point moved (the
    calibrated copy and the front-end keep the configured one): the World's ``camera``
    (a cached property) is pre-set to a CeilingCamera of the shifted CameraParams."""
    from graphnav import config
    from graphnav.sim.render.camera import CeilingCamera
    from graphnav.sim.world import World

    world = World(cfg, seed=seed)
    if perturb_cx_px:
        cx = cfg.sensors.camera.cx_px + perturb_cx_px
        shifted = config.apply_overrides(cfg, [f"sensors.camera.cx_px={cx!r}"])
        world.camera = CeilingCamera(
            shifted.world, shifted.sensors.camera, cfg.base_dir, seed=world.seed
        )
    return world


def _drive(cfg, spec: DriveSpec, frames: int, perturb_cx_px: float, on_frame) -> np.ndarray:
    """Run ``spec`` until ``frames`` camera frames; ``on_frame(frame, t_true, world, gain)``
    for each (true tick time [s], auto-exposure gain of its render); returns the ground
    truth rows (t, x, y, theta unwrapped). Steps of a third of the camera period hold at
    most one camera tick (jitter is clipped to a quarter period), so ``last_gain`` after
    a step is the gain of that step's tick."""
    from graphnav.core.measurements import CameraFrame, ControlCommand, GroundTruthSample

    world = _world(cfg, spec.seed, perturb_cx_px)
    world.displace(*spec.start)
    g = world.truth()
    gt = [(0.0, g.x_m, g.y_m, g.theta_rad)]
    ticks: dict[int, tuple[float, float]] = {}  # tick -> (true time, AE gain)
    step, i, n = 1.0 / (3.0 * cfg.sensors.camera.rate_hz), 0, 0
    while n < frames:
        i += 1
        t, seen = i * step, len(world.tilt_log)
        cmd = ControlCommand(t, spec.v_mps, 0.3 * math.sin(0.8 * t))
        samples = world.advance(t, cmd)
        for tick, t_true, _r, _p in world.tilt_log[seen:]:
            ticks[tick] = (t_true, float(getattr(world.camera, "last_gain", 1.0)))
        for s in samples:
            if isinstance(s, GroundTruthSample):
                th = gt[-1][3] + math.remainder(s.theta_rad - gt[-1][3], 2 * math.pi)
                gt.append((s.t_s, s.x_m, s.y_m, th))
            elif isinstance(s, CameraFrame) and n < frames:
                t_true, gain = ticks.pop(s.index)
                on_frame(s, t_true, world, gain)
                n += 1
    g = world.truth()
    th = gt[-1][3] + math.remainder(g.theta_rad - gt[-1][3], 2 * math.pi)
    gt.append((world.t_s, g.x_m, g.y_m, th))
    return np.array(gt)


def drive_metrics(cfg, spec: DriveSpec, frames: int, perturb_cx_px: float = 0.0) -> dict:
    """Front-end RMS errors against truth on one drive with noise on (see METRICS): the
    discrete pose (robot now in the anchor robot frame, T in units of the true d*) and the
    continuous twist against the true mean rates between consecutive processed frames."""
    from graphnav.runtime import closed_loop

    rows: list[tuple] = []  # (sample, true time, stamp) per processed frame
    fe: list = []

    def on_frame(frame, t_true, world, _gain) -> None:
        if not fe:  # the front-end as the closed loop builds it, told the calibrated copy
            calib = world.calibration
            est = SimpleNamespace(estimate=lambda _t=None: _truth_estimate(world, calib))
            fe.append(closed_loop.make_frontend(cfg, calib, est))
        rows.append((fe[0].process(frame), t_true, frame.t_s))

    gt = _drive(cfg, spec, frames, perturb_cx_px, on_frame)
    d = cfg.world.d_star_m
    true_t = {stamp: tt for _s, tt, stamp in rows}
    e_rot, e_td, e_om, e_v = [], [], [], []
    for k, (s, tt, _stamp) in enumerate(rows):
        if s.pose_valid and not s.chain_event and s.anchor_t_s in true_t:
            x, y, th = _rel(_truth_interp(gt, true_t[s.anchor_t_s]), _truth_interp(gt, tt))
            e_rot.append(math.remainder(s.rel_theta_rad - th, 2 * math.pi))
            e_td.append(math.hypot(s.rel_x_over_d - x / d, s.rel_y_over_d - y / d))
        if s.velocity_valid and k > 0:
            t0 = rows[k - 1][1]
            x, _y, th = _rel(_truth_interp(gt, t0), _truth_interp(gt, tt))
            e_om.append(s.omega_radps - th / (tt - t0))
            e_v.append(s.v_over_d_per_s * d - x / (tt - t0))

    def rms(e: list[float]) -> float:
        return float(np.sqrt(np.mean(np.square(e)))) if e else float("nan")

    return {
        "rot_rms_rad": rms(e_rot), "Td_rms": rms(e_td), "omega_rms_radps": rms(e_om),
        "v_rms_mps": rms(e_v), "pose_valid_frac": float(np.mean([r[0].pose_valid for r in rows])),
        "velocity_valid_frac": float(np.mean([r[0].velocity_valid for r in rows])),
    }  # fmt: skip


def _truth_estimate(world, calib) -> SimpleNamespace:
    # the stand-in estimator chains a feature set found after a gap to the true pose
    g = world.truth()
    return SimpleNamespace(
        t_s=g.t_s, x_m=g.x_m, y_m=g.y_m, theta_rad=g.theta_rad, d_star_m=calib.d_star_m
    )


def noise_free_frames(
    cfg, spec: DriveSpec, n: int, every: int, perturb_cx_px: float = 0.0
) -> tuple[np.ndarray, list[float]]:
    """Frames (n, H, W) of every ``every``-th camera frame of ``spec`` with the pixel noise
    off, and the auto-exposure gain each was rendered with."""
    from graphnav import config

    quiet = config.apply_overrides(cfg, ["sensors.camera.pixel_noise_std=0.0"])
    out: list[np.ndarray] = []
    gains: list[float] = []
    count = [0]

    def on_frame(frame, _t, _w, gain: float) -> None:
        count[0] += 1
        if count[0] % every == 0:
            out.append(np.array(frame.image, copy=True))
            gains.append(gain)

    _drive(quiet, spec, n * every, perturb_cx_px, on_frame)
    return np.stack(out), gains


def record(
    out: Path, *, reduced: bool = False, overrides: list[str] = (), perturb_cx_px: float = 0.0,
    frames: int | None = None, psnr_frames: int | None = None, every: int | None = None,
    labs: tuple[str, ...] | None = None,
) -> None:  # fmt: skip
    """Record the fixed set (or the reduced one) with the graphnav / vision on sys.path:
    noise-free frames -> ``out`` (.npz; a directory: one PNG per frame), per-drive vision
    metrics and metadata -> ``out``.json (a directory: vision.json in it)."""
    import cv2

    import graphnav
    from graphnav import config

    cv2.setNumThreads(1)
    configs = Path(graphnav.__file__).resolve().parent / "configs"
    labs = labs or (REDUCED_LABS if reduced else LABS)
    drives = REDUCED_DRIVES if reduced else DRIVES
    sizes = REDUCED_SIZES if reduced else FULL_SIZES
    frames, psnr_frames, every = frames or sizes[0], psnr_frames or sizes[1], every or sizes[2]
    print(f"graphnav from {graphnav.__file__}; {len(labs)} labs x {len(drives)} drives, "
          f"{frames} frames + {psnr_frames} noise-free", flush=True)  # fmt: skip
    arrays: dict[str, np.ndarray] = {}
    gains: dict[str, list[float]] = {}
    vision: dict[str, dict] = {}
    c0 = time.process_time()
    for lab in labs:
        path, ov = lab_overrides(lab, configs)
        cfg = config.apply_overrides(config.load(path), [*ov, *overrides])
        vision[lab] = {}
        for spec in drives:
            key = f"{lab}/{spec.name}"
            arrays[key], gains[key] = noise_free_frames(
                cfg, spec, psnr_frames, every, perturb_cx_px
            )
            vision[lab][spec.name] = drive_metrics(cfg, spec, frames, perturb_cx_px)
        print(f"  {lab:<16} done, {time.process_time() - c0:7.1f} s CPU", flush=True)
    meta = {
        "graphnav": graphnav.__file__, "overrides": list(overrides), "reduced": reduced,
        "perturb_principal_point_px": perturb_cx_px, "frames": frames,
        "psnr_frames": psnr_frames, "every": every,
        "drives": [dataclasses.asdict(d) for d in drives],
    }  # fmt: skip
    save_record(out, arrays, {"meta": meta, "vision": vision, "ae_gains": gains})
    print(f"{sum(len(a) for a in arrays.values())} frames, metrics -> {out}", flush=True)


def save_record(out: Path, frames: dict[str, np.ndarray], doc: dict) -> None:
    """Write a record: ``out`` .npz (frames per "lab/drive") and .json beside it, or a
    directory of PNGs ``<lab>__<drive>__<k>.png`` and vision.json (``doc``)."""
    import cv2

    text = json.dumps(doc, indent=1)
    if out.suffix == ".npz":
        np.savez_compressed(out, **frames)
        out.with_suffix(".json").write_text(text)
        return
    out.mkdir(parents=True, exist_ok=True)
    for key, stack in frames.items():
        for i, img in enumerate(stack):
            cv2.imwrite(str(out / f"{key.replace('/', '__')}__{i}.png"), img,
                        [cv2.IMWRITE_PNG_COMPRESSION, 9])  # fmt: skip
    (out / "vision.json").write_text(text)


def load_record(path: Path) -> tuple[dict[str, np.ndarray], dict]:
    """(frames per "lab/drive", the JSON document) of a record (.npz or directory)."""
    import cv2

    path = Path(path)
    if path.suffix == ".npz":
        with np.load(path) as z:
            return {k: z[k] for k in z.files}, json.loads(path.with_suffix(".json").read_text())
    found: dict[str, list[tuple[int, np.ndarray]]] = {}
    for png in sorted(path.glob("*.png")):
        lab, drive, i = png.stem.split("__")
        img = cv2.imread(str(png), cv2.IMREAD_UNCHANGED)
        found.setdefault(f"{lab}/{drive}", []).append((int(i), img))
    frames = {k: np.stack([im for _i, im in sorted(v, key=lambda e: e[0])])
              for k, v in found.items()}  # fmt: skip
    return frames, json.loads((path / "vision.json").read_text())


def psnr_db(a: np.ndarray, b: np.ndarray) -> float:
    """PSNR [dB] of image b against a (grey levels 0-255): 10 log10(255^2 / MSE); inf when
    equal."""
    mse = float(np.mean((a.astype(np.float64) - b.astype(np.float64)) ** 2))
    return math.inf if mse == 0.0 else 10.0 * math.log10(255.0**2 / mse)


def paired_check(ref: list[float], new: list[float], k: float) -> dict[str, Any]:
    """Paired differences new - ref over the drives: mean, SE = sd / sqrt(n), z = |mean| / SE
    (0 when the mean is 0, inf for a nonzero mean with SE = 0) and ``ok``: z <= k and the
    same drives undefined (NaN) in both."""
    r, s = np.asarray(ref, float), np.asarray(new, float)
    both = ~(np.isnan(r) | np.isnan(s))
    diff = s[both] - r[both]
    n = int(diff.size)
    mean = float(diff.mean()) if n else 0.0
    se = float(np.std(diff, ddof=1) / math.sqrt(n)) if n > 1 else (0.0 if mean == 0 else math.inf)
    z = 0.0 if mean == 0.0 else (math.inf if se == 0.0 else abs(mean) / se)
    same_nan = bool(np.array_equal(np.isnan(r), np.isnan(s)))
    return {"mean": mean, "se": se, "n": n, "z": z, "ok": bool(same_nan and z <= k)}


def vision_bound(n_checks: int, n_drives: int) -> float:
    """k of the rule |mean| <= k SE: max(2, the two-sided Bonferroni t quantile at
    family-wise FAMILY_ALPHA over ``n_checks``, n_drives - 1 dof)."""
    from scipy import stats

    q = 1.0 - FAMILY_ALPHA / (2 * max(n_checks, 1))
    return max(2.0, float(stats.t.ppf(q, max(n_drives - 1, 1))))


def evaluate(ref_path: Path, new_path: Path) -> tuple[float, list[dict[str, Any]]]:
    """(k, rows): one row per lab and check (PSNR min / median over the lab's noise-free
    frames, then each of METRICS) with its figures and ``ok``."""
    fr, doc_r = load_record(ref_path)
    fn, doc_n = load_record(new_path)
    jr, jn = doc_r["vision"], doc_n["vision"]
    labs = [lab for lab in jr if lab in jn]
    k = vision_bound(len(labs) * len(METRICS), max(len(jr[lab]) for lab in labs))
    rows: list[dict[str, Any]] = []
    gr, gn = doc_r.get("ae_gains", {}), doc_n.get("ae_gains", {})
    for lab in labs:
        vals: list[float] = []
        rescaled = 0
        for key in sorted(x for x in fr if x.startswith(f"{lab}/")):
            a, b = fr[key], fn.get(key)
            if b is None or a.shape != b.shape:
                vals.append(-math.inf)  # a frame missing is a failed frame
                continue
            g_ref, g_new = gr.get(key, [1.0] * len(a)), gn.get(key, [1.0] * len(a))
            for x, y, g0, g1 in zip(a, b, g_ref, g_new, strict=True):
                if g0 != g1:  # the AE stepped at another frame: compare at the same gain
                    y = np.clip(y * (g0 / g1), 0.0, 255.0)
                    rescaled += 1
                vals.append(psnr_db(x, y))
        lo = min(vals) if vals else -math.inf
        med = float(np.median(vals)) if vals else math.nan
        rows.append({"lab": lab, "check": "PSNR", "min_db": lo, "median_db": med,
                     "n": len(vals), "ae_rescaled": rescaled,
                     "ok": bool(vals) and lo >= PSNR_MIN_DB})  # fmt: skip
        drives = list(jr[lab])
        for name, _label in METRICS:
            ref = [jr[lab][d][name] for d in drives]
            new = [jn[lab].get(d, {}).get(name, math.nan) for d in drives]
            row = paired_check(ref, new, k)
            rows.append({"lab": lab, "check": name, "reference": float(np.nanmean(ref)), **row})
    return k, rows


def compare(ref_path: Path, new_path: Path) -> int:
    """Print the table of :func:`evaluate` (PASS / FAIL per lab and check); 1 on any FAIL."""
    k, rows = evaluate(ref_path, new_path)
    n_vis = sum(r["check"] != "PSNR" for r in rows)
    print(f"vision bound: |mean| <= {k:.2f} SE (Bonferroni over {n_vis} checks)")
    print(f"{'lab':<16} {'check':<24} {'reference':>11} {'mean diff':>11} {'SE':>10}"
          f" {'|m|/SE':>7} {'2SE':>4}  result")  # fmt: skip
    labels = dict(METRICS)
    fails: list[str] = []
    for r in rows:
        res = "PASS" if r["ok"] else "FAIL"
        if r["check"] == "PSNR":
            print(f"{r['lab']:<16} {'PSNR min / median [dB]':<24} {r['min_db']:>11.2f}"
                  f" {r['median_db']:>11.2f} {r['n']:>10} {'':>7} {'':>4}  {res}"
                  f" (>= {PSNR_MIN_DB:g}; {r['ae_rescaled']} at another AE gain)")  # fmt: skip
            if not r["ok"]:
                fails.append(f"{r['lab']} PSNR {r['min_db']:.2f} dB")
            continue
        flag = "" if r["z"] <= 2.0 else ">2"
        print(f"{r['lab']:<16} {labels[r['check']]:<24} {r['reference']:>11.4g}"
              f" {r['mean']:>+11.3g} {r['se']:>10.3g} {r['z']:>7.2f} {flag:>4}  {res}")  # fmt: skip
        if not r["ok"]:
            fails.append(f"{r['lab']} {labels[r['check']]}: {r['mean']:+.3g} = {r['z']:.1f} SE")
    print("ALL PASS" if not fails else f"FAIL ({len(fails)}): " + "; ".join(fails))
    return 1 if fails else 0


def _record_in(tree: Path, out: Path, extra: list[str]) -> None:
    """``record`` in a subprocess with PYTHONPATH = ``tree``."""
    env = dict(os.environ, PYTHONPATH=str(tree), RERUN_TELEMETRY_ENABLED="false")
    cmd = [sys.executable, str(Path(__file__).resolve()), "record", "--out", str(out), *extra]
    print(f"$ PYTHONPATH={tree} {' '.join(cmd[1:])}", flush=True)
    subprocess.run(cmd, env=env, check=True)


def run(args: argparse.Namespace) -> int:
    """The full harness: reference record (reused if --reference-record exists), this
    tree's record with --set / --perturb-principal-point-px, then :func:`compare`."""
    work = Path(args.workdir or tempfile.mkdtemp(prefix="graphnav-equiv-"))
    work.mkdir(parents=True, exist_ok=True)
    common = ["--reduced"] if args.reduced else []
    ref = Path(args.reference_record) if args.reference_record else work / "reference.npz"
    if not ref.exists():
        tree, tmp = args.reference_tree, None
        if tree is None:
            tmp = work / "reference-tree"
            subprocess.run(["git", "-C", str(REPO), "worktree", "add", "--detach", str(tmp),
                            args.reference], check=True)  # fmt: skip
            tree = tmp
        try:
            _record_in(Path(tree), ref, common)
        finally:
            if tmp is not None:
                subprocess.run(["git", "-C", str(REPO), "worktree", "remove", "--force",
                                str(tmp)], check=True)  # fmt: skip
    new = work / "new.npz"
    extra = [*common, *(f"--set={s}" for s in args.set)]
    if args.perturb_principal_point_px:
        extra.append(f"--perturb-principal-point-px={args.perturb_principal_point_px}")
    _record_in(Path(args.new_tree or REPO), new, extra)
    return compare(ref, new)


def capture(config_path: Path, out: Path, duration_s: float) -> None:
    """Closed loop of ``config_path``; store the frames the front-end processed and the
    calibrated copy it was told (K, distortion, mount yaw, lever arm, d*, [vision])."""
    import graphnav.runtime.closed_loop as pl  # the loop's module: it looks make_frontend up
    from graphnav import config as config_mod

    cfg = config_mod.load(config_path)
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
    np.savez_compressed(
        out, images=np.stack(frames), t_s=np.array(times), K=np.asarray(c.K, float),
        dist_coeffs=np.asarray(c.dist_coeffs, float), mount_yaw_rad=float(c.mount_yaw_rad),
        lever_arm_m=np.asarray(c.lever_arm_m, float), d_star_m=float(c.d_star_m),
        vision_params_pickle=np.frombuffer(pickle.dumps(cfg.vision), dtype=np.uint8),
    )  # fmt: skip
    print(f"{len(frames)} frames of {config_path} -> {out}")


def replay(frames_npz: Path, out: Path, overrides: dict[str, str] | None = None) -> None:
    """The front-end on PYTHONPATH over captured frames (d* constant, no anchor re-seed);
    every VisionSample field -> ``out``. ``overrides``: [vision] fields to replace."""
    import cv2

    from graphnav.core.measurements import CameraFrame
    from vision.frontend import Frontend

    cv2.setNumThreads(1)
    d = np.load(frames_npz)
    d_star_m = float(d["d_star_m"])
    params = pickle.loads(d["vision_params_pickle"].tobytes())  # the config's [vision]
    if overrides:
        params = dataclasses.replace(params, **overrides)
    images = d["images"]
    fe = Frontend(
        params, d["K"], (images.shape[2], images.shape[1]), dist_coeffs=d["dist_coeffs"],
        mount_yaw_rad=float(d["mount_yaw_rad"]), lever_arm_m=tuple(d["lever_arm_m"]),
        d_star_callback=lambda _t: d_star_m,
    )  # fmt: skip
    rows, cpu = [], []
    for i, (t_s, img) in enumerate(zip(d["t_s"], images, strict=True)):
        c0 = time.thread_time()
        rows.append(dataclasses.asdict(fe.process(CameraFrame(float(t_s), i, img))))
        cpu.append(time.thread_time() - c0)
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


def compare_samples(a_npz: Path, b_npz: Path) -> int:
    """Largest difference per sample field of two replays; 1 if a field differs in kind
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
        print(f"{k:<26}{float(diff.max()) if diff.size else 0.0:>14.3g}")
    return 1 if bad else 0


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("record", help="record the fixed set with the tree on PYTHONPATH")
    r.add_argument(
        "--out",
        type=Path,
        required=True,
        help="F.npz (metrics: F.json beside) or a directory (PNGs, vision.json)",
    )
    for p in (r, run_p := sub.add_parser("run", help="reference and this tree, then compare")):
        p.add_argument("--reduced", action="store_true", help="the test suite's reduced set")
        p.add_argument(
            "--set",
            action="append",
            default=[],
            metavar="KEY=VALUE",
            help="config override on every lab (the new tree only in run)",
        )
        p.add_argument(
            "--perturb-principal-point-px",
            type=float,
            default=0.0,
            help="move cx of the renderer alone by this [px] (new tree in run)",
        )
    r.add_argument("--frames", type=int, help="camera frames per vision drive (90; reduced 40)")
    r.add_argument("--psnr-frames", type=int, help="noise-free frames per drive (5; reduced 1)")
    r.add_argument("--labs", help="comma-separated subset of: " + ",".join(LABS))
    run_p.add_argument("--reference", default="render-reference", help="git revision")
    run_p.add_argument("--reference-tree", type=Path, help="a checkout instead of --reference")
    run_p.add_argument("--reference-record", help="reuse this reference record (made if absent)")
    run_p.add_argument("--new-tree", type=Path, help="tree under test (default: this one)")
    run_p.add_argument("--workdir", help="where the records go (default: a new temp dir)")
    c = sub.add_parser("compare", help="compare two records")
    c.add_argument("ref", type=Path)
    c.add_argument("new", type=Path)
    cap = sub.add_parser("capture", help="store the frames a closed loop's front-end saw")
    cap.add_argument("config", type=Path)
    cap.add_argument("out", type=Path)
    cap.add_argument("--duration", type=float, default=10.0)
    rp = sub.add_parser("replay", help="the front-end on PYTHONPATH over captured frames")
    rp.add_argument("frames", type=Path)
    rp.add_argument("out", type=Path)
    rp.add_argument("--discrete", help="[vision] discrete_method override")
    rp.add_argument("--continuous", help="[vision] continuous_method override")
    sm = sub.add_parser("samples", help="largest difference per field of two replays")
    sm.add_argument("a", type=Path)
    sm.add_argument("b", type=Path)
    return ap  # fmt: skip


def main() -> int:
    args = _parser().parse_args()
    if args.cmd == "record":
        record(
            args.out, reduced=args.reduced, overrides=args.set,
            perturb_cx_px=args.perturb_principal_point_px, frames=args.frames,
            psnr_frames=args.psnr_frames,
            labs=tuple(args.labs.split(",")) if args.labs else None,
        )  # fmt: skip
    elif args.cmd == "run":
        return run(args)
    elif args.cmd == "compare":
        return compare(args.ref, args.new)
    elif args.cmd == "capture":
        capture(args.config, args.out, args.duration)
    elif args.cmd == "replay":
        over = {"discrete_method": args.discrete, "continuous_method": args.continuous}
        replay(args.frames, args.out, {k: v for k, v in over.items() if v})
    else:
        return compare_samples(args.a, args.b)
    return 0


if __name__ == "__main__":
    sys.exit(main())
