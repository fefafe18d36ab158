"""The vision stream's revisit columns: written and read back, and absent in logs
written before they existed (read as "no revisit"); other missing columns still fail."""

from __future__ import annotations

import zipfile

import numpy as np
import pytest

from graphnav.core.measurements import VisionSample
from graphnav.logs import runlog


def _sample(t: float, **kw) -> VisionSample:
    base = VisionSample.invalid(t, 0, 0.0, "x")
    return VisionSample(**{**{f: getattr(base, f) for f in base.__slots__}, **kw})


def _strip_columns(path, names) -> None:
    with zipfile.ZipFile(path) as zf:
        keep = {n: zf.read(n) for n in zf.namelist() if n[: -len(".npy")] not in names}
    with zipfile.ZipFile(path, "w") as zf:
        for n, data in keep.items():
            zf.writestr(n, data)


def test_revisit_columns_round_trip_and_old_logs_read(tmp_path) -> None:
    w = runlog.RunLogWriter({"x": 1}, seed=0)
    w.add(_sample(0.1, revisit_anchor_id=3, revisit_anchor_t_s=0.05, revisit_rel_x_over_d=0.01,
                  revisit_rel_y_over_d=-0.02, revisit_rel_theta_rad=0.03))  # fmt: skip
    w.add(_sample(0.2))
    w.write(tmp_path)
    table = runlog.read_runlog(tmp_path)["vision"]
    assert table["revisit_anchor_id"].dtype == np.int64
    back = runlog.samples_from_runlog(tmp_path)
    assert back[0].has_revisit and back[0].revisit_anchor_id == 3
    assert back[0].revisit_rel_theta_rad == pytest.approx(0.03)
    assert not back[1].has_revisit
    revisit_cols = [c for c in runlog.STREAMS["vision"][1] if c.startswith("revisit_")]
    assert len(revisit_cols) == 5
    _strip_columns(tmp_path / "vision.npz", revisit_cols)
    old = runlog.samples_from_runlog(tmp_path)
    assert [s.has_revisit for s in old] == [False, False]
    assert old[0].revisit_rel_x_over_d == 0.0 and old[0].revisit_anchor_t_s == 0.0
    _strip_columns(tmp_path / "vision.npz", ["world_x_over_d"])
    with pytest.raises(
        runlog.RunLogError, match=r"vision.npz: missing columns \['world_x_over_d'\]"
    ):
        runlog.samples_from_runlog(tmp_path)
