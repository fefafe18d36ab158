"""An encoder stream stamped late, its lag corrected by both back-ends; the speed scale.

Synthetic drive with truth: a unicycle with varying speed and yaw rate; a 30 Hz gyro
on time, a 10 Hz odometry whose twist (instantaneous at its capture time) is stamped
LAG_S late, as test1.bag's Husky odometry is against its IMU (graphnav/io/stream_lag.py).
Told the lag ([calibration.value] encoder_time_offset_s with the import overlay's
settings), each back-end uses every sample and ends far closer to the truth than without;
the reorder buffer releases in time order. ``v_scale`` corrects a speed reported 3 %
high; unset, the estimate is that of a scale of 1 bit for bit.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from graphnav import config as config_mod
from graphnav.core.measurements import EncoderSample, GyroSample
from graphnav.estimators.ekf import build_ekf
from graphnav.estimators.reorder import ReorderBuffer
from graphnav.estimators.smoother import build_smoother
from graphnav.sim.calibration import calibrated_copy

LAG_S, DURATION_S, ENC_DT, GYRO_DT = 0.3, 40.0, 0.1, 1.0 / 30.0
BASE = ['estimator.fuse.encoder=["v"]', "estimator.ekf.twist_from_first_sample=true"]
LAGGED = [
    f"calibration.value.encoder_time_offset_s={LAG_S}",
    "estimator.ekf.correct_time_offsets=true",
    "estimator.ekf.history_length_s=0.5",
    "estimator.smoother.calibration.stamp_offsets=true",
    "estimator.noise.encoder_twist_time=stamp",
]


def _twist(t: float) -> tuple[float, float]:
    """The truth's (v [m/s], omega [rad/s]) at t."""
    return 1.0 + 0.5 * math.sin(2 * math.pi * t / 5.0), 0.5 * math.sin(2 * math.pi * t / 8.0)


def _truth(t_end: float, h: float = 1e-3) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t, x, y) of the unicycle from the origin, midpoint rule at step h."""
    t = np.arange(0.0, t_end + h, h)
    v, w = np.array([_twist(s + 0.5 * h) for s in t]).T
    th = np.concatenate([[0.0], np.cumsum(w[:-1] * h)])
    th_mid = th + 0.5 * w * h
    x = np.concatenate([[0.0], np.cumsum(v[:-1] * h * np.cos(th_mid[:-1]))])
    y = np.concatenate([[0.0], np.cumsum(v[:-1] * h * np.sin(th_mid[:-1]))])
    return t, x, y


def _samples(v_gain: float = 1.0) -> list:
    """Gyro and odometry in stamp order; the odometry's v reported times ``v_gain``."""
    rng = np.random.default_rng(11)
    out: list = []
    for k in range(int(DURATION_S / GYRO_DT)):
        t = k * GYRO_DT
        out.append(GyroSample(t, _twist(t)[1] + float(rng.normal(0.0, 0.002))))
    for k in range(1, int(DURATION_S / ENC_DT)):
        c = k * ENC_DT  # capture time; stamped LAG_S later
        v, w = _twist(c)
        out.append(EncoderSample(c + LAG_S, 0, 0, ENC_DT, v_gain * v, 1.4 * w))
    return sorted(out, key=lambda s: s.t_s)


def _run(backend: str, sets: list[str], v_gain: float = 1.0):
    """(RMS position error vs truth at the gyro stamps [m], rejected samples, estimator)."""
    cfg = config_mod.apply_overrides(config_mod.load("default"), BASE + sets)
    build = build_ekf if backend == "ekf" else build_smoother
    est = build(cfg, calibrated_copy(cfg))
    t_true, x_true, y_true = _truth(DURATION_S)
    err2, rejected = [], 0
    for s in _samples(v_gain):
        try:
            est.feed(s)
        except Exception:  # noqa: BLE001 - counted, the test asserts none
            rejected += 1
        if isinstance(s, GyroSample) and s.t_s > 2.0:
            e = est.estimate(s.t_s)
            xt, yt = np.interp(s.t_s, t_true, x_true), np.interp(s.t_s, t_true, y_true)
            err2.append((e.x_m - xt) ** 2 + (e.y_m - yt) ** 2)
    return math.sqrt(float(np.mean(err2))), rejected, est


@pytest.mark.parametrize("backend", ["ekf", "smoother"])
def test_a_lagged_odometry_told_its_lag_is_used_whole_and_tracks_the_truth(backend) -> None:
    rms_off, _, _ = _run(backend, [])
    rms_on, rejected, est = _run(backend, LAGGED)
    assert rejected == 0
    if backend == "smoother":
        assert est.rejected == {} and est.resets == 0
    # measured: EKF 0.44 -> 0.12 m, smoother 0.13 -> 0.04 m; the EKF keeps the paper's
    # hold of each speed over the interval after it (half an interval late)
    assert rms_off > 0.1, rms_off
    assert rms_on < 0.35 * rms_off, (rms_on, rms_off)


@pytest.mark.parametrize("backend", ["ekf", "smoother"])
def test_v_scale_corrects_a_speed_reported_high(backend) -> None:
    gain = 1.0 / 0.97
    rms_raw, _, _ = _run(backend, LAGGED, v_gain=gain)
    rms_scaled, rejected, _ = _run(
        backend, [*LAGGED, "estimator.noise.encoder.v_scale=0.97"], v_gain=gain
    )
    assert rejected == 0
    assert rms_scaled < 0.5 * rms_raw, (rms_scaled, rms_raw)


def test_v_scale_unset_is_a_scale_of_one_bit_for_bit() -> None:
    cfg = config_mod.apply_overrides(config_mod.load("default"), BASE)
    one = config_mod.apply_overrides(cfg, ["estimator.noise.encoder.v_scale=1.0"])
    a, b = build_ekf(cfg, calibrated_copy(cfg)), build_ekf(one, calibrated_copy(one))
    for s in _samples()[:600]:
        a.feed(s)
        b.feed(s)
    assert np.array_equal(a.x, b.x) and np.array_equal(a.P, b.P)


def test_the_reorder_buffer_releases_in_time_order_once_final() -> None:
    buf: ReorderBuffer[GyroSample] = ReorderBuffer(0.3)
    assert buf.push(GyroSample(1.0, 0.0)) == []
    assert buf.push(GyroSample(0.75, 1.0)) == []  # 0.25 s older: still within the spread
    out = buf.push(GyroSample(1.2, 2.0))  # 1.2 - 0.3 = 0.9: 0.75 is final, 1.0 not yet
    assert [s.t_s for s in out] == [0.75] and len(buf) == 2
    assert [s.t_s for s in buf.push(GyroSample(1.5, 3.0))] == [1.0]  # 1.2 is not < 1.2
    with pytest.raises(ValueError, match="spread_s"):
        ReorderBuffer(-1.0)
