"""Inertial and wheel error sources and the calibrated conversion of the encoders."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from graphnav import config
from graphnav.config.sim import EncoderParams, GyroParams
from graphnav.core.measurements import ControlCommand, EncoderSample, GyroSample
from graphnav.estimators.registry import GyroScaleCorrected, build_estimator
from graphnav.sim.calibration import calibrated_copy
from graphnav.sim.sensors import EncoderModel, GyroModel
from graphnav.sim.streams import stream_rng
from graphnav.sim.unicycle import wheel_speeds
from graphnav.sim.world import World

R_NOM, B_NOM, TPR = 0.0975, 0.381, 19150


def _drive(model: EncoderModel, v: float, w: float, b_true: float, n: int = 50, dt: float = 0.02):
    """Feed n ticks of a constant twist; return the mean (v, omega) of the samples (the
    tick quantisation then averages out to one tick over the whole drive)."""
    vs, ws = [], []
    for k in range(1, n + 1):
        vl, vr = wheel_speeds(v, w, b_true)
        model.accumulate(vl * dt, vr * dt)
        out = model.sample(k * dt)
        vs.append(out.v_mps)
        ws.append(out.omega_radps)
    return float(np.mean(vs)), float(np.mean(ws))


def _encoder(**kw) -> EncoderParams:
    return dataclasses.replace(EncoderParams(slip_std=0.0), **kw)


def test_calibrated_radii_convert_ticks_to_the_true_speed() -> None:
    p = _encoder(wheel_radius_error_left=0.004, wheel_radius_error_right=-0.004)
    true_r = (R_NOM * 1.004, R_NOM * 0.996)
    nominal = EncoderModel(p, R_NOM, B_NOM, np.random.default_rng(0))
    calibrated = EncoderModel(p, R_NOM, B_NOM, np.random.default_rng(0), calibrated_radii_m=true_r)
    v_nom, w_nom = _drive(nominal, 0.3, 0.0, B_NOM, n=200)
    v_cal, w_cal = _drive(calibrated, 0.3, 0.0, B_NOM, n=200)
    # One tick over the 4 s drive: 2 pi r / 19150 / 4 s = 8e-6 m/s of mean quantisation.
    q = 2 * math.pi * R_NOM / TPR / 4.0
    assert abs(v_cal - 0.3) <= 2 * q and abs(w_cal) <= 4 * q / B_NOM
    # Nominal radii: a wheel with a larger true radius makes fewer ticks, v_i ~ v (1 - e_i),
    # so omega = (v_R - v_L) / b = v (e_L - e_R) / b (UMBmark's E_d drift).
    assert w_nom == pytest.approx(0.3 * 0.008 / B_NOM, rel=0.02)
    assert v_nom == pytest.approx(0.3, abs=2 * q)  # equal and opposite: no scale error


def test_axle_track_error_biases_omega_unless_calibrated() -> None:
    p = _encoder(wheel_radius_error_left=0.0, wheel_radius_error_right=0.0)
    b_true = B_NOM * 1.02
    nominal = EncoderModel(p, R_NOM, B_NOM, np.random.default_rng(0))
    calibrated = EncoderModel(
        p, R_NOM, B_NOM, np.random.default_rng(0), calibrated_axle_track_m=b_true
    )
    _, w_nom = _drive(nominal, 0.0, 0.5, b_true, n=200)
    _, w_cal = _drive(calibrated, 0.0, 0.5, b_true, n=200)
    assert w_cal == pytest.approx(0.5, rel=5e-4)
    assert w_nom == pytest.approx(0.5 * 1.02, rel=5e-4)  # (2b) with the nominal b: E_b


def test_world_moves_with_the_true_track() -> None:
    cfg = config.apply_overrides(
        config.from_dict({}),
        ["sensors.encoder.axle_track_error=0.05", "sensors.encoder.slip_std=0",
         "sensors.encoder.wheel_radius_error_left=0",
         "sensors.encoder.wheel_radius_error_right=0",
         "robot.actuation_v_std_mps=0", "robot.actuation_omega_std_radps=0",
         'vision.mode="ideal"'],
    )  # fmt: skip
    world = World(cfg, 0, render=False)
    samples = world.advance(4.0, ControlCommand(0.0, 0.0, 0.4))
    w = np.mean([s.omega_radps for s in samples if isinstance(s, EncoderSample)])
    # The true track is 5 % wider than the firmware's: the encoders report 5 % more turn.
    assert w == pytest.approx(0.4 * 1.05, rel=2e-3)


def test_slip_bursts_scale_one_wheel_and_leave_other_streams_alone() -> None:
    p = _encoder(slip_burst_rate_per_m=50.0, slip_burst_duration_s=0.1, slip_burst_std=0.2)
    m = EncoderModel(p, R_NOM, B_NOM, np.random.default_rng(0),
                     burst_rng=stream_rng(0, "encoder.slip_burst"))  # fmt: skip
    ref = EncoderModel(_encoder(), R_NOM, B_NOM, np.random.default_rng(0))
    ratios, bursts = [], 0
    dt = 0.02
    for k in range(1, 200):
        for model in (m, ref):
            model.accumulate(0.3 * dt, 0.3 * dt)
        s, r = m.sample(k * dt), ref.sample(k * dt)
        bursts += int(m.in_burst)
        ratios.append((s.ticks_left - r.ticks_left, s.ticks_right - r.ticks_right))
    assert bursts > 20
    # During bursts exactly one wheel deviates at a time (per tick increments).
    d = np.diff(np.array(ratios), axis=0)
    both = np.sum((np.abs(d[:, 0]) > 3) & (np.abs(d[:, 1]) > 3))
    assert np.any(np.abs(d) > 3) and both == 0
    # Off: identical to the model without the burst keys.
    off = EncoderModel(_encoder(slip_burst_std=0.2), R_NOM, B_NOM, np.random.default_rng(0))
    ref2 = EncoderModel(_encoder(), R_NOM, B_NOM, np.random.default_rng(0))
    assert _drive(off, 0.3, 0.1, B_NOM) == _drive(ref2, 0.3, 0.1, B_NOM)
    with pytest.raises(ValueError, match="burst_rng"):
        EncoderModel(p, R_NOM, B_NOM, np.random.default_rng(0))


def _gyro(**kw) -> GyroModel:
    p = dataclasses.replace(
        GyroParams(noise_density_radps_sqrthz=0.0, bias_rw_density_radps_sqrts=0.0,
                   bias_initial_radps=0.001), **kw
    )  # fmt: skip
    return GyroModel(p, np.random.default_rng(0))


def test_gyro_scale_factor_error() -> None:
    g = _gyro(scale_factor_error=0.03)
    s = g.sample(0.01, 0.5)
    assert s.omega_radps == pytest.approx(1.03 * 0.5 + 0.001, rel=1e-12)


def test_gyro_quantisation() -> None:
    lsb = 1.332e-4
    g, ref = _gyro(quantisation_lsb_radps=lsb), _gyro()
    for k, w in enumerate(np.linspace(-0.7, 0.7, 101), 1):
        q, r = g.sample(k * 0.01, float(w)), ref.sample(k * 0.01, float(w))
        assert q.omega_radps / lsb == pytest.approx(round(q.omega_radps / lsb), abs=1e-6)
        assert abs(q.omega_radps - r.omega_radps) <= 0.5 * lsb + 1e-15


def test_estimators_are_built_from_the_calibrated_copy() -> None:
    from graphnav.estimators.ekf import ekf_options_from_config

    cfg = config.apply_overrides(
        config.from_dict({}),
        ["calibration.d_star_std_m=0.01", "sensors.gyro.scale_factor_error=0.02",
         'calibration.gyro_scale_from="truth"'],
    )  # fmt: skip
    calib = calibrated_copy(cfg, 4)
    assert calib.d_star_m != cfg.world.d_star_m
    assert ekf_options_from_config(cfg, calib).d_star_m == calib.d_star_m
    est = build_estimator(cfg, "ekf", calibration=calib)
    assert isinstance(est, GyroScaleCorrected) and est.gyro_scale == pytest.approx(1.02)

    class Spy:
        name = "spy"

        def __init__(self) -> None:
            self.fed: list = []

        def feed(self, sample) -> None:
            self.fed.append(sample)

    spy = Spy()
    GyroScaleCorrected(spy, 1.02).feed(GyroSample(0.01, 1.02))
    assert spy.fed[0].omega_radps == pytest.approx(1.0, rel=1e-15)
    pytest.importorskip("gtsam")
    sm = build_estimator(cfg, "smoother", calibration=calib)
    assert sm._d_star_known_m == calib.d_star_m
