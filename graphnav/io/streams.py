"""Imported streams -> run-log samples: stamp checks, frames, atomic writing.

Importers (bags, CSV, TUM) fill a :class:`RawLog` with integer-nanosecond stamps per
stream, in the source's order. :func:`convert` checks the stamps of every stream
(:func:`check_stamps`: time running backwards is an error naming the stream and the
sample; duplicates, gaps and early streams are notes, every sample is kept), converts
them to run-log seconds, ``t_s = (t_ns - origin_ns) / 1e9`` with ``origin_ns`` the
earliest stamp of any stream (or the map's ``time_origin``), and builds the config from
the packaged ``default.toml`` (rates measured from the log, the source's camera
intrinsics and wheel geometry, the map's ``[config]``); :func:`write_runlog` writes the
run log into a temporary folder that :func:`finish_output` renames (graphnav/io/importer.py).

Ground truth with ``groundtruth_frame = "initial_pose"`` is expressed in the run's world
frame, ``T_world_robot(t) = T_mocap_robot(t0)^-1 T_mocap_robot(t)`` (evo's convention;
docs/design/runtime.md, "Logs in and out").
"""

from __future__ import annotations

import hashlib
import math
import os
import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from graphnav import config as config_mod
from graphnav.config.packaged import CONFIG_DIR
from graphnav.core.errors import UserError
from graphnav.core.measurements import (
    CameraFrame,
    ControlCommand,
    EncoderSample,
    GroundTruthSample,
    GyroSample,
    OrientationSample,
    PositionFixSample,
    wrap_angle,
)
from graphnav.logs.stamps import GAP_FACTOR, stamp_issues

__all__ = [
    "DEFAULT_CONFIG",
    "RawLog",
    "Stream",
    "build_config",
    "check_stamps",
    "convert",
    "discard",
    "finish_output",
    "prepare_temp_dir",
    "source_sha256",
    "write_runlog",
]

DEFAULT_CONFIG = CONFIG_DIR / "default.toml"


@dataclass
class Stream:
    """One imported stream: integer-ns stamps and float columns of the same length."""

    name: str  # run-log stream name (encoder, gyro, ...)
    source: str  # where it came from (topic or file), for messages
    t_ns: list[int] = field(default_factory=list)
    cols: dict[str, list[float]] = field(default_factory=dict)

    def append(self, t_ns: int, **values: float) -> None:
        self.t_ns.append(int(t_ns))
        for k, v in values.items():
            self.cols.setdefault(k, []).append(float(v))

    def __len__(self) -> int:
        return len(self.t_ns)


@dataclass
class RawLog:
    """Everything an importer read, before conversion."""

    source: Path
    source_format: str
    streams: dict[str, Stream] = field(default_factory=dict)
    encoder_kind: str = "twist"  # "twist" (v, omega) or "wheels" (left/right positions, rad)
    camera_ns: list[int] = field(default_factory=list)  # stamps of the stored frames
    camera_source: str = ""
    camera_info: dict[str, Any] | None = None
    mapping: dict[str, Any] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    field_counts: dict[str, Any] = field(default_factory=dict)  # per-message checks (meta.json)


def source_sha256(path: Path) -> str:
    """sha256 of a file, or of a folder's files (name and bytes, sorted by name)."""
    h = hashlib.sha256()
    files = sorted(p for p in path.rglob("*") if p.is_file()) if path.is_dir() else [path]
    for p in files:
        if path.is_dir():
            h.update(str(p.relative_to(path)).encode() + b"\0")
        with p.open("rb") as f:
            for chunk in iter(lambda f=f: f.read(1 << 20), b""):
                h.update(chunk)
    return h.hexdigest()


def check_stamps(name: str, t_ns: np.ndarray) -> list[str]:
    """Notes on one stream's stamps (graphnav/logs/stamps.py); UserError if time runs
    backwards."""
    notes: list[str] = []
    if t_ns.size < 2:
        return notes
    issues = stamp_issues(t_ns)
    d = issues.intervals
    if issues.backwards.size:
        i = int(issues.backwards[0]) + 1
        raise UserError(
            f"{name}: time runs backwards at sample {i}: {t_ns[i] / 1e9:.9f} s after "
            f"{t_ns[i - 1] / 1e9:.9f} s ({issues.backwards.size} such steps)"
        )
    if issues.duplicates.size:
        first = int(issues.duplicates[0]) + 1
        notes.append(
            f"{name}: {issues.duplicates.size} duplicate stamps (first at sample {first}); "
            "all kept, in recorded order"
        )
    gaps = issues.gaps
    if gaps.size:
        med = issues.median_interval
        worst = int(gaps[np.argmax(d[gaps])])
        notes.append(
            f"{name}: {gaps.size} gaps over {GAP_FACTOR:g}x the median interval "
            f"({med / 1e6:.3f} ms); longest {d[worst] / 1e9:.3f} s after sample {worst}"
        )
    return notes


def _rate_hz(t_ns: np.ndarray) -> float:
    if t_ns.size < 2 or t_ns[-1] <= t_ns[0]:
        return 0.0
    return round(float((t_ns.size - 1) / ((t_ns[-1] - t_ns[0]) / 1e9)), 3)


def _encoder_samples(
    t_s: np.ndarray, cols: dict[str, np.ndarray], kind: str, geom, first_dt_s: float | None
) -> tuple[list[EncoderSample], list[str]]:
    """EncoderSamples from odometry twist or from wheel positions ((2a), (2b), erratum 1)."""
    notes = []
    n = t_s.size
    dt = np.diff(t_s, prepend=np.nan)
    pos = np.diff(t_s)
    median_dt = float(np.median(pos[pos > 0])) if np.any(pos > 0) else 0.0
    if n:
        dt[0] = first_dt_s if first_dt_s and first_dt_s > 0 else median_dt
    r, b, tpr = geom.wheel_radius_m, geom.axle_track_m, geom.ticks_per_rev
    if kind == "wheels":
        if not (r > 0 and b > 0):
            raise UserError(
                "encoder: JointState wheel positions need wheel_radius_m and axle_track_m "
                "under [encoder] in the --map file"
            )
        left, right = cols["left_rad"], cols["right_rad"]
        with np.errstate(divide="ignore", invalid="ignore"):
            v_l = r * np.diff(left, prepend=np.nan) / dt
            v_r = r * np.diff(right, prepend=np.nan) / dt
        v = 0.5 * (v_l + v_r)  # (2a)
        w = (v_r - v_l) / b  # (2b), CCW positive (erratum 1)
        ticks_l = np.rint(left * tpr / (2 * math.pi)) if tpr else np.zeros(n)
        ticks_r = np.rint(right * tpr / (2 * math.pi)) if tpr else np.zeros(n)
        keep = np.arange(1, n)  # the first reading is the reference of the second interval
        notes.append("encoder: the first wheel-position reading is the reference (no interval)")
    else:
        v, w = cols["v_mps"], cols["omega_radps"]
        keep = np.arange(n)
        if r > 0 and b > 0 and tpr:
            # Cumulative wheel travel of the twist, quantised to ticks (diagnostic only:
            # the estimators use v, omega and dt).
            travel_l = np.cumsum((v - 0.5 * b * w) * dt)
            travel_r = np.cumsum((v + 0.5 * b * w) * dt)
            ticks_l = np.rint(travel_l / (2 * math.pi * r) * tpr)
            ticks_r = np.rint(travel_r / (2 * math.pi * r) * tpr)
        else:
            ticks_l = ticks_r = np.zeros(n)
    nan = np.full(n, np.nan)
    v_var, w_var = cols.get("v_var_m2ps2", nan), cols.get("omega_var_rad2ps2", nan)
    samples = [
        EncoderSample(
            float(t_s[i]), int(ticks_l[i]), int(ticks_r[i]), float(dt[i]), float(v[i]),
            float(w[i]), _var(v_var[i]), _var(w_var[i]),
        )
        for i in keep
    ]  # fmt: skip
    bad = int(np.sum(dt[keep] <= 0)) if keep.size else 0
    if bad:
        notes.append(
            f"encoder: {bad} samples with a zero interval (duplicate stamps): kept in the run "
            "log; the back-ends reject and count them"
        )
    return samples, notes


def _var(value: float) -> float:
    """A variance column's value as a float; NaN as :data:`math.nan` itself, the
    dataclass default (so that a sample without a variance equals a default one)."""
    return math.nan if math.isnan(value) else float(value)


def _orientation_samples(t_s: np.ndarray, cols: dict[str, np.ndarray]) -> list:
    """OrientationSamples (already in base_link: graphnav/io/bag_import.py)."""
    yaw, roll, pitch, var = (cols[k] for k in ("yaw_rad", "roll_rad", "pitch_rad",
                                                "yaw_var_rad2"))  # fmt: skip
    return [
        OrientationSample(
            float(t_s[i]), wrap_angle(float(yaw[i])), float(roll[i]), float(pitch[i]), _var(var[i])
        )  # fmt: skip
        for i in range(t_s.size)
    ]


def _gps_samples(t_s: np.ndarray, cols: dict[str, np.ndarray]) -> tuple[list, dict[str, float]]:
    """PositionFixSamples in the ENU plane at the first fix, and that origin
    (graphnav/io/gps.py)."""
    from graphnav.io.gps import enu_of_fixes

    east, north, origin = enu_of_fixes(cols["lat_deg"], cols["lon_deg"], cols["alt_m"])
    status, vx, vy = cols["status"], cols["var_x_m2"], cols["var_y_m2"]
    samples = [
        PositionFixSample(
            float(t_s[i]), float(east[i]), float(north[i]), int(status[i]), _var(vx[i]), _var(vy[i])
        )  # fmt: skip
        for i in range(t_s.size)
    ]
    return samples, origin


def _groundtruth_samples(t_s: np.ndarray, cols: dict[str, np.ndarray], frame: str) -> list:
    x, y, th = cols["x_m"], cols["y_m"], cols["theta_rad"]
    if frame == "initial_pose" and t_s.size:
        # T_world_robot = T_mocap_robot(t0)^-1 T_mocap_robot(t)
        c0, s0 = math.cos(th[0]), math.sin(th[0])
        dx, dy = x - x[0], y - y[0]
        x, y = c0 * dx + s0 * dy, -s0 * dx + c0 * dy
        th = th - th[0]
    nan = np.full(t_s.size, np.nan)
    v = cols.get("v_mps", nan)
    w = cols.get("omega_radps", nan)
    return [
        GroundTruthSample(
            float(t_s[i]),
            float(x[i]),
            float(y[i]),
            wrap_angle(float(th[i])),
            float(v[i]),
            float(w[i]),
            float("nan"),  # the gyro bias is not observed by motion capture
        )
        for i in range(t_s.size)
    ]


def build_config(raw: RawLog, rates: dict[str, float], tmap) -> config_mod.Config:
    """default.toml + rates, camera intrinsics, wheel geometry and the map's [config]."""
    cfg = config_mod.load(DEFAULT_CONFIG)
    sets: list[tuple[str, Any]] = []
    rate_key = {
        "encoder": "sensors.encoder.rate_hz",
        "gyro": "sensors.gyro.rate_hz",
        "camera": "sensors.camera.rate_hz",
        "groundtruth": "sensors.groundtruth.rate_hz",
    }
    for name, key in rate_key.items():
        if rates.get(name, 0.0) > 0:
            sets.append((key, rates[name]))
    ci = raw.camera_info
    if ci:
        K = ci["K"]
        sets += [
            ("sensors.camera.width_px", int(ci["width"])),
            ("sensors.camera.height_px", int(ci["height"])),
            ("sensors.camera.fx_px", float(K[0])),
            ("sensors.camera.fy_px", float(K[4])),
            ("sensors.camera.cx_px", float(K[2])),
            ("sensors.camera.cy_px", float(K[5])),
        ]
        D = list(ci["D"])
        if ci["distortion_model"] in ("plumb_bob", "") and len(D) == 5:
            # plumb_bob = OpenCV order k1, k2, p1, p2, k3; the front-end undistorts the
            # tracked points with them (vision/undistort.py).
            names = ("k1", "k2", "p1", "p2", "k3")
            sets += [(f"sensors.camera.distortion_{n}", float(d)) for n, d in zip(names, D)]
    g = tmap.encoder
    if g.wheel_radius_m > 0:
        sets.append(("robot.wheel_radius_m", g.wheel_radius_m))
    if g.axle_track_m > 0:
        sets.append(("robot.axle_track_m", g.axle_track_m))
    if g.ticks_per_rev > 0:
        sets.append(("sensors.encoder.ticks_per_rev", g.ticks_per_rev))
    sets += list(tmap.config.items())
    for key, value in sets:
        try:
            cfg = config_mod.override(cfg, key, value)
        except (config_mod.ConfigError, KeyError, TypeError, ValueError) as exc:
            raise UserError(f"{tmap.source}: config {key} = {value!r}: {exc}") from None
    return cfg


def convert(raw: RawLog, tmap) -> tuple[list[Any], config_mod.Config, dict[str, Any]]:
    """(samples, config, import record for meta.json) of a RawLog; UserError on bad input."""
    streams = {k: s for k, s in raw.streams.items() if len(s)}
    has_camera = bool(raw.camera_ns)
    if not streams and not has_camera:
        raise UserError(f"{raw.source}: no mappable stream (see graphnav import --list)")
    notes = list(raw.notes)
    stamps = {k: np.asarray(s.t_ns, dtype=np.int64) for k, s in streams.items()}
    if has_camera:
        stamps["camera"] = np.asarray(raw.camera_ns, dtype=np.int64)
    for name, t in stamps.items():
        src = streams[name].source if name in streams else raw.camera_source
        notes += check_stamps(f"{src} ({name})", t)
    starts = {k: int(t[0]) for k, t in stamps.items()}
    if tmap.time_origin == "first":
        origin_ns = min(starts.values())
    else:
        origin_ns = int(round(float(tmap.time_origin) * 1e9))
    latest = max(starts.values())
    if latest - min(starts.values()) > 1e9:
        first = min(starts, key=starts.get)
        notes.append(
            f"{first} starts {(latest - starts[first]) / 1e9:.3f} s before the last stream to "
            f"start ({max(starts, key=starts.get)}); its early samples are kept"
        )
    rates = {k: _rate_hz(t) for k, t in stamps.items()}
    cfg = build_config(raw, rates, tmap)

    def secs(t: np.ndarray) -> np.ndarray:
        return (t - origin_ns) / 1e9

    samples: list[Any] = []
    gps_origin: dict[str, float] = {}
    for name, s in streams.items():
        t_s = secs(stamps[name])
        cols = {k: np.asarray(v, dtype=float) for k, v in s.cols.items()}
        if name == "gyro":
            w_var = cols.get("omega_var_rad2ps2", np.full(t_s.size, np.nan))
            samples += [
                GyroSample(float(t), float(w), _var(var))
                for t, w, var in zip(t_s, cols["omega_radps"], w_var)
            ]
        elif name == "orientation":
            samples += _orientation_samples(t_s, cols)
        elif name == "gps":
            fixes, gps_origin = _gps_samples(t_s, cols)
            samples += fixes
        elif name == "encoder":
            first_dt = float(t_s[0]) if tmap.time_origin != "first" else None
            enc, enc_notes = _encoder_samples(t_s, cols, raw.encoder_kind, tmap.encoder, first_dt)
            samples += enc
            notes += enc_notes
        elif name == "groundtruth":
            samples += _groundtruth_samples(t_s, cols, tmap.groundtruth_frame)
        elif name == "command":
            nan = float("nan")
            samples += [
                ControlCommand(float(t), float(v), float(w), nan)
                for t, v, w in zip(t_s, cols["v_mps"], cols["omega_radps"])
            ]
    if has_camera:
        empty = np.zeros((0, 0), dtype=np.uint8)
        samples += [CameraFrame(float(t), i, empty) for i, t in enumerate(secs(stamps["camera"]))]
    record = {
        "source": str(raw.source),
        "source_format": raw.source_format,
        "source_sha256": source_sha256(raw.source),
        "mapping": raw.mapping,
        "map": tmap.as_dict(),
        "time_origin_ns": origin_ns,
        "rates_hz": rates,
        "notes": notes,
    }
    if raw.field_counts:
        record["checks"] = raw.field_counts
    if gps_origin:
        record["gps_origin"] = gps_origin
    if raw.camera_info:
        record["camera_info"] = raw.camera_info
    return samples, cfg, record


def prepare_temp_dir(out: Path) -> Path:
    """A fresh temporary folder beside ``out`` (same file system, for the rename)."""
    out = Path(out)
    if out.exists():
        raise UserError(f"--out {out}: exists already (an import never overwrites)")
    out.parent.mkdir(parents=True, exist_ok=True)
    return Path(tempfile.mkdtemp(prefix=f".{out.name}.partial-", dir=out.parent))


def finish_output(tmp: Path, out: Path) -> Path:
    """Rename the finished temporary folder to ``out``."""
    os.replace(tmp, out)
    return out


def discard(tmp: Path) -> None:
    """Remove a temporary folder after a failure."""
    shutil.rmtree(tmp, ignore_errors=True)


def write_runlog(
    tmp: Path, samples: list[Any], cfg, record: dict, images_meta: dict | None
) -> dict[str, int]:
    """The run log of the imported samples into ``tmp``; returns the stream counts
    (also ``record["counts"]``, in meta.json)."""
    from graphnav.logs.runlog import STREAMS, RunLogWriter

    writer = RunLogWriter(cfg, seed=0)
    writer.extend(samples)
    record["counts"] = {name: writer.count(name) for name in STREAMS if writer.count(name)}
    writer.extra["import"] = record
    if images_meta:
        writer.extra["images"] = images_meta
    writer.write(tmp)
    return record["counts"]
