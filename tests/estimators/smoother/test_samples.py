"""Pure sample helpers of the smoother."""

from __future__ import annotations

import math

import gtsam
import numpy as np
import pytest

from graphnav.core.measurements import SampleError, VisionSample
from graphnav.estimators.smoother.samples import shift_to_keyframe, validate


def _vision(t_s: float, rel: gtsam.Pose2, world: gtsam.Pose2, d: float) -> VisionSample:
    return VisionSample(
        t_s, 1, 0.0, False, rel.x() / d, rel.y() / d, rel.theta(),
        world.x() / d, world.y() / d, world.theta(), 0.3, 0.1, 0.0, True, True,
    )  # fmt: skip


def test_shift_to_keyframe_follows_constant_twist():
    """On a constant-twist arc the shifted frame equals the pose at the keyframe time."""
    d, twist, dt = 2.22, np.array([0.25, 0.0, 0.4]), 0.008
    anchor = gtsam.Pose2(0.3, -0.1, 0.2)
    at_kf = anchor.compose(gtsam.Pose2(0.4, 0.05, 0.3))
    at_vis = at_kf.compose(gtsam.Pose2.Expmap(twist * dt))
    s = _vision(1.0, anchor.between(at_vis), at_vis, d)
    out = shift_to_keyframe(s, dt, twist, d)
    rel_kf = anchor.between(at_kf)
    np.testing.assert_allclose(
        [out.rel_x_over_d * d, out.rel_y_over_d * d, out.rel_theta_rad],
        [rel_kf.x(), rel_kf.y(), rel_kf.theta()],
        atol=1e-12,
    )
    np.testing.assert_allclose(
        [out.world_x_over_d * d, out.world_y_over_d * d, out.world_theta_rad],
        [at_kf.x(), at_kf.y(), at_kf.theta()],
        atol=1e-12,
    )
    assert out.omega_radps == s.omega_radps and out.t_s == s.t_s
    assert shift_to_keyframe(s, 0.0, twist, d) is s


def test_validate_names_stream_and_field():
    s = _vision(1.0, gtsam.Pose2(), gtsam.Pose2(), 2.22)
    validate(s, 0.5)
    with pytest.raises(SampleError, match="vision sample at t=1.000000 s is out of order"):
        validate(s, 1.5)
    bad = VisionSample(
        1.0, 1, 0.0, False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, math.inf, 0.1, 0.0, False, True
    )
    with pytest.raises(SampleError, match="omega_radps"):
        validate(bad, None)
    with pytest.raises(SampleError, match="unknown sample type"):
        validate("x", None)  # type: ignore[arg-type]


def test_a_gap_longer_than_max_gap_restarts_the_window():
    """Found by fuzzing: a 30 s gap made GTSAM report an indeterminate system. Now the
    window restarts from the last estimate and the sample after the gap is used."""
    from graphnav import config as config_mod
    from graphnav.core.measurements import EncoderSample, GyroSample
    from graphnav.estimators.registry import build_estimator
    from graphnav.sim.calibration import calibrated_copy

    cfg = config_mod.from_dict({})
    est = build_estimator(cfg, "smoother", calibration=calibrated_copy(cfg))
    for k in range(100):
        est.feed(GyroSample(k * 0.01, 0.0))
        if k % 2:
            est.feed(EncoderSample(k * 0.01, 0, 0, 0.02, 0.1, 0.0))
    before = est.estimate()
    est.feed(GyroSample(31.0, 0.1))
    after = est.estimate()
    assert est.gap_restarts == 1 and est.resets == 0 and not est.rejected
    assert after.t_s == 31.0 and after.x_m > before.x_m  # carried on at constant twist
    assert np.trace(after.P_pose) > 100.0 * np.trace(before.P_pose)
    with pytest.raises(SampleError, match="out of order"):
        est.feed(GyroSample(1.5, 0.1))  # before the gap: older than the newest keyframe


def _velocity_only(t_s: float, omega: float, v_over_d: float) -> VisionSample:
    nan = math.nan
    return VisionSample(
        t_s, 0, t_s, False, nan, nan, nan, nan, nan, nan, omega, v_over_d, nan, False, True,
    )  # fmt: skip


def _no_vision(t_s: float) -> VisionSample:
    nan = math.nan
    return VisionSample(
        t_s, 0, t_s, False, nan, nan, nan, nan, nan, nan, nan, nan, nan, False, False,
    )  # fmt: skip


def test_implausible_samples_are_rejected_at_the_boundary():
    """The bounds the slow fuzz profile needed (graphnav.core.measurements.validate_sample):
    each side of each bound."""
    from graphnav.core.measurements import (
        MAX_ODOMETRY_OMEGA_RADPS,
        MAX_ODOMETRY_V_MPS,
        MAX_VISION_OMEGA_RADPS,
        MAX_VISION_V_OVER_D_PER_S,
        EncoderSample,
        GyroSample,
    )

    validate(_velocity_only(0.0, 0.0, MAX_VISION_V_OVER_D_PER_S), None)
    validate(_velocity_only(0.0, -MAX_VISION_OMEGA_RADPS, 0.0), None)
    validate(EncoderSample(0.0, 0, 0, 0.02, -MAX_ODOMETRY_V_MPS, MAX_ODOMETRY_OMEGA_RADPS), None)
    validate(GyroSample(0.0, -MAX_ODOMETRY_OMEGA_RADPS), None)
    for bad, field in (
        (_velocity_only(0.0, 0.0, 2102.0), "v_over_d_per_s"),
        (_velocity_only(0.0, -101.0, 0.0), "omega_radps"),
        (EncoderSample(0.0, 0, 0, 0.02, 10.5, 0.0), "v_mps"),
        (EncoderSample(0.0, 0, 0, 0.02, 0.1, -150.0), "omega_radps"),
        (GyroSample(0.0, 82477.0), "omega_radps"),
    ):
        with pytest.raises(SampleError, match=field):
            validate(bad, None)
    validate(_no_vision(0.0), None)  # an invalid velocity's fields are not checked


@pytest.mark.parametrize("v_over_d", [2102.0, -2334.98])
def test_an_absurd_velocity_no_longer_breaks_the_depth_estimate(v_over_d):
    """The slow fuzz profile's failures, minimised: with d* estimated, a "valid" vision
    velocity of |v/d*| ~ 2000 1/s made the next keyframe's GTSAM update indeterminate
    (or overflowed exp of the depth variable). It is now rejected and the estimate
    stays finite."""
    import dataclasses

    from graphnav import config as config_mod
    from graphnav.core.measurements import GyroSample
    from graphnav.estimators.registry import build_estimator

    cfg = config_mod.override(config_mod.from_dict({}), "estimator.depth.estimate", True)
    est = build_estimator(dataclasses.replace(cfg), "smoother")
    with pytest.raises(SampleError, match="v_over_d_per_s"):
        est.feed(_velocity_only(0.0, 0.0, v_over_d))
    for s in (_no_vision(0.0), GyroSample(0.0, 0.0), _no_vision(0.09375)):
        est.feed(s)
    e = est.estimate()
    assert all(math.isfinite(v) for v in (e.x_m, e.y_m, e.theta_rad, e.v_mps, e.d_star_m))


@pytest.mark.parametrize("factorization", ["cholesky", "qr"])
def test_a_window_gtsam_cannot_marginalise_gives_an_unknown_covariance(factorization):
    """The slow fuzz profile's third failure, minimised (each value plausible alone, the
    sequence not): estimate() raised GTSAM's IndeterminateSystem from the depth's
    marginal. With Cholesky the estimate now stands with its covariance unknown (NaN, as
    when it is not computed); with QR (the default) the marginal is had."""
    from graphnav import config as config_mod
    from graphnav.core.measurements import EncoderSample, GyroSample
    from graphnav.estimators.registry import build_estimator

    cfg = config_mod.override(config_mod.from_dict({}), "estimator.depth.estimate", True)
    cfg = config_mod.override(cfg, "estimator.smoother.factorization", factorization)
    est = build_estimator(cfg, "smoother")
    for s in (
        GyroSample(0.0, 5e-324),
        _velocity_only(0.0, 3.4391562787259318, -10.0),
        GyroSample(0.12609271833052005, -3.84655705238042e-115),
        EncoderSample(0.28450599748344935, -4683235, -132, 5e-324, -0.4269904847302737,
                      -6.148236692171864),
        EncoderSample(0.3609719023946874, 0, -30882970303933144, 7.952131184592449,
                      2.225073858507203e-309, -9.51708270955503e-42),
    ):  # fmt: skip
        est.feed(s)
    e = est.estimate()
    assert all(math.isfinite(v) for v in (e.x_m, e.y_m, e.theta_rad, e.v_mps, e.d_star_m))
    if factorization == "cholesky":
        assert np.isnan(e.P_pose).all()
    else:
        assert np.allclose(e.P_pose, e.P_pose.T) and np.linalg.eigvalsh(e.P_pose).min() > 0.0
