"""experiments/calibration_at_lap.py: the estimate is read at the end of the first lap."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from experiments.calibration_at_lap import lap_end_index, run_errors


def _run(tmp_path, lap_reached: bool = True):
    d = tmp_path / "0"
    d.mkdir()
    ang = np.linspace(0.0, 2.0 * math.pi, 401)
    xy = np.column_stack([np.cos(ang), np.sin(ang)])  # a unit circle: lap = 2 pi m
    np.savez(d / "path.npz", xy_m=xy)
    t = np.arange(0.0, 20.0, 0.1)
    # the run starts at s = 4 m on the path (where the robot projects onto it): one lap
    # past that at t = 4 pi = 12.566 s
    s = 4.0 + (0.5 * t if lap_reached else 0.1 * t)
    np.savez(d / "command.npz", t_s=t, s_m=s)
    # the gyro scale estimate walks from 1.00 to 1.02: 1.0 + 0.001 t
    np.savez(
        d / "estimate.npz", t_s=t, calib_gyro_scale=1.0 + 0.001 * t,
        calib_gyro_scale_std=np.full_like(t, 0.005),
    )  # fmt: skip
    cal = {"truth": {"gyro_scale": 1.01}, "calibrated": {"gyro_scale": 1.0}}
    (d / "metrics.json").write_text(json.dumps({"calibration": cal}))
    return d


def test_the_estimate_is_read_at_the_first_tick_past_one_lap(tmp_path):
    d = _run(tmp_path)
    i = lap_end_index(d)
    assert i == 126  # t = 12.6 s: the first tick with 0.5 t >= 2 pi (polyline, 400 chords)
    # (not s >= 2 pi, at t = 4.6 s: an earlier definition)
    lap, std, end, told = run_errors(d)["gyro scale"]
    assert lap == pytest.approx((1.0 + 0.001 * 12.6 - 1.01) / 1.01 * 100.0)
    assert end == pytest.approx((1.0 + 0.001 * 19.9 - 1.01) / 1.01 * 100.0)
    assert told == pytest.approx(-0.01 / 1.01 * 100.0)
    assert std == pytest.approx(0.005 / 1.01 * 100.0)


def test_the_time_offset_error_is_in_milliseconds(tmp_path):
    d = _run(tmp_path)
    est = dict(np.load(d / "estimate.npz"))
    est["calib_camera_time_offset_s"] = np.full_like(est["t_s"], 0.027)
    est["calib_camera_time_offset_s_std"] = np.full_like(est["t_s"], 0.004)
    np.savez(d / "estimate.npz", **est)
    m = json.loads((d / "metrics.json").read_text())
    m["calibration"]["truth"]["camera_time_offset_s"] = 0.030
    m["calibration"]["calibrated"]["camera_time_offset_s"] = 0.031
    (d / "metrics.json").write_text(json.dumps(m))
    lap, std, end, told = run_errors(d)["camera t_d [ms]"]
    assert (lap, std, end, told) == pytest.approx((-3.0, 4.0, -3.0, 1.0))


def test_a_run_that_never_finishes_a_lap_is_refused_by_name(tmp_path):
    d = _run(tmp_path, lap_reached=False)
    assert lap_end_index(d) is None
    with pytest.raises(SystemExit, match="never completed its first circuit"):
        run_errors(d)
