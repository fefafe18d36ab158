"""Run-log schema 3: the orientation and gps streams, the messages' variances (written
only when given), and logs of schema 2 read unchanged."""

from __future__ import annotations

import json
import math
import zipfile

import numpy as np

from graphnav.core.measurements import (
    EncoderSample,
    GyroSample,
    OrientationSample,
    PositionFixSample,
)
from graphnav.logs import runlog

SCHEMA2_ENCODER = {"t_s", "ticks_left", "ticks_right", "dt_s", "v_mps", "omega_radps"}


def _samples(with_variances: bool) -> list:
    nan = math.nan
    out = []
    for k in range(1, 6):
        var = 1e-3 * k if with_variances and k != 3 else nan
        out.append(EncoderSample(k / 10, k, k, 0.1, 0.5, 0.1, var, 2 * var))
        out.append(GyroSample(k / 10 + 0.01, 0.1))
    out += [OrientationSample(0.05, 0.3, 0.01, -0.02, 2.5e-5), OrientationSample(0.15, -3.1)]
    out += [PositionFixSample(0.2, 1.5, -2.0, 1, 0.81, 0.64), PositionFixSample(0.6, 2.0, -2.5, 2)]
    return out


def test_new_streams_and_variances_round_trip(tmp_path) -> None:
    w = runlog.RunLogWriter({"x": 1}, seed=0)
    samples = _samples(with_variances=True)
    w.extend(samples)
    w.write(tmp_path)
    meta = runlog.read_meta(tmp_path)
    assert meta["schema_version"] == runlog.SCHEMA_VERSION == 3
    assert meta["streams"] == {"encoder": 5, "gyro": 5, "orientation": 2, "gps": 2}
    data = runlog.read_runlog(tmp_path)
    assert set(data["encoder"]) == SCHEMA2_ENCODER | {"v_var_m2ps2", "omega_var_rad2ps2"}
    assert set(data["gyro"]) == {"t_s", "omega_radps"}  # NaN throughout: not written
    assert data["gps"]["status"].dtype == np.int64
    np.testing.assert_array_equal(data["encoder"]["v_var_m2ps2"][[0, 2]], [1e-3, np.nan])
    back = runlog.samples_from_runlog(tmp_path)
    ori = [s for s in back if isinstance(s, OrientationSample)]
    assert ori[0] == samples[10] and ori[1].yaw_rad == -3.1 and math.isnan(ori[1].yaw_var_rad2)
    gps = [s for s in back if isinstance(s, PositionFixSample)]
    assert gps[0] == samples[12] and type(gps[1].status) is int and gps[1].status == 2
    assert math.isnan(gps[1].var_x_m2)
    gyro = [s for s in back if isinstance(s, GyroSample)]
    assert gyro == [s for s in samples if isinstance(s, GyroSample)]  # NaN default: equal


def test_a_log_without_variances_has_schema_2_files(tmp_path) -> None:
    """A simulated log (no message variances): the stream files of schema 2."""
    w = runlog.RunLogWriter({"x": 1}, seed=0)
    w.extend(s for s in _samples(False) if isinstance(s, EncoderSample | GyroSample))
    w.write(tmp_path)
    with zipfile.ZipFile(tmp_path / "encoder.npz") as z:
        assert {n.removesuffix(".npy") for n in z.namelist()} == SCHEMA2_ENCODER


def test_schema_2_log_reads_with_nan_variances(tmp_path) -> None:
    w = runlog.RunLogWriter({"x": 1}, seed=0)
    w.extend(s for s in _samples(True) if isinstance(s, EncoderSample | GyroSample))
    w.write(tmp_path)
    # What schema 2 wrote: no variance columns, version 2.
    table = runlog.read_npz(tmp_path / "encoder.npz")
    runlog.write_npz(tmp_path / "encoder.npz", {c: table[c] for c in SCHEMA2_ENCODER})
    meta = runlog.read_meta(tmp_path)
    meta["schema_version"] = 2
    (tmp_path / "meta.json").write_text(json.dumps(meta))
    back = [s for s in runlog.samples_from_runlog(tmp_path) if isinstance(s, EncoderSample)]
    assert len(back) == 5
    assert all(math.isnan(s.v_var_m2ps2) and math.isnan(s.omega_var_rad2ps2) for s in back)
    assert back[0] == EncoderSample(0.1, 1, 1, 0.1, 0.5, 0.1)


def test_incomplete_log_with_the_new_streams(tmp_path) -> None:
    w = runlog.RunLogWriter({"x": 1}, seed=0, chunk_rows=2)
    w.open(tmp_path)
    for s in _samples(True):
        w.add(s)
    w.flush()
    assert not runlog.is_complete(tmp_path)
    assert set(runlog.stored_streams(tmp_path)) == {"encoder", "gyro", "orientation", "gps"}
    data = runlog.read_runlog(tmp_path)  # cut at 0.15 s, the orientation's last sample
    assert data["orientation"]["t_s"].tolist() == [0.05, 0.15]
    assert data["gps"]["t_s"].size == 0 and data["encoder"]["t_s"].tolist() == [0.1]
