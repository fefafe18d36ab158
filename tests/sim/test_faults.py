"""The fault injector (graphnav/sim/faults.py): each kind does what the catalogue says."""

from __future__ import annotations

import math

import numpy as np
import pytest

from graphnav import config as config_mod
from graphnav.config.faults import FaultSpec
from graphnav.core.measurements import (
    CameraFrame,
    EncoderSample,
    GroundTruthSample,
    GyroSample,
    VisionSample,
)
from graphnav.sim.faults import FaultInjector, estimator_config
from graphnav.sim.sensors import twist_from_ticks
from graphnav.sim.world import World

CFG = config_mod.from_dict({})


def _inj(**kw) -> FaultInjector:
    return FaultInjector((FaultSpec(**kw),), CFG, seed=0)


def _vision(t: float, **kw) -> VisionSample:
    base = dict(
        t_s=t, anchor_id=1, anchor_t_s=0.0, chain_event=False, rel_x_over_d=0.1,
        rel_y_over_d=0.0, rel_theta_rad=0.0, world_x_over_d=0.1, world_y_over_d=0.0,
        world_theta_rad=0.0, omega_radps=0.0, v_over_d_per_s=0.05, vy_over_d_per_s=0.0,
        pose_valid=True, velocity_valid=True,
    )  # fmt: skip
    base.update(kw)
    return VisionSample(**base)


def _frame(t: float, value: int = 100) -> CameraFrame:
    rng = np.random.default_rng(int(t * 1000))
    return CameraFrame(t, int(t * 30), rng.integers(0, 255, (8, 8), dtype=np.uint8) | value)


@pytest.mark.parametrize(
    ("kind", "check"),
    [
        ("vision_blackout", lambda im, orig: np.all(im == 0)),
        ("vision_textureless", lambda im, orig: np.all(im == 128)),
        ("vision_lights", lambda im, orig: im.max() <= math.ceil(0.03 * orig.max())),
    ],
)
def test_image_faults_only_inside_the_window(kind, check):
    inj = _inj(kind=kind, onset_s=1.0, duration_s=1.0)
    before, inside, after = _frame(0.5), _frame(1.5), _frame(2.5)
    assert inj.sensor_stage([before])[0].image is before.image
    faulted = inj.sensor_stage([inside])[0]
    assert faulted.t_s == inside.t_s and check(faulted.image, inside.image)
    assert inj.sensor_stage([after])[0].image is after.image


def test_frozen_camera_repeats_the_last_image_before_onset():
    inj = _inj(kind="vision_frozen", onset_s=1.0, duration_s=1.0)
    last = _frame(0.9)
    inj.sensor_stage([last])
    for t in (1.0, 1.3, 1.9):
        out = inj.sensor_stage([_frame(t)])[0]
        assert out.t_s == t and np.array_equal(out.image, last.image)
    fresh = _frame(2.1)
    assert inj.sensor_stage([fresh])[0].image is fresh.image


def test_half_of_the_frames_are_dropped():
    inj = _inj(kind="vision_drop", onset_s=0.0, duration_s=100.0, drop_fraction=0.5)
    kept = sum(len(inj.sensor_stage([_frame(k / 30)])) for k in range(1, 2001))
    assert 900 < kept < 1100  # binomial(2000, 0.5): +-4.5 sigma


def test_wrong_homography_every_tenth_valid_sample():
    inj = _inj(kind="vision_wrong_homography", onset_s=0.0, duration_s=10.0, every_n=10)
    outs = [inj.vision_stage(_vision(k / 30))[0] for k in range(1, 31)]
    wrong = [i for i, v in enumerate(outs) if v.world_x_over_d != pytest.approx(0.1)]
    assert wrong == [9, 19, 29]
    assert all(outs[i].pose_valid for i in wrong)
    assert outs[9].world_theta_rad == pytest.approx(0.3)


def test_gyro_bias_step_and_saturation():
    inj = _inj(kind="gyro_bias_step", onset_s=1.0, duration_s=1.0)
    assert inj.sensor_stage([GyroSample(1.5, 0.1)])[0].omega_radps == pytest.approx(
        0.1 + math.radians(0.5)
    )
    assert inj.sensor_stage([GyroSample(2.5, 0.1)])[0].omega_radps == 0.1
    sat = _inj(kind="gyro_saturation", onset_s=0.0, duration_s=5.0, saturation_radps=0.05)
    assert sat.sensor_stage([GyroSample(1.0, -0.3)])[0].omega_radps == -0.05
    assert sat.sensor_stage([GyroSample(1.1, 0.01)])[0].omega_radps == 0.01
    spike = _inj(kind="gyro_spike", onset_s=1.0, duration_s=0.02, spike_radps=2.0)
    assert spike.sensor_stage([GyroSample(1.01, 0.1)])[0].omega_radps == pytest.approx(2.1)
    assert spike.sensor_stage([GyroSample(1.03, 0.1)])[0].omega_radps == 0.1


def _enc_stream(n: int, d_ticks: int = 100, dt: float = 0.02):
    r, enc = CFG.robot, CFG.sensors.encoder
    v, w = twist_from_ticks(
        d_ticks, d_ticks, dt, r.wheel_radius_m, r.axle_track_m, enc.ticks_per_rev
    )
    return [
        EncoderSample((k + 1) * dt, (k + 1) * d_ticks, (k + 1) * d_ticks, dt, v, w)
        for k in range(n)
    ]


def test_encoder_reset_restarts_the_counters_and_jumps_the_velocity_once():
    inj = _inj(kind="encoder_reset", onset_s=0.2, duration_s=0.0)
    stream = _enc_stream(20)
    out = [inj.sensor_stage([s])[0] for s in stream]
    k = 9  # the sample at t = 0.2 s
    assert out[k - 1] is stream[k - 1]
    assert out[k].ticks_left == 100 and out[k].ticks_right == 100  # counted since the reset
    # the driver's difference: 100 - 900 ticks (the counter before the reset)
    assert out[k].v_mps == pytest.approx(-8 * stream[k].v_mps)
    assert out[k + 1].v_mps == pytest.approx(stream[k + 1].v_mps)
    assert out[-1].ticks_left == 100 * (20 - k)


def test_wheel_slip_over_counts_the_left_wheel():
    inj = _inj(kind="wheel_slip", onset_s=0.1, duration_s=0.1, slip_fraction=0.5)
    stream = _enc_stream(20)
    out = [inj.sensor_stage([s])[0] for s in stream]
    inside = [o for o, s in zip(out, stream) if 0.1 <= s.t_s < 0.2]
    assert inside and all(o.omega_radps < -0.1 for o in inside)  # left faster: turns right
    assert out[-1].omega_radps == pytest.approx(stream[-1].omega_radps)  # after: true rates
    assert out[-1].ticks_left > stream[-1].ticks_left  # the counter kept the extra ticks


def test_sample_faults_nan_duplicates_backwards_clock_jump():
    nan = _inj(kind="samples_nan_inf", onset_s=0.0, duration_s=10.0, every_n=2)
    outs = [nan.sensor_stage([GyroSample(k * 0.01, 0.1)])[0] for k in range(1, 13)]
    bad = [o for o in outs if not (math.isfinite(o.t_s) and math.isfinite(o.omega_radps))]
    assert len(bad) == 6
    dup = _inj(kind="samples_duplicated", onset_s=0.0, duration_s=1.0)
    assert len(dup.sensor_stage([GyroSample(0.5, 0.1)])) == 2
    back = _inj(kind="samples_backwards", onset_s=0.0, duration_s=1.0, every_n=1)
    assert back.sensor_stage([GyroSample(0.5, 0.1)])[0].t_s == pytest.approx(0.4)
    jump = _inj(kind="samples_clock_jump", onset_s=0.0, duration_s=1.0)
    assert jump.vision_stage(_vision(0.5))[0].t_s == pytest.approx(5.5)
    gt = GroundTruthSample(0.5, 0, 0, 0, 0, 0, 0)
    assert jump.sensor_stage([gt]) == [gt]  # ground truth is never faulted


def test_bursts_hold_samples_and_release_them_in_order():
    inj = _inj(kind="samples_burst", onset_s=0.0, duration_s=1.0, burst_size=5)
    delivered = []
    for k in range(1, 13):
        delivered.append(inj.sensor_stage([GyroSample(k * 0.01, 0.0)]))
    sizes = [len(d) for d in delivered]
    assert sizes == [0, 0, 0, 0, 5, 0, 0, 0, 0, 5, 0, 0]
    tail = inj.sensor_stage([GyroSample(1.5, 0.0)])  # after the window: the rest, then it
    assert [s.t_s for s in tail] == pytest.approx([0.11, 0.12, 1.5])


def test_kidnap_moves_the_true_pose_with_the_wheels_locked():
    cfg = config_mod.override(CFG, "vision.mode", "ideal")
    world = World(cfg, 0, render=False)
    inj = FaultInjector((FaultSpec(kind="kidnap", onset_s=0.0),), cfg, 0)
    enc_before = world._encoder._inc_left_m  # noqa: SLF001 - the wheels' accumulated travel
    inj.before_advance(world, 0.1)
    truth = world.truth()
    assert truth.x_m == pytest.approx(0.3) and truth.y_m == pytest.approx(0.0)
    assert truth.theta_rad == pytest.approx(math.radians(20.0))
    assert world._encoder._inc_left_m == enc_before  # noqa: SLF001
    inj.before_advance(world, 0.2)  # once only
    assert world.truth().x_m == pytest.approx(0.3)


def test_depth_prior_fault_changes_only_what_the_estimators_are_told():
    cfg = config_mod.from_dict({"faults": [{"kind": "depth_prior"}]})
    est_cfg = estimator_config(cfg)
    assert est_cfg.estimator.depth.estimate
    assert est_cfg.estimator.depth.initial_m == pytest.approx(3 * cfg.world.d_star_m)
    assert est_cfg.world.d_star_m == cfg.world.d_star_m


def test_faults_config_section_errors_name_the_key():
    with pytest.raises(config_mod.ConfigError, match=r"faults\[0\].kind"):
        config_mod.from_dict({"faults": [{"kind": "meteor"}]})
    with pytest.raises(config_mod.ConfigError, match=r"faults\[1\].onset_s"):
        config_mod.from_dict({"faults": [{}, {"onset_s": -1.0}]})
