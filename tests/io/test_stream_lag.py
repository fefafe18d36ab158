"""The encoder-gyro stamp lag from the yaw rates, and the import overlay's keys for it.

A skid-steer-like odometry (yaw rate 1.4 x the gyro's plus an offset, noisy) stamped
0.3 s late is identified to within the grid; an odometry whose yaw rate is unrelated
noise is not (its segments disagree), and the overlay then applies no offset.
"""

from __future__ import annotations

import math
import tomllib

import numpy as np

from graphnav.core.measurements import EncoderSample, GyroSample
from graphnav.io.import_overlay import overlay_text
from graphnav.io.stream_lag import LAG_STEP_S, yaw_rate_lag


def _rate(t: np.ndarray) -> np.ndarray:
    return 0.4 * np.sin(2 * np.pi * t / 7.0) + 0.2 * np.sin(2 * np.pi * t / 2.3 + 1.0)


def _streams(lag_s: float, related: bool = True) -> tuple[list, list]:
    rng = np.random.default_rng(5)
    t_g = np.arange(0.0, 200.0, 1.0 / 30.0)
    gyro = [GyroSample(float(t), float(w)) for t, w in zip(t_g, _rate(t_g), strict=True)]
    t_c = np.arange(0.1, 200.0, 0.1)  # capture times; stamped lag_s later
    w_e = 1.4 * _rate(t_c) + 0.47 + rng.normal(0.0, 0.05, t_c.size)
    if not related:
        w_e = rng.normal(0.0, 0.3, t_c.size)
    enc = [
        EncoderSample(float(c + lag_s), 0, 0, 0.1, 1.0, float(w))
        for c, w in zip(t_c, w_e, strict=True)
    ]
    return enc, gyro


def test_a_late_odometry_is_identified_to_the_grid() -> None:
    lag = yaw_rate_lag(*_streams(0.3))
    assert lag is not None and lag.identified
    assert abs(lag.lag_s - 0.3) <= LAG_STEP_S and lag.r > 0.95
    early = yaw_rate_lag(*_streams(-0.2))  # the gyro's stamps are the late ones
    assert early is not None and early.identified and abs(early.lag_s + 0.2) <= LAG_STEP_S


def test_an_unrelated_yaw_rate_is_not_identified() -> None:
    lag = yaw_rate_lag(*_streams(0.3, related=False))
    assert lag is not None and not lag.identified
    assert yaw_rate_lag([], []) is None


def test_the_overlay_applies_an_identified_lag_only() -> None:
    record = {"source": "synthetic", "rates_hz": {"encoder": 10.0, "gyro": 30.0}}
    enc, gyro = _streams(0.3)
    table = tomllib.loads(overlay_text([*enc, *gyro], record))
    assert math.isclose(table["calibration"]["value"]["encoder_time_offset_s"], 0.3, abs_tol=0.005)
    assert table["estimator"]["ekf"]["correct_time_offsets"] is True
    assert table["estimator"]["ekf"]["history_length_s"] >= 0.5
    assert table["estimator"]["smoother"]["calibration"]["stamp_offsets"] is True
    assert table["estimator"]["noise"]["encoder_twist_time"] == "stamp"
    enc, gyro = _streams(0.3, related=False)
    text = overlay_text([*enc, *gyro], record)
    assert "calibration" not in tomllib.loads(text) and "not identified" in text
