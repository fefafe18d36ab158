"""Run log: an open, documented on-disk format for everything a run produced.

A run log is a folder: ``meta.json`` (schema ``graphnav-runlog`` version 3, the seed, the
full config, the stream counts, ``extra``, ``complete``), ``groundtruth.tum`` and one
``<stream>.npz`` per non-empty stream (one 1-D array per column, time order; columns are
the fields of the :mod:`graphnav.core.measurements` dataclass of the same name, units in
the names), plus the optional camera-image archive (:mod:`graphnav.logs.images`).
Version 3 adds the ``orientation`` and ``gps`` streams and the messages' own variances
(:data:`VARIANCE_COLUMNS`: written only when some value is not NaN, read as NaN when
absent). Versions 1 (no archive) and 2 (no variances) are read unchanged, their
absent columns taking the field's default. Writing is deterministic (the same samples give
the same bytes) and incremental (:meth:`RunLogWriter.open`: a killed run leaves a
readable log, chunks under ``partial/``, ``"complete": false``); readers cut an
incomplete log's streams at the same time. TUM: ``t x y z qx qy qz qw`` per line, z = 0,
the yaw quaternion (evo's format). The format in full: docs/design/runtime.md, "The run
log format".
"""

from __future__ import annotations

import dataclasses
import io
import json
import math
import operator
import os
import shutil
import zipfile
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from graphnav.core.measurements import (
    CameraFrame,
    ControlCommand,
    EncoderSample,
    GroundTruthSample,
    GyroSample,
    OrientationSample,
    PositionFixSample,
    StateEstimate,
    VisionSample,
)

__all__ = [
    "PARTIAL_DIR",
    "RunLogError",
    "RunLogWriter",
    "SCHEMA_VERSION",
    "STREAMS",
    "VARIANCE_COLUMNS",
    "copy_streams",
    "info",
    "is_complete",
    "read_meta",
    "read_npz",
    "read_runlog",
    "read_tum",
    "samples_from_runlog",
    "stored_streams",
    "write_npz",
    "write_tum",
    "yaw_quaternion",
]

SCHEMA_VERSION = 3
_FIXED_DATE = (1980, 1, 1, 0, 0, 0)


#: stream name -> (dataclass, columns); the order is the tie-break order at equal times.
def _names(cls: type) -> tuple[str, ...]:
    return tuple(f.name for f in dataclasses.fields(cls))


# Commands sort AFTER the sensor samples of the same time: in the closed loop the
# command at t_k is computed from the samples up to and including t_k.
STREAMS: dict[str, tuple[type, tuple[str, ...]]] = {
    "groundtruth": (GroundTruthSample, _names(GroundTruthSample)),
    "encoder": (EncoderSample, _names(EncoderSample)),
    "gyro": (GyroSample, _names(GyroSample)),
    "orientation": (OrientationSample, _names(OrientationSample)),
    "gps": (PositionFixSample, _names(PositionFixSample)),
    "camera": (CameraFrame, ("t_s", "index")),
    "vision": (VisionSample, _names(VisionSample)),
    "command": (ControlCommand, _names(ControlCommand)),
    "estimate": (
        StateEstimate,
        ("t_s", "x_m", "y_m", "theta_rad", "v_mps", "omega_radps", "gyro_bias_radps",
         "d_star_m", "d_star_var_m2", "P_pose"),
    ),
}  # fmt: skip
_STREAM_OF_TYPE = {cls: name for name, (cls, _) in STREAMS.items()}
_INT_COLUMNS = {"ticks_left", "ticks_right", "index", "anchor_id", "n_features",
                "revisit_anchor_id", "status"}  # fmt: skip
_BOOL_COLUMNS = {"chain_event", "pose_valid", "velocity_valid"}
#: The messages' own variances (schema 3): a final stream file holds such a column only
#: when some value is not NaN (a simulated log's files stay those of schema 2); an absent
#: column reads as NaN, the field's default ("not given").
VARIANCE_COLUMNS = frozenset(
    {"v_var_m2ps2", "omega_var_rad2ps2", "yaw_var_rad2", "var_x_m2", "var_y_m2"}
)


class RunLogError(ValueError):
    """A run log that cannot be read, naming the file and what is wrong."""


def _column_array(name: str, values: list[Any]) -> np.ndarray:
    if name in _INT_COLUMNS:
        return np.asarray(values, dtype=np.int64)
    if name in _BOOL_COLUMNS:
        return np.asarray(values, dtype=bool)
    if name == "reason":
        return np.asarray(values, dtype=str) if values else np.zeros(0, dtype="<U1")
    if name == "P_pose":
        return np.asarray(values, dtype=np.float64).reshape(-1, 3, 3)
    return np.asarray(values, dtype=np.float64)


def _columns(cols: tuple[str, ...], rows: Sequence[Any]) -> dict[str, np.ndarray]:
    """The column arrays of the samples ``rows`` (one attrgetter per row, transposed)."""
    if len(cols) < 2 or not rows:
        return {c: _column_array(c, [getattr(s, c) for s in rows]) for c in cols}
    table = zip(*map(operator.attrgetter(*cols), rows), strict=True)
    return {c: _column_array(c, list(v)) for c, v in zip(cols, table, strict=True)}


# .npy headers by (dtype, shape) of C-ordered arrays: a header depends on nothing else
_NPY_HEADERS: dict[tuple[str, tuple[int, ...]], bytes] = {}
_NPY_HEADERS_MAX = 256


def _npy_bytes(arr: np.ndarray) -> bytes:
    """``arr`` as ``.npy`` bytes, the same bytes as ``np.lib.format.write_array`` writes
    (its header kept per dtype and shape for C-ordered arrays of plain dtypes)."""
    key = (arr.dtype.str, arr.shape)
    header = _NPY_HEADERS.get(key)
    if header is not None and arr.flags.c_contiguous:
        return header + arr.tobytes()
    buf = io.BytesIO()
    np.lib.format.write_array(buf, arr, allow_pickle=False)
    data = buf.getvalue()
    if arr.flags.c_contiguous and not arr.dtype.hasobject and arr.dtype.names is None:
        if len(_NPY_HEADERS) >= _NPY_HEADERS_MAX:
            _NPY_HEADERS.clear()
        _NPY_HEADERS[key] = data[: len(data) - arr.nbytes]
    return data


def write_npz(path: str | Path, columns: Mapping[str, np.ndarray]) -> None:
    """Deterministic ``.npz``: one ``<column>.npy`` per column, fixed zip dates, deflated."""
    _write_npz_to(path, columns)


def _atomic_write_npz(path: Path, columns: Mapping[str, np.ndarray]) -> None:
    """A partial chunk (read back by :func:`read_npz`, deleted by ``write``): stored, not
    deflated (the run's own time; the final files stay deflated)."""
    tmp = path.with_name(path.name + ".tmp")
    _write_npz_to(tmp, columns, zipfile.ZIP_STORED)
    os.replace(tmp, path)


def _atomic_write_text(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)


def _write_npz_to(
    path: str | Path, columns: Mapping[str, np.ndarray], compression: int = zipfile.ZIP_DEFLATED
) -> None:
    """The archive is built in memory and written in one call (the same bytes, no seeks)."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=compression) as zf:
        for name, arr in columns.items():
            info = zipfile.ZipInfo(f"{name}.npy", date_time=_FIXED_DATE)
            info.compress_type = compression
            info.external_attr = 0o644 << 16
            zf.writestr(info, _npy_bytes(np.asarray(arr)))
    Path(path).write_bytes(buf.getvalue())


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"meta.json: cannot serialise {type(obj).__name__}")


def _versions() -> dict[str, str]:
    import importlib.metadata

    import cv2

    try:
        own = importlib.metadata.version("graphnav")
    except importlib.metadata.PackageNotFoundError:
        own = "unknown"
    return {
        "graphnav": own,
        "numpy": np.__version__,
        "opencv": cv2.__version__,
    }


def _config_table(cfg: Any) -> tuple[dict[str, Any], str | None]:
    """(TOML-like config table without base_dir, base_dir) from a Config or a dict."""
    if cfg is None:
        return {}, None
    table = dataclasses.asdict(cfg) if dataclasses.is_dataclass(cfg) else dict(cfg)
    base_dir = table.pop("base_dir", None)
    return table, base_dir


PARTIAL_DIR = "partial"
_BY_TIME = operator.attrgetter("t_s")


class RunLogWriter:
    """Collects samples per stream in memory; ``write(dir)`` writes the run log.

    ``add(sample)`` accepts the measurement dataclasses listed in :data:`STREAMS`
    (CameraFrame: only t_s and index are kept). Samples should be added in time
    order per stream; ``write`` sorts each stream by time (stable) anyway.
    ``open(dir)`` first makes the writing incremental (module docstring): a run that
    dies before ``write`` leaves a readable log marked incomplete.
    """

    def __init__(
        self, config: Any = None, seed: int | None = None, *, chunk_rows: int = 256
    ) -> None:
        if chunk_rows < 1:
            raise ValueError(f"chunk_rows: must be >= 1, got {chunk_rows}")
        self.config = config
        self.seed = seed
        self.chunk_rows = chunk_rows
        self.extra: dict[str, Any] = {}
        self._rows: dict[str, list[Any]] = {name: [] for name in STREAMS}
        self._dir: Path | None = None
        self._flushed: dict[str, int] = {name: 0 for name in STREAMS}
        self._chunks: dict[str, int] = {name: 0 for name in STREAMS}

    def open(self, out_dir: str | Path, *, cfg: Any = None, seed: int | None = None) -> Path:
        """Start incremental writing into DIR: meta.json (``"complete": false``) now,
        stream chunks as samples come (see the module docstring); returns DIR."""
        out = Path(out_dir)
        (out / PARTIAL_DIR).mkdir(parents=True, exist_ok=True)
        for stale in (out / PARTIAL_DIR).glob("*.npz"):
            stale.unlink()
        if cfg is not None:
            self.config = cfg
        if seed is not None:
            self.seed = seed
        self._dir = out
        self._write_meta(out, complete=False, counts={})
        return out

    def add(self, sample: Any) -> None:
        """Append one sample to its stream (by type)."""
        name = _STREAM_OF_TYPE.get(type(sample))
        if name is None:
            raise TypeError(f"RunLogWriter.add: no run-log stream for {type(sample).__name__}")
        rows = self._rows[name]
        rows.append(sample)
        if self._dir is not None and len(rows) - self._flushed[name] >= self.chunk_rows:
            self._flush_stream(name)

    def flush(self) -> None:
        """Write every stream's samples added since the last chunk (incremental mode)."""
        if self._dir is None:
            return
        for name in STREAMS:
            if len(self._rows[name]) > self._flushed[name]:
                self._flush_stream(name)

    def _flush_stream(self, name: str) -> None:
        _, cols = STREAMS[name]
        rows = self._rows[name][self._flushed[name] :]
        rows = sorted(rows, key=_BY_TIME)
        path = self._dir / PARTIAL_DIR / f"{name}.{self._chunks[name]:06d}.npz"
        _atomic_write_npz(path, _columns(cols, rows))
        self._chunks[name] += 1
        self._flushed[name] = len(self._rows[name])

    def extend(self, samples: Iterable[Any]) -> None:
        """Append many samples."""
        for s in samples:
            self.add(s)

    def count(self, stream: str) -> int:
        """Number of samples in ``stream`` so far."""
        return len(self._rows[stream])

    def columns(self, stream: str) -> dict[str, np.ndarray]:
        """The column arrays of one stream, time-sorted; a :data:`VARIANCE_COLUMNS`
        column that is NaN throughout is left out (read back as NaN)."""
        _, cols = STREAMS[stream]
        rows = sorted(self._rows[stream], key=_BY_TIME)
        out = _columns(cols, rows)
        return {
            c: a for c, a in out.items() if c not in VARIANCE_COLUMNS or not np.all(np.isnan(a))
        }

    def write(self, out_dir: str | Path, *, cfg: Any = None, seed: int | None = None) -> Path:
        """Write DIR/meta.json, DIR/<stream>.npz (non-empty streams) and
        DIR/groundtruth.tum (when there is ground truth); return DIR.

        ``cfg`` (a :class:`graphnav.config.Config` or a plain dict) and ``seed``
        override those given to the constructor.
        """
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        counts = {}
        for name in STREAMS:
            if self._rows[name]:
                write_npz(out / f"{name}.npz", self.columns(name))
                counts[name] = len(self._rows[name])
        if self._rows["groundtruth"]:
            gt = self.columns("groundtruth")
            write_tum(out / "groundtruth.tum", gt["t_s"], gt["x_m"], gt["y_m"], gt["theta_rad"])
        self._write_meta(out, complete=True, counts=counts, cfg=cfg, seed=seed)
        if self._dir is not None:
            shutil.rmtree(self._dir / PARTIAL_DIR, ignore_errors=True)
            self._dir = None
        return out

    def _write_meta(
        self, out: Path, *, complete: bool, counts: dict, cfg: Any = None, seed: int | None = None
    ) -> None:
        config, base_dir = _config_table(self.config if cfg is None else cfg)
        meta = {
            "schema": "graphnav-runlog",
            "schema_version": SCHEMA_VERSION,
            "seed": self.seed if seed is None else seed,
            "config": config,
            "base_dir": base_dir,
            "versions": _versions(),
            "streams": counts,
            "extra": self.extra,
            "complete": complete,
        }
        text = json.dumps(meta, indent=2, sort_keys=True, default=_json_default, allow_nan=True)
        _atomic_write_text(out / "meta.json", text + "\n")


def read_meta(run_dir: str | Path) -> dict[str, Any]:
    """DIR/meta.json as a dict."""
    path = Path(run_dir) / "meta.json"
    if not path.is_file():
        raise RunLogError(f"{path}: not a run log (no meta.json)")
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise RunLogError(f"{path}: invalid JSON: {exc}") from None


def read_npz(path: str | Path) -> dict[str, np.ndarray]:
    """All columns of one ``.npz`` file (no pickles); FileNotFoundError / RunLogError."""
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"{p}: no such file")
    try:
        with np.load(p, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except (OSError, ValueError, zipfile.BadZipFile) as exc:
        raise RunLogError(f"{p}: not a readable .npz file: {exc}") from None


def is_complete(run_dir: str | Path) -> bool:
    """False for a log whose writer never finished (meta.json ``"complete": false``)."""
    return bool(read_meta(run_dir).get("complete", True))


def stored_streams(run_dir: str | Path) -> list[str]:
    """The run-log streams (of :data:`STREAMS`) a folder holds: its ``<stream>.npz``
    files, or for an incomplete log the streams of its chunks."""
    d = Path(run_dir)
    if is_complete(d):
        return [name for name in STREAMS if (d / f"{name}.npz").is_file()]
    found = {p.name.split(".")[0] for p in (d / PARTIAL_DIR).glob("*.npz")}
    return [name for name in STREAMS if name in found]


def _read_partial(d: Path) -> dict[str, dict[str, np.ndarray]]:
    """An incomplete log's streams from DIR/partial/ chunks, cut at a common end time."""
    chunks: dict[str, list[dict[str, np.ndarray]]] = {}
    for path in sorted((d / PARTIAL_DIR).glob("*.npz")):
        stream = path.name.split(".")[0]
        if stream in STREAMS:
            chunks.setdefault(stream, []).append(read_npz(path))
    out: dict[str, dict[str, np.ndarray]] = {}
    for stream, parts in chunks.items():
        table = {c: np.concatenate([p[c] for p in parts]) for c in parts[0]}
        order = np.argsort(table["t_s"], kind="stable")
        out[stream] = {c: v[order] for c, v in table.items()}
    ends = [float(np.nanmax(t["t_s"])) for t in out.values() if np.any(np.isfinite(t["t_s"]))]
    if ends:
        horizon = min(ends)
        out = {s: {c: v[t["t_s"] <= horizon] for c, v in t.items()} for s, t in out.items()}
    return out


def read_runlog(run_dir: str | Path) -> dict[str, dict[str, np.ndarray]]:
    """stream name -> column name -> array, for every ``<name>.npz`` in DIR (an
    incomplete log: its chunks, see the module docstring)."""
    d = Path(run_dir)
    meta = read_meta(d)
    out: dict[str, dict[str, np.ndarray]] = {}
    if not meta.get("complete", True):
        return _read_partial(d)
    for path in sorted(d.glob("*.npz")):
        out[path.stem] = read_npz(path)
        if path.stem in STREAMS:
            lengths = {len(v) for v in out[path.stem].values()}
            if len(lengths) > 1:
                raise RunLogError(f"{path}: columns have different lengths {sorted(lengths)}")
    return out


def copy_streams(
    src_dir: str | Path, dst_dir: str | Path, streams: Sequence[str] = ("groundtruth",)
) -> None:
    """Copy ``<stream>.npz`` files (and groundtruth.tum) from one run folder to another."""
    src, dst = Path(src_dir), Path(dst_dir)
    dst.mkdir(parents=True, exist_ok=True)
    if not is_complete(src):  # an incomplete log: write the streams from its chunks
        data = read_runlog(src)
        for stream in streams:
            if stream not in data:
                raise RunLogError(f"{src}: incomplete run log has no {stream} stream yet")
            write_npz(dst / f"{stream}.npz", data[stream])
        if "groundtruth" in streams:
            gt = data["groundtruth"]
            write_tum(dst / "groundtruth.tum", gt["t_s"], gt["x_m"], gt["y_m"], gt["theta_rad"])
        return
    names = [f"{s}.npz" for s in streams]
    if "groundtruth" in streams:
        names.append("groundtruth.tum")
    for name in names:
        if not (src / name).is_file():
            raise RunLogError(f"{src / name}: missing (cannot copy the {name} stream)")
        shutil.copyfile(src / name, dst / name)


def _to_python(value: np.generic | np.ndarray) -> Any:
    return value if isinstance(value, np.ndarray) else value.item()


def samples_from_runlog(run_dir: str | Path, streams: Sequence[str] | None = None) -> list[Any]:
    """Measurement dataclasses of the run, merged in time order (for replay).

    ``streams`` defaults to every stored stream except ``camera`` (no images) and
    ``estimate``. At equal times the order of :data:`STREAMS` breaks ties.
    """
    data = read_runlog(run_dir)
    if streams is None:
        streams = [s for s in STREAMS if s in data and s not in ("camera", "estimate")]
    merged: list[tuple[float, int, int, Any]] = []
    order = {name: i for i, name in enumerate(STREAMS)}
    for name in streams:
        if name not in STREAMS:
            raise RunLogError(f"{run_dir}: unknown stream {name!r} (known: {', '.join(STREAMS)})")
        if name not in data:
            continue
        cls, cols = STREAMS[name]
        table = data[name]
        # A column whose field has a default may be absent (logs written before it
        # existed: the revisit_* columns of the vision stream, the variances of schema
        # 2; or a variance NaN throughout): the default is used.
        defaults = _field_defaults(cls)
        missing = [c for c in cols if c not in table and c not in defaults]
        if missing:
            raise RunLogError(f"{run_dir}/{name}.npz: missing columns {missing}")
        present = [c for c in cols if c in table]
        n = len(table["t_s"])
        for i in range(n):
            kwargs = {c: _to_python(table[c][i]) for c in present}
            if cls is CameraFrame:
                kwargs["image"] = np.zeros((0, 0), dtype=np.uint8)
            merged.append((float(table["t_s"][i]), order[name], i, cls(**kwargs)))
    merged.sort(key=lambda m: (m[0], m[1], m[2]))
    return [m[3] for m in merged]


def _field_defaults(cls: type) -> set[str]:
    if not dataclasses.is_dataclass(cls):
        return set()
    return {
        f.name
        for f in dataclasses.fields(cls)
        if f.default is not dataclasses.MISSING or f.default_factory is not dataclasses.MISSING
    }


def info(run_dir: str | Path) -> dict[str, dict[str, float]]:
    """Per ``.npz`` file: count (rows), start_s, end_s, mean rate_hz ((count - 1) / (end - start)).

    Files without a ``t_s`` column report NaN times and rate.
    """
    out = {}
    for name, table in read_runlog(run_dir).items():
        t = table.get("t_s")
        n = len(t) if t is not None else len(next(iter(table.values()), []))
        if t is None:
            t = np.zeros(0)
        start = float(t[0]) if len(t) else math.nan
        end = float(t[-1]) if len(t) else math.nan
        rate = (n - 1) / (end - start) if n > 1 and end > start else math.nan
        out[name] = {"count": n, "start_s": start, "end_s": end, "rate_hz": rate}
    return out


def yaw_quaternion(theta_rad: np.ndarray) -> np.ndarray:
    """(N, 4) quaternions (qx, qy, qz, qw) of yaw rotations about z."""
    th = np.asarray(theta_rad, dtype=float)
    return np.column_stack([np.zeros_like(th), np.zeros_like(th), np.sin(th / 2), np.cos(th / 2)])


def write_tum(path: str | Path, t_s: Any, x_m: Any, y_m: Any, theta_rad: Any) -> None:
    """TUM trajectory file: ``t x y z qx qy qz qw`` per line, z = 0, yaw quaternion."""
    t = np.asarray(t_s, dtype=float)
    q = yaw_quaternion(theta_rad)
    x, y = np.asarray(x_m, dtype=float), np.asarray(y_m, dtype=float)
    if not (len(t) == len(x) == len(y) == len(q)):
        raise ValueError(
            f"write_tum: arrays differ in length ({len(t)}, {len(x)}, {len(y)}, {len(q)})"
        )
    lines = [
        f"{t[i]:.9f} {x[i]:.9f} {y[i]:.9f} 0.000000000 {q[i, 0]:.9f} {q[i, 1]:.9f} "
        f"{q[i, 2]:.9f} {q[i, 3]:.9f}"
        for i in range(len(t))
    ]
    Path(path).write_text("".join(line + "\n" for line in lines), encoding="utf-8")


def read_tum(path: str | Path) -> np.ndarray:
    """A TUM file -> (N, 4) array of [t_s, x_m, y_m, theta_rad] (yaw from the quaternion).

    Lines starting with ``#`` and blank lines are skipped; z is ignored.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise FileNotFoundError(f"{p}: no such TUM file") from None
    rows = []
    for i, line in enumerate(text.splitlines()):
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        parts = line.split()
        if len(parts) != 8:
            raise RunLogError(f"{p}: line {i + 1}: expected 8 numbers, got {len(parts)}")
        try:
            rows.append([float(v) for v in parts])
        except ValueError:
            raise RunLogError(f"{p}: line {i + 1}: not a number in {line!r}") from None
    a = np.array(rows, dtype=float).reshape(-1, 8)
    qx, qy, qz, qw = a[:, 4], a[:, 5], a[:, 6], a[:, 7]
    yaw = np.arctan2(2 * (qw * qz + qx * qy), 1 - 2 * (qy**2 + qz**2))
    return np.column_stack([a[:, 0], a[:, 1], a[:, 2], yaw])
