"""CSV and TUM logs (not bags) -> a RawLog.

SOURCE is a folder (or one file) of these files; each ``.csv`` is recognised by its
header, which must be exactly one of these layouts (comma separated, one header
line, SI units, times in seconds on one clock):

===========================================  ===========================================
header                                       stream
===========================================  ===========================================
``t_s,v_mps,omega_radps``                    encoder (robot-frame twist from odometry)
``t_s,ticks_left,ticks_right``               encoder (cumulative wheel ticks; needs
                                             [encoder] wheel_radius_m, axle_track_m,
                                             ticks_per_rev in the --map file)
``t_s,gyro_z_radps``                         gyro (yaw rate, CCW positive)
``t_s,cmd_v_mps,cmd_omega_radps``            command (optional; evaluation ticks)
===========================================  ===========================================

and a ``.tum`` file is ground truth (``t x y z qx qy qz qw`` per line, evo's TUM
format; yaw from the quaternion). A header that does not match names the missing or
misnamed column.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from graphnav.core.errors import UserError
from graphnav.io.streams import RawLog, Stream

__all__ = ["LAYOUTS", "match_header", "read_tabular"]

LAYOUTS: dict[tuple[str, ...], str] = {
    ("t_s", "v_mps", "omega_radps"): "encoder",
    ("t_s", "ticks_left", "ticks_right"): "encoder_ticks",
    ("t_s", "gyro_z_radps"): "gyro",
    ("t_s", "cmd_v_mps", "cmd_omega_radps"): "command",
}


def _layout_text(cols: tuple[str, ...]) -> str:
    return ",".join(cols)


def match_header(path: Path, header: list[str]) -> tuple[tuple[str, ...], str]:
    """The layout a header is; else UserError naming the missing or misnamed column."""
    cols = tuple(h.strip() for h in header)
    if cols in LAYOUTS:
        return cols, LAYOUTS[cols]

    def score(layout: tuple[str, ...]) -> tuple[int, int]:
        return (len(set(layout) & set(cols)), -abs(len(layout) - len(cols)))

    best = max(LAYOUTS, key=score)
    missing = [c for c in best if c not in cols]
    extra = [c for c in cols if c not in best]
    layouts = "; ".join(_layout_text(k) for k in LAYOUTS)
    if missing and extra:
        what = f"column {extra[0]!r} is not {missing[0]!r}"
    elif missing:
        what = f"missing column {missing[0]!r}"
    elif extra:
        what = f"unexpected column {extra[0]!r}"
    else:
        what = f"columns in the wrong order (expected {_layout_text(best)})"
    raise UserError(
        f"{path}: header {_layout_text(cols)!r}: {what} (layout {_layout_text(best)}; "
        f"layouts: {layouts})"
    )


def _read_csv(path: Path) -> tuple[str, np.ndarray]:
    with path.open(newline="", encoding="utf-8") as f:
        rows = list(csv.reader(f))
    if not rows:
        raise UserError(f"{path}: empty file (expected a header line)")
    cols, kind = match_header(path, rows[0])
    data = []
    for i, row in enumerate(rows[1:], start=2):
        if not row or all(not c.strip() for c in row):
            continue
        if len(row) != len(cols):
            raise UserError(f"{path}: line {i}: {len(row)} values, expected {len(cols)}")
        try:
            vals = [float(c) for c in row]
        except ValueError:
            raise UserError(f"{path}: line {i}: not a number in {','.join(row)!r}") from None
        if not all(math.isfinite(v) for v in vals):
            raise UserError(f"{path}: line {i}: non-finite value in {','.join(row)!r}")
        data.append(vals)
    return kind, np.array(data, dtype=float).reshape(-1, len(cols))


def _ns(t_s: np.ndarray) -> list[int]:
    return [int(round(t * 1e9)) for t in t_s]


def read_tabular(source: Path, tmap) -> RawLog:
    """A RawLog from a folder (or one file) of CSV and TUM files."""
    from graphnav.logs.runlog import RunLogError, read_tum

    source = Path(source)
    if not source.exists():
        raise UserError(f"{source}: no such file or folder")
    files = (
        sorted(p for p in source.iterdir() if p.suffix in (".csv", ".tum"))
        if source.is_dir()
        else [source]
    )
    if not files:
        raise UserError(f"{source}: no .csv or .tum file (see graphnav import --help)")
    raw = RawLog(source=source, source_format="csv")
    for path in files:
        if path.suffix == ".tum":
            try:
                a = read_tum(path)
            except RunLogError as exc:
                raise UserError(str(exc)) from None
            s = _new(raw, "groundtruth", path)
            s.t_ns = _ns(a[:, 0])
            s.cols = {"x_m": list(a[:, 1]), "y_m": list(a[:, 2]), "theta_rad": list(a[:, 3])}
            raw.mapping["groundtruth"] = {"file": path.name, "layout": "tum"}
            continue
        if path.suffix != ".csv":
            raise UserError(f"{path}: expected a .csv or .tum file")
        kind, a = _read_csv(path)
        name = "encoder" if kind.startswith("encoder") else kind
        s = _new(raw, name, path)
        s.t_ns = _ns(a[:, 0])
        if kind == "encoder":
            s.cols = {"v_mps": list(a[:, 1]), "omega_radps": list(a[:, 2])}
        elif kind == "encoder_ticks":
            tpr = tmap.encoder.ticks_per_rev
            if not tpr:
                raise UserError(
                    f"{path}: ticks need encoder.ticks_per_rev (and wheel_radius_m, "
                    "axle_track_m) in the --map file"
                )
            raw.encoder_kind = "wheels"
            s.cols = {
                "left_rad": list(a[:, 1] * 2 * math.pi / tpr),
                "right_rad": list(a[:, 2] * 2 * math.pi / tpr),
            }
        elif kind == "gyro":
            s.cols = {"omega_radps": list(a[:, 1])}
        else:
            s.cols = {"v_mps": list(a[:, 1]), "omega_radps": list(a[:, 2])}
        raw.mapping[name] = {"file": path.name, "layout": ",".join(
            k for k, v in LAYOUTS.items() if v == kind for k in k
        )}  # fmt: skip
    return raw


def _new(raw: RawLog, name: str, path: Path) -> Stream:
    if name in raw.streams:
        raise UserError(
            f"{path}: a second {name} stream (the first is {raw.streams[name].source}); "
            "keep one per folder"
        )
    raw.streams[name] = Stream(name, str(path.name))
    return raw.streams[name]
