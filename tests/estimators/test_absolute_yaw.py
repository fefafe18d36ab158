"""Absolute yaw in both back-ends, against synthetic truth: it bounds the heading error
that wrong odometry and a biased gyro leave, across the +-pi wrap too; the first yaw
sets the offset (start frame) or the reported frame (start_at_first_yaw); the gate;
validation; off by default it changes nothing; the factor's Jacobians; the EKF's rewind."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import gtsam
import numpy as np
import pytest

from graphnav import config as config_mod
from graphnav.core.measurements import (
    EncoderSample,
    GyroSample,
    OrientationSample,
    SampleError,
    StateEstimate,
    wrap_angle,
)
from graphnav.estimators import absolute_yaw as ay
from graphnav.estimators.ekf import build_ekf
from graphnav.estimators.smoother import build_smoother
from graphnav.estimators.smoother.yaw_factor import yaw_factor, yaw_residual
from graphnav.io.importer import import_log
from graphnav.logs.runlog import read_meta, samples_from_runlog
from graphnav.sim.calibration import calibrated_copy
from tests.estimators.absolute_drive import heading_errors, make_drive, run_backend
from tests.estimators.bag_orientation import imu_orientations

BACKENDS = ["ekf", "smoother"]
ON = [("estimator.orientation.enabled", True)]
OFFSET = 1.0  # the yaw source's reference relative to the start frame [rad]


def _v(t: float) -> float:
    return 0.5 if t > 1.0 else 0.0


def _w(t: float) -> float:
    return 0.3 * math.sin(0.2 * t) if t > 1.0 else 0.0


def _bad_odometry(**kw):
    """A skid-steer's yaw rate (1.3x plus 0.03 rad/s) and a 0.02 rad/s gyro bias."""
    base = dict(
        gyro_bias_radps=0.02,
        gyro_std_radps=0.035,
        enc_omega_scale=1.3,
        enc_omega_offset_radps=0.03,
    )
    return make_drive(40.0, _v, _w, **{**base, **kw})


@pytest.mark.parametrize("backend", BACKENDS)
def test_absolute_yaw_bounds_the_heading_error(backend: str) -> None:
    drive = _bad_odometry(yaw_offset_rad=OFFSET, yaw_std_rad=0.01)
    _, plain = run_backend(backend, drive, [])
    est, fused = run_backend(backend, drive, ON)
    assert heading_errors(drive, plain)[-1] > 0.5  # the odometry alone drifts
    err = heading_errors(drive, fused)
    assert err.max() < 0.03 and err.mean() < 0.01, (err.max(), err.mean())
    m = est.extra_metrics()["absolute_yaw"]
    n_yaw = sum(isinstance(s, OrientationSample) for s in drive.samples)
    assert m["received"] == n_yaw and m["ignored"] == 0
    assert n_yaw - 2 <= m["used"] <= n_yaw - 1  # the first sets the offset
    assert m["offset_rad"] == pytest.approx(OFFSET, abs=0.03)


@pytest.mark.parametrize("backend", BACKENDS)
def test_heading_across_the_wrap_at_pi(backend: str) -> None:
    """Turning on the spot and driving in circles: theta and the measured yaw cross
    +-pi several times; the wrapped error stays at the yaw's noise."""
    drive = make_drive(
        30.0, lambda t: 0.3, lambda t: 0.8, gyro_std_radps=0.035, enc_omega_scale=1.2,
        yaw_offset_rad=2.5, yaw_std_rad=0.01,
    )  # fmt: skip
    _, fused = run_backend(backend, drive, ON)
    assert np.ptp([drive.truth_at(e.t_s)[3] for e in fused]) > 4 * math.pi  # laps
    err = heading_errors(drive, fused)
    assert err.max() < 0.03, err.max()
    final, truth = fused[-1], drive.truth_at(fused[-1].t_s)
    assert math.hypot(final.x_m - truth[1], final.y_m - truth[2]) < 0.1


def test_the_ekf_row_wraps_its_innovation() -> None:
    """theta just below +pi, a measurement just above -pi: the update moves theta by
    the wrapped 0.02 rad, across the wrap, not by 2 pi - 0.02."""
    x = np.zeros(6)
    x[0] = math.pi - 0.01
    row = ay.yaw_row(x, -math.pi + 0.01, 1e-4)
    assert row.angle and row.coeffs == ((0, 1.0),)
    assert wrap_angle(row.z - row.hx) == pytest.approx(0.02)
    assert ay.gate_passes(row.z - row.hx, 1e-4, 3.0)  # 2 sigma, not 628


@pytest.mark.parametrize("backend", BACKENDS)
def test_start_at_first_yaw_reports_in_the_yaw_sources_frame(backend: str) -> None:
    drive = _bad_odometry(yaw_offset_rad=OFFSET, yaw_std_rad=0.01)
    _, start = run_backend(backend, drive, ON)
    est, rotated = run_backend(
        backend, drive, [*ON, ("estimator.orientation.start_at_first_yaw", True)]
    )
    assert heading_errors(drive, start).max() < 0.05  # the start frame
    assert heading_errors(drive, rotated, OFFSET).max() < 0.05  # the yaw source's
    # the same estimates, rotated about the start position by the first yaw's offset
    offset = est.extra_metrics()["absolute_yaw"]["offset_rad"]
    assert offset == pytest.approx(OFFSET, abs=0.03)
    c, s = math.cos(offset), math.sin(offset)
    for a, b in zip(start, rotated, strict=True):
        want = (c * a.x_m - s * a.y_m, s * a.x_m + c * a.y_m, wrap_angle(a.theta_rad + offset))
        assert (b.x_m, b.y_m, b.theta_rad) == pytest.approx(want, abs=1e-9)
    truth = drive.truth_at(rotated[-1].t_s)
    c, s = math.cos(OFFSET), math.sin(OFFSET)
    x_true, y_true = c * truth[1] - s * truth[2], s * truth[1] + c * truth[2]
    assert math.hypot(rotated[-1].x_m - x_true, rotated[-1].y_m - y_true) < 0.3


def test_rotate_estimate_is_a_rigid_rotation_of_pose_and_covariance() -> None:
    P = np.array([[0.04, 0.01, 0.002], [0.01, 0.09, -0.003], [0.002, -0.003, 0.01]])
    e = StateEstimate(1.0, 2.0, -1.0, 3.0, 0.5, 0.1, 0.0, 2.0, P)
    r = ay.rotate_estimate(e, 0.7)
    assert math.hypot(r.x_m, r.y_m) == pytest.approx(math.hypot(2.0, -1.0))
    assert r.theta_rad == pytest.approx(wrap_angle(3.7))
    assert np.linalg.eigvalsh(r.P_pose) == pytest.approx(np.linalg.eigvalsh(P))
    back = ay.rotate_estimate(r, -0.7)
    assert (back.x_m, back.y_m, back.theta_rad) == pytest.approx((2.0, -1.0, 3.0))
    np.testing.assert_allclose(back.P_pose, P, atol=1e-15)


@pytest.mark.parametrize("backend", BACKENDS)
def test_off_by_default_orientation_is_ignored_and_counted(backend: str) -> None:
    """With [estimator.orientation] off (the default) a log with an orientation stream
    gives bit for bit the estimates of the same log without it."""
    with_yaw = _bad_odometry(yaw_offset_rad=OFFSET, yaw_std_rad=0.01)
    without = dataclasses.replace(
        with_yaw, samples=[s for s in with_yaw.samples if not isinstance(s, OrientationSample)]
    )
    assert not config_mod.from_dict({}).estimator.orientation.enabled
    est, a = run_backend(backend, with_yaw, [])
    _, b = run_backend(backend, without, [])
    assert [(e.t_s, e.x_m, e.y_m, e.theta_rad) for e in a] == [
        (e.t_s, e.x_m, e.y_m, e.theta_rad) for e in b
    ]
    m = est.extra_metrics()["absolute_yaw"]
    n_yaw = len(with_yaw.samples) - len(without.samples)
    assert (m["received"], m["ignored"], m["used"]) == (n_yaw, n_yaw, 0)


@pytest.mark.parametrize("backend", BACKENDS)
def test_the_gate_rejects_a_wrong_yaw_and_counts_it(backend: str) -> None:
    drive = _bad_odometry(yaw_offset_rad=OFFSET, yaw_std_rad=0.01)
    t_bad = 20.005
    bad = [
        dataclasses.replace(s, yaw_rad=wrap_angle(s.yaw_rad + 1.0))
        if isinstance(s, OrientationSample) and abs(s.t_s - t_bad) < 1e-9
        else s
        for s in drive.samples
    ]
    wrong = dataclasses.replace(drive, samples=bad)
    gated = [*ON, ("estimator.orientation.yaw_rejection_threshold", 5.0)]
    est, _ = run_backend(backend, wrong, gated)
    m = est.extra_metrics()["absolute_yaw"]["gate"]
    assert m["threshold_sigma"] == 5.0 and m["rejected"] == 1 and m["tested"] > 1500
    off, _ = run_backend(backend, wrong, ON)
    assert off.extra_metrics()["absolute_yaw"]["gate"] == {
        "threshold_sigma": None,
        "tested": 0,
        "rejected": 0,
    }


def test_yaw_variance_is_the_samples_floored() -> None:
    s = OrientationSample(0.0, 0.1, yaw_var_rad2=2.5e-5)
    assert ay.yaw_variance(s, 1e-3) == 2.5e-5
    assert ay.yaw_variance(s, 0.01) == pytest.approx(1e-4)  # floored
    assert ay.yaw_variance(OrientationSample(0.0, 0.1), 0.01) == pytest.approx(1e-4)  # NaN
    floor = config_mod.from_dict({}).estimator.orientation.yaw_std_floor_rad
    assert floor**2 == pytest.approx(1e-9)  # robot_localization's


BAD = [
    (OrientationSample(0.1, math.nan), "yaw_rad"),
    (OrientationSample(0.1, math.inf), "yaw_rad"),
    (OrientationSample(0.1, 0.0, pitch_rad=math.nan), "pitch_rad"),
    (OrientationSample(0.1, 0.0, yaw_var_rad2=-1.0), "yaw_var_rad2"),
    (OrientationSample(0.1, 0.0, yaw_var_rad2=math.inf), "yaw_var_rad2"),
]


@pytest.mark.parametrize(("sample", "field"), BAD, ids=[f for _, f in BAD])
@pytest.mark.parametrize("enabled", [False, True])
def test_a_bad_orientation_is_refused_by_both(sample, field: str, enabled: bool) -> None:
    cfg = config_mod.override_many(config_mod.from_dict({}), [(ON[0][0], enabled)])
    calib = calibrated_copy(cfg)
    for est in (build_ekf(cfg, calib), build_smoother(cfg, calib)):
        est.feed(GyroSample(0.05, 0.01))
        with pytest.raises(SampleError, match=field):
            est.feed(sample)
        assert est.extra_metrics()["absolute_yaw"]["received"] == 0


def test_the_ekf_inserts_a_late_yaw_exactly_in_history_mode() -> None:
    """A late orientation sample rewinds the history mode like any other: the result
    equals the in-order one, counters included."""
    drive = _bad_odometry(yaw_offset_rad=OFFSET, yaw_std_rad=0.01)
    samples = [s for s in drive.samples if s.t_s < 5.0]
    late = [s for s in samples if isinstance(s, OrientationSample)][100]
    reordered = [s for s in samples if s is not late]
    i = next(i for i, s in enumerate(reordered) if s.t_s > late.t_s + 0.2)
    reordered.insert(i, late)
    cfg = config_mod.override_many(
        config_mod.from_dict({}), [*ON, ("estimator.ekf.history_length_s", 1.0)]
    )
    a, b = build_ekf(cfg, calibrated_copy(cfg)), build_ekf(cfg, calibrated_copy(cfg))
    for s in samples:
        a.feed(s)
    for s in reordered:
        b.feed(s)
    assert b.rewinds == 1
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_array_equal(a.P, b.P)
    assert a.extra_metrics()["absolute_yaw"] == b.extra_metrics()["absolute_yaw"]


def test_the_paper_mode_ekf_rejects_a_late_yaw_naming_its_stream() -> None:
    cfg = config_mod.override_many(config_mod.from_dict({}), ON)
    ekf = build_ekf(cfg, calibrated_copy(cfg))
    ekf.feed(GyroSample(0.2, 0.0))
    with pytest.raises(SampleError, match="orientation sample at t=0.100000 s is older"):
        ekf.feed(OrientationSample(0.1, 0.3))


@pytest.mark.parametrize("backend", BACKENDS)
def test_speed_is_projected_onto_the_ground_by_the_pitch(backend: str) -> None:
    """On a 0.3 rad slope the encoders report the body speed; with orientation fused
    the ground track is v cos(pitch) of it, the truth's."""
    drive = make_drive(20.0, _v, lambda t: 0.0, yaw_offset_rad=0.0, yaw_std_rad=0.001,
                       pitch_rad=0.3)  # fmt: skip
    truth_x = drive.truth_at(20.0)[1]
    for project, expect in ((True, truth_x), (False, truth_x / math.cos(0.3))):
        overrides = [*ON, ("estimator.orientation.project_speed_by_pitch", project)]
        _, est = run_backend(backend, drive, overrides)
        assert est[-1].x_m == pytest.approx(expect, rel=0.01), project


def test_the_yaw_factor_error_and_jacobians_match_the_residual() -> None:
    """GTSAM's error of the factor is 0.5 (e / sigma)^2 with the pure residual's e, at
    points away from its linearisation point (also across the wrap), and the residual's
    Jacobians match central differences in x_k's local coordinates and in v_k."""
    rng = np.random.default_rng(3)
    z, dt, sigma = 3.0, 0.02, 0.01
    f = yaw_factor(1, 2, z, dt, sigma)
    for _ in range(20):
        pose = gtsam.Pose2(*rng.normal(size=2), rng.uniform(-math.pi, math.pi))
        twist = rng.normal(size=3)
        values = gtsam.Values()
        values.insert(1, pose)
        values.insert(2, twist)
        e, j_pose, j_vel = yaw_residual(pose.theta(), twist[2], dt, z)
        assert f.error(values) == pytest.approx(0.5 * (e / sigma) ** 2, rel=1e-9, abs=1e-12)
        h = 1e-6
        for i in range(3):
            d = np.zeros(3)
            d[i] = h
            ep = yaw_residual(pose.retract(d).theta(), twist[2], dt, z)[0]
            em = yaw_residual(pose.retract(-d).theta(), twist[2], dt, z)[0]
            assert (ep - em) / (2 * h) == pytest.approx(j_pose[0, i], abs=1e-6)
            vp = yaw_residual(pose.theta(), (twist + d)[2], dt, z)[0]
            vm = yaw_residual(pose.theta(), (twist - d)[2], dt, z)[0]
            assert (vp - vm) / (2 * h) == pytest.approx(j_vel[0, i], abs=1e-6)


def test_an_encoder_sample_without_orientation_is_not_projected() -> None:
    s = EncoderSample(0.1, 0, 0, 0.02, 1.0, 0.0, v_var_m2ps2=0.01)
    assert ay.project_speed(s, 0.0) is s
    p = ay.project_speed(s, 0.5)
    assert (p.v_mps, p.v_var_m2ps2) == pytest.approx((math.cos(0.5), 0.01 * math.cos(0.5) ** 2))


TEST2 = Path(__file__).resolve().parents[1] / "data" / "bags" / "robot_localization_test2.bag"
# robot_localization's expected final position for test2.bag and its tolerance
# (test/test_ekf_localization_node_bag2.yaml), in its odometry frame
RL_FINAL_M, RL_TOLERANCE_M = (1.0206, 3.4292), 0.1383


@pytest.fixture(scope="module")
def test2_samples(tmp_path_factory) -> list:
    """test2.bag's encoder and gyro samples (``graphnav import``) with its IMU's
    orientations, in time order."""
    run = tmp_path_factory.mktemp("test2") / "run"
    import_log(TEST2, run)
    origin = read_meta(run)["extra"]["import"]["time_origin_ns"]
    merged = samples_from_runlog(run) + imu_orientations(TEST2, "/imu/data", origin)
    return sorted(merged, key=lambda s: s.t_s)


@pytest.mark.parametrize("backend", BACKENDS)
def test_test2_with_the_imus_orientation_ends_within_robot_localizations_tolerance(
    backend: str, test2_samples: list
) -> None:
    """The issue's check: with the IMU's orientation fused (its message covariance;
    every other figure the default), in robot_localization's odometry frame."""
    cfg = config_mod.override_many(
        config_mod.from_dict({}), [*ON, ("estimator.orientation.start_at_first_yaw", True)]
    )
    calib = calibrated_copy(cfg)
    est = build_ekf(cfg, calib) if backend == "ekf" else build_smoother(cfg, calib)
    for s in test2_samples:
        est.feed(s)
    final = est.estimate()
    dist = math.hypot(final.x_m - RL_FINAL_M[0], final.y_m - RL_FINAL_M[1])
    assert dist < RL_TOLERANCE_M, (final.x_m, final.y_m, dist)
    m = est.extra_metrics()["absolute_yaw"]
    assert m["offset_rad"] == pytest.approx(0.362, abs=1e-3)  # the first IMU yaw
