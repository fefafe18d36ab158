"""CSV and TUM import: documented layouts, header validation, missing streams."""

from __future__ import annotations

import math

import numpy as np
import pytest

from graphnav.cli import main
from graphnav.io.importer import import_log
from graphnav.logs.runlog import read_npz, write_tum
from graphnav.runtime.replay import replay

V, W = 0.2, 0.1  # m/s, rad/s: a circle of radius 2 m


def _write_folder(d, *, encoder=True, gyro=True, truth=True, ticks=False, tpr=19150, r=0.0975,
                  b=0.381):  # fmt: skip
    d.mkdir()
    t_enc = np.arange(1, 201) / 50
    if encoder and not ticks:
        rows = "".join(f"{float(t)!r},{V!r},{W!r}\n" for t in t_enc)
        (d / "encoder.csv").write_text("t_s,v_mps,omega_radps\n" + rows)
    if encoder and ticks:
        left = np.rint((V - 0.5 * b * W) * t_enc / (2 * math.pi * r) * tpr).astype(int)
        right = np.rint((V + 0.5 * b * W) * t_enc / (2 * math.pi * r) * tpr).astype(int)
        rows = "".join(f"{float(t)!r},{a},{c}\n" for t, a, c in zip(t_enc, left, right))
        (d / "wheels.csv").write_text("t_s,ticks_left,ticks_right\n0.0,0,0\n" + rows)
    if gyro:
        t = np.arange(0, 401) / 100
        (d / "gyro.csv").write_text(
            "t_s,gyro_z_radps\n" + "".join(f"{float(x)!r},{W!r}\n" for x in t)
        )
    if truth:
        t = np.arange(0, 401) / 100
        write_tum(d / "mocap.tum", t, V / W * np.sin(W * t), V / W * (1 - np.cos(W * t)), W * t)
    return d


def test_csv_and_tum_import_and_replay(tmp_path) -> None:
    src = _write_folder(tmp_path / "csv")
    rec = import_log(src, tmp_path / "log")
    assert set(rec["mapping"]) == {"encoder", "gyro", "groundtruth"}
    enc = read_npz(tmp_path / "log" / "encoder.npz")
    assert len(enc["t_s"]) == 200 and np.all(enc["v_mps"] == V)
    m = replay(tmp_path / "log", "deadreckoning", tmp_path / "rp", progress=False)
    assert m["ground_truth"] is True and m["rms_l2_m"] < 0.01
    for backend in ("ekf", "smoother"):
        m = replay(tmp_path / "log", backend, tmp_path / backend, progress=False)
        assert m["missing_streams"] == ["camera"] and math.isfinite(m["rms_l2_m"])


def test_ticks_layout_needs_and_uses_the_wheel_geometry(tmp_path, capsys) -> None:
    src = _write_folder(tmp_path / "csv", ticks=True, truth=False)
    code = main(["import", str(src), "--out", str(tmp_path / "a")])
    assert code == 2 and "ticks_per_rev" in capsys.readouterr().err
    mp = tmp_path / "m.toml"
    mp.write_text(
        "[encoder]\nwheel_radius_m = 0.0975\naxle_track_m = 0.381\nticks_per_rev = 19150\n"
    )
    assert main(["import", str(src), "--out", str(tmp_path / "b"), "--map", str(mp)]) == 0
    enc = read_npz(tmp_path / "b" / "encoder.npz")
    assert len(enc["t_s"]) == 200  # the first reading (t = 0) is the reference
    one_tick_mps = 2 * math.pi * 0.0975 / 19150 / 0.02  # quantisation of one interval
    np.testing.assert_allclose(enc["v_mps"], V, atol=one_tick_mps)
    np.testing.assert_allclose(enc["omega_radps"], W, atol=2 * one_tick_mps / 0.381)
    assert abs(np.mean(enc["v_mps"]) - V) < 1e-5  # quantisation errors do not accumulate


@pytest.mark.parametrize(
    ("header", "message"),
    [
        ("t_s,v_mps,omega", "column 'omega' is not 'omega_radps'"),
        ("t_s,v_mps", "missing column 'omega_radps'"),
        ("time,gyro_z_radps", "column 'time' is not 't_s'"),
        ("t_s,gyro_z", "column 'gyro_z' is not 'gyro_z_radps'"),
    ],
)
def test_bad_csv_header_is_one_line_naming_the_column(header, message, tmp_path, capsys) -> None:
    d = tmp_path / "csv"
    d.mkdir()
    ncols = len(header.split(","))
    (d / "x.csv").write_text(header + "\n" + ",".join(["0.1"] * ncols) + "\n")
    code = main(["import", str(d), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and message in err[0], err
    assert not (tmp_path / "out").exists()


def test_csv_time_running_backwards(tmp_path, capsys) -> None:
    d = tmp_path / "csv"
    d.mkdir()
    (d / "gyro.csv").write_text("t_s,gyro_z_radps\n0.0,0\n0.02,0\n0.01,0\n")
    code = main(["import", str(d), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2 and "time runs backwards at sample 2" in err
    assert not (tmp_path / "out").exists()


def test_gyro_only_log_says_the_encoder_is_missing(tmp_path, capsys) -> None:
    src = _write_folder(tmp_path / "csv", encoder=False, truth=False)
    assert main(["import", str(src), "--out", str(tmp_path / "log")]) == 0
    code = main(["replay", str(tmp_path / "log"), "--backend", "ekf", "--out", str(tmp_path / "r")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "no encoder stream" in err[0]
