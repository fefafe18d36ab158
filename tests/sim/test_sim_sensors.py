"""Encoders and gyro against the simulator's truth."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from sim_helpers import NOISE_FREE, make_cfg

from graphnav.core.measurements import ControlCommand, EncoderSample, GroundTruthSample, GyroSample
from graphnav.sim.sensors import ticks_from_travel, twist_from_ticks
from graphnav.sim.unicycle import wheel_speeds
from graphnav.sim.world import World

R, B, TPR = 0.0975, 0.381, 19150


@settings(max_examples=50, deadline=None)
@given(st.floats(-0.7, 0.7), st.floats(-1.5, 1.5), st.floats(0.01, 0.1))
def test_ticks_round_trip(v, w, dt) -> None:
    """(v, omega) -> wheel travel -> quantised ticks -> (2a), (2b) -> (v, omega) within a tick."""
    vl, vr = wheel_speeds(v, w, B)
    t0 = 1000.0  # arbitrary cumulative travel before the interval
    tl0, tr0 = ticks_from_travel(t0, R, TPR), ticks_from_travel(t0, R, TPR)
    tl1, tr1 = ticks_from_travel(t0 + vl * dt, R, TPR), ticks_from_travel(t0 + vr * dt, R, TPR)
    v_e, w_e = twist_from_ticks(tl1 - tl0, tr1 - tr0, dt, R, B, TPR)
    tick_m = 2 * math.pi * R / TPR
    assert abs(v_e - v) <= tick_m / dt + 1e-12
    assert abs(w_e - w) <= 2 * tick_m / dt / B + 1e-12


def _drive(cfg, seed=0, until=20.0, v=0.15, w=0.2):
    world = World(cfg, seed, render=False)
    return world.advance(until, ControlCommand(0.0, v, w))


def test_encoder_twist_matches_truth_noise_free() -> None:
    samples = _drive(make_cfg(NOISE_FREE))
    enc = [s for s in samples if isinstance(s, EncoderSample)]
    tick_m = 2 * math.pi * R / TPR
    for e in enc:
        assert abs(e.v_mps - 0.15) <= tick_m / e.dt_s + 1e-9
        assert abs(e.omega_radps - 0.2) <= 2 * tick_m / e.dt_s / B + 1e-9
    last = enc[-1]
    vl, vr = wheel_speeds(0.15, 0.2, B)
    assert abs(last.ticks_left - vl * last.t_s / (2 * math.pi * R) * TPR) <= 1
    assert abs(last.ticks_right - vr * last.t_s / (2 * math.pi * R) * TPR) <= 1


def test_encoder_intervals_cover_time_with_dropouts() -> None:
    cfg = make_cfg(NOISE_FREE, {"sensors": {"encoder": {"dropout_prob": 0.3}}})
    enc = [s for s in _drive(cfg, until=10.0) if isinstance(s, EncoderSample)]
    assert 0.6 * 500 < len(enc) < 0.8 * 500
    np.testing.assert_allclose(sum(e.dt_s for e in enc), enc[-1].t_s)
    assert any(e.dt_s > 1.5 / 50 for e in enc)


def test_gyro_mean_error_matches_bias() -> None:
    cfg = make_cfg({"sensors": {"gyro": {"bias_rw_density_radps_sqrts": 0.0}}})
    samples = _drive(cfg, until=30.0)
    gt = {round(s.t_s, 9): s for s in samples if isinstance(s, GroundTruthSample)}
    gyro = [s for s in samples if isinstance(s, GyroSample)]
    err = np.array([g.omega_radps - gt[round(g.t_s, 9)].omega_radps for g in gyro])
    bias = cfg.sensors.gyro.bias_initial_radps
    std = cfg.sensors.gyro.noise_density_radps_sqrthz * math.sqrt(cfg.sensors.gyro.rate_hz)
    assert abs(err.mean() - bias) < 4 * std / math.sqrt(len(err))
    assert abs(err.std() / std - 1) < 0.1


def test_gyro_bias_random_walk_is_reported_in_truth() -> None:
    cfg = make_cfg(
        {
            "sensors": {
                "gyro": {"noise_density_radps_sqrthz": 0.0, "bias_rw_density_radps_sqrts": 0.01}
            }
        }
    )
    samples = _drive(cfg, until=20.0)
    gt = {round(s.t_s, 9): s for s in samples if isinstance(s, GroundTruthSample)}
    for g in (s for s in samples if isinstance(s, GyroSample)):
        t = gt[round(g.t_s, 9)]
        assert abs(g.omega_radps - t.omega_radps - t.gyro_bias_radps) < 1e-12
    biases = [s.gyro_bias_radps for s in gt.values()]
    assert np.std(np.diff(biases)) > 0


def test_stream_noise_independent_of_commands() -> None:
    """Gyro noise (omega_g - omega - b) is the same whatever the robot is told to do."""
    cfg = make_cfg({})
    a = _drive(cfg, v=0.1, w=0.0, until=5.0)
    b = _drive(cfg, v=0.4, w=-0.7, until=5.0)

    def noise(samples):
        gt = {round(s.t_s, 9): s for s in samples if isinstance(s, GroundTruthSample)}
        return np.array([
            g.omega_radps - gt[round(g.t_s, 9)].omega_radps - gt[round(g.t_s, 9)].gyro_bias_radps
            for g in samples if isinstance(g, GyroSample)
        ])  # fmt: skip

    np.testing.assert_allclose(noise(a), noise(b), atol=1e-12)
