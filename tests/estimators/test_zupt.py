"""Zero-velocity updates in both back-ends, against synthetic truth: during a standstill
the gyro reading becomes an observation of its bias, which recovers a known bias that
a skid-steer's odometry (a yaw rate at rest) would bias; the detector; the counts; off
by default."""

from __future__ import annotations

import math

import pytest

from graphnav import config as config_mod
from graphnav.config.absolute import ZuptParams
from graphnav.core.measurements import EncoderSample, GyroSample, SampleError
from graphnav.estimators import zupt
from graphnav.estimators.smoother import build_smoother
from graphnav.sim.calibration import calibrated_copy
from tests.estimators.absolute_drive import heading_errors, make_drive, run_backend

BACKENDS = ["ekf", "smoother"]
ON = [("estimator.zupt.enabled", True)]
BIAS = 0.02  # [rad/s]
# A skid-steer's odometry at rest reports a small yaw rate (test2.bag's Jackal: about
# 0.007 rad/s), below the standstill threshold; fused, it biases the bias estimate.
ENC_OMEGA_AT_REST = 0.007


def _stop_and_go(t: float) -> float:
    """0.5 m/s, standing still over [5, 15) s."""
    return 0.0 if 5.0 <= t < 15.0 else 0.5


def _turning(t: float) -> float:
    return 0.0 if 5.0 <= t < 15.0 else 0.2


@pytest.mark.parametrize("backend", BACKENDS)
def test_zupt_recovers_a_known_gyro_bias_during_a_standstill(backend: str) -> None:
    drive = make_drive(
        12.0, lambda t: 0.0, lambda t: 0.0, gyro_bias_radps=BIAS, gyro_std_radps=0.01,
        enc_omega_offset_radps=ENC_OMEGA_AT_REST,
    )  # fmt: skip
    _, plain = run_backend(backend, drive, [])
    est, zupted = run_backend(backend, drive, ON)
    b_plain, b_zupt = plain[-1].gyro_bias_radps, zupted[-1].gyro_bias_radps
    assert abs(b_zupt - BIAS) < 1e-3, b_zupt
    assert abs(b_plain - BIAS) > 4e-3, b_plain  # the odometry's rate at rest, fused
    # the heading does not drift while the robot stands
    assert abs(zupted[-1].theta_rad) < abs(plain[-1].theta_rad)
    assert est.extra_metrics()["zupt"]["updates"] > 0
    assert getattr(est, "resets", 0) == 0  # the tight prior keeps the smoother solvable


@pytest.mark.parametrize("backend", BACKENDS)
def test_zupts_happen_only_during_the_standstill(backend: str) -> None:
    """A stop of 10 s inside a drive: updates from standstill_s after the stop to one
    encoder interval after the restart (the detector's lag), counted."""
    drive = make_drive(20.0, _stop_and_go, _turning, gyro_bias_radps=BIAS, gyro_std_radps=0.01)
    est, _ = run_backend(backend, drive, ON)
    m = est.extra_metrics()["zupt"]
    assert m["enabled"] and m["update_per"] == ("gyro sample" if backend == "ekf" else "keyframe")
    t0, t1 = 5.0 + ZuptParams().standstill_s, 15.0 + 0.02  # + one encoder interval
    if backend == "ekf":
        times = [s.t_s for s in drive.samples if isinstance(s, GyroSample)]
    else:
        times = est._kf_t  # the keyframes (timer keyframes: no vision)
    expected = sum(t0 <= t <= t1 for t in times)
    assert expected > 200 and abs(m["updates"] - expected) <= 1, (m, expected)


@pytest.mark.parametrize("backend", BACKENDS)
def test_off_by_default(backend: str) -> None:
    assert not config_mod.from_dict({}).estimator.zupt.enabled
    drive = make_drive(8.0, lambda t: 0.0, lambda t: 0.0, gyro_bias_radps=BIAS)
    est, _ = run_backend(backend, drive, [])
    assert est.extra_metrics()["zupt"] == {
        "enabled": False,
        "updates": 0,
        "update_per": "gyro sample" if backend == "ekf" else "keyframe",
    }


def test_the_detector() -> None:
    p = ZuptParams(enabled=True, standstill_s=0.5)
    st = zupt.MOVING
    for k in range(1, 30):  # still from t = 0 (the first interval's start)
        st = zupt.standstill_after(st, EncoderSample(k * 0.02, 0, 0, 0.02, 0.001, -0.004), p)
        assert zupt.at_standstill(st, k * 0.02 + 0.01, p) == (k * 0.02 + 0.01 >= 0.5)
    assert st.since_s == pytest.approx(0.0)
    assert not zupt.at_standstill(st, 0.58 + 0.05, p)  # no encoder sample for 2.5 intervals
    moving = zupt.standstill_after(st, EncoderSample(0.6, 0, 0, 0.02, 0.0, 0.011), p)
    assert moving.since_s is None and not zupt.at_standstill(moving, 0.61, p)
    restart = zupt.standstill_after(moving, EncoderSample(0.62, 0, 0, 0.02, 0.0, 0.0), p)
    assert restart.since_s == pytest.approx(0.6)  # a new run: standstill_s again
    assert not zupt.at_standstill(restart, 0.63, p)


def test_the_ekf_rows_observe_a_zero_twist() -> None:
    p = ZuptParams()
    rows = zupt.zupt_rows([0.0, 0.01, 0.3, 0.0, 0.0, 0.2], p)
    assert [(r.z, r.hx, r.coeffs, r.var) for r in rows] == [
        (0.0, 0.3, ((2, 1.0),), p.omega_std_radps**2),
        (0.0, 0.2, ((5, 1.0),), p.v_std_mps**2),
    ]
    assert p.omega_std_radps == pytest.approx(7.292115e-5)  # Earth's rotation rate


def test_a_rejected_encoder_sample_leaves_the_detector_as_it_was() -> None:
    """The smoother moves the detector only for a sample it accepts."""
    cfg = config_mod.override_many(config_mod.from_dict({}), ON)
    sm = build_smoother(cfg, calibrated_copy(cfg))
    sm.feed(GyroSample(1.0, 0.0))
    before = sm._standstill
    with pytest.raises(SampleError, match="older"):
        sm.feed(EncoderSample(0.1, 0, 0, 0.02, 0.0, 0.0))  # beyond the horizon
    assert sm._standstill == before
    assert math.isinf(before.last_s)


def test_the_smoother_holds_a_gyro_only_bias_until_the_first_standstill() -> None:
    """Gyro the only rate sensor (encoder ["v"]): before the first zero-velocity update
    nothing observes the bias, so the smoother holds it at its prior mean (0) exactly,
    as without ZUPT; from the standstill on it is the gyro's reading there, and the
    heading then drifts less than with the bias held throughout."""
    drive = make_drive(30.0, _stop_and_go, _turning, gyro_bias_radps=BIAS, gyro_std_radps=0.01)
    mask = [("estimator.fuse.encoder", ("v",))]
    _, held = run_backend("smoother", drive, mask)
    est, zupted = run_backend("smoother", drive, [*mask, *ON])
    before = [e.gyro_bias_radps for e in zupted if e.t_s < 5.0]
    assert before and all(b == 0.0 for b in before)
    assert all(e.gyro_bias_radps == 0.0 for e in held)
    assert abs(zupted[-1].gyro_bias_radps - BIAS) < 2e-3, zupted[-1].gyro_bias_radps
    after = [e for e in zupted if e.t_s > 16.0]
    drift_zupt = heading_errors(drive, after)
    drift_held = heading_errors(drive, [e for e in held if e.t_s > 16.0])
    assert drift_zupt[-1] - drift_zupt[0] < 0.2 * (drift_held[-1] - drift_held[0])
    assert est.resets == 0
