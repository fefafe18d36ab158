"""The smoother's online calibration factors (Jacobians vs central
differences), the constant-twist shift, calibration recovery on a short simulated drive,
late / out-of-order samples and the chi-square test at insertion."""

from __future__ import annotations

import dataclasses
import math

import gtsam
import numpy as np
import pytest

from graphnav.config import override_many
from graphnav.core.measurements import EncoderSample, GyroSample, SampleError, VisionSample
from graphnav.estimators.smoother import aggregate, build_smoother, factors, samples
from graphnav.estimators.smoother import calibration as cv
from graphnav.estimators.smoother.keys import bias_key, depth_key, pose_key, velocity_key
from graphnav.sim.calibration import true_values

from .scenario import l2_errors, make_cfg, rms, run
from .test_factors import analytic_jacobians, numerical_jacobians

RNG = np.random.default_rng(13)


def _check(f, values: gtsam.Values) -> None:
    """Analytic (linearize: whitened) vs central differences, whitened by the model's R."""
    whiten = f.noiseModel().R()
    num = numerical_jacobians(f, values, list(f.keys()))
    ana = analytic_jacobians(f, values)
    for a, n in zip(ana, num, strict=True):
        np.testing.assert_allclose(a, whiten @ n, atol=1e-5, rtol=1e-5)


@pytest.mark.parametrize("case", range(5))
@pytest.mark.parametrize("which", ["both", "radii", "track"])
def test_encoder_calibration_factor_jacobians(case, which):
    rng = np.random.default_rng(case)
    vp, vk = velocity_key(0), velocity_key(1)
    rk = cv.WHEEL_RADII if which in ("both", "radii") else None
    bk = cv.AXLE_TRACK if which in ("both", "track") else None
    n = 3
    phis = [tuple(rng.normal(0.0, 3.0, 2)) for _ in range(n)]
    f = cv.encoder_calibration_factor(
        vp, vk, list(rng.uniform(0, 1, n)), phis, [1.0] * n, [1.0] * n, rk, bk, (0.1, 0.1), 0.38
    )
    values = gtsam.Values()
    values.insert(vp, rng.normal(0, 0.5, 3))
    values.insert(vk, rng.normal(0, 0.5, 3))
    if rk is not None:
        values.insert(rk, np.array([0.0975, 0.0972]) * (1 + rng.normal(0, 0.01, 2)))
    if bk is not None:
        values.insert(bk, np.array([0.381 * (1 + rng.normal(0, 0.01))]))
    _check(f, values)


def test_encoder_calibration_factor_is_the_encoder_factor_at_the_calibrated_values():
    """With r_L, r_R, b at the calibrated copy's values the residual is the existing
    (v, omega) encoder factor's, row for row."""
    radii, track = (0.0975, 0.0971), 0.383
    vs, ws, wts = [0.21, 0.19], [0.31, -0.12], [0.3, 0.8]
    phis = [cv.wheel_rates(v, w, radii, track) for v, w in zip(vs, ws, strict=True)]
    vp, vk = velocity_key(0), velocity_key(1)
    f_new = cv.encoder_calibration_factor(
        vp, vk, wts, phis, [1.0] * 2, [1.0] * 2, cv.WHEEL_RADII, cv.AXLE_TRACK, radii, track
    )
    f_old = factors.encoder_factor(vp, vk, wts, vs, ws, [1.0] * 2, [1.0] * 2)
    values = gtsam.Values()
    values.insert(vp, np.array([0.2, 0.0, 0.1]))
    values.insert(vk, np.array([0.22, 0.01, 0.2]))
    values.insert(cv.WHEEL_RADII, np.array(radii))
    values.insert(cv.AXLE_TRACK, np.array([track]))
    assert f_new.error(values) == pytest.approx(f_old.error(values), rel=1e-12, abs=1e-15)


@pytest.mark.parametrize("case", range(5))
@pytest.mark.parametrize("first", [False, True])
def test_gyro_scale_factor_jacobians(case, first):
    rng = np.random.default_rng(100 + case)
    vp = None if first else velocity_key(0)
    vk, bk = velocity_key(1), bias_key(1)
    n = 4
    f = cv.gyro_scale_factor(
        vp, vk, bk, cv.GYRO_SCALE, list(rng.uniform(0, 1, n)), list(rng.normal(0, 1, n)), 1.0
    )
    values = gtsam.Values()
    if vp is not None:
        values.insert(vp, rng.normal(0, 0.5, 3))
    values.insert(vk, rng.normal(0, 0.5, 3))
    values.insert(bk, rng.normal(0, 0.01, 1))
    values.insert(cv.GYRO_SCALE, np.array([1.0 + rng.normal(0, 0.02)]))
    _check(f, values)


@pytest.mark.parametrize("case", range(6))
@pytest.mark.parametrize("anchored", [True, False])
def test_offset_pose_factor_jacobians(case, anchored):
    rng = np.random.default_rng(200 + case)
    xa, va, xk, vk, d = pose_key(0), velocity_key(0), pose_key(1), velocity_key(1), depth_key()
    z = tuple(rng.normal(0, 0.3, 3))
    f = cv.offset_pose_factor(
        xa if anchored else None,
        va if anchored else None,
        xk,
        vk,
        d,
        cv.TIME_OFFSET,
        0.03,
        z,
        factors.gaussian([1.0, 1.0, 1.0]),
    )
    values = gtsam.Values()
    if anchored:
        values.insert(xa, gtsam.Pose2(*rng.normal(0, 1.0, 3)))
        values.insert(va, rng.normal(0, 0.5, 3))
    values.insert(xk, gtsam.Pose2(*rng.normal(0, 1.0, 3)))
    values.insert(vk, rng.normal(0, 0.5, 3))
    values.insert(d, np.array([math.log(1 / 2.22) + rng.normal(0, 0.1)]))
    values.insert(cv.TIME_OFFSET, np.array([0.03 + rng.normal(0, 0.05)]))
    _check(f, values)


def test_offset_pose_factor_at_zero_delta_is_the_discrete_homography():
    xa, ya, tha, xk, yk, thk = 0.3, -0.2, 0.4, 1.1, 0.5, 1.0
    z, rho = (0.1, 0.2, 0.3), 1 / 2.22
    e_ref, *_ = factors.discrete_homography_residual((xa, ya, tha), (xk, yk, thk), rho, z)
    e, _ = cv.offset_pose_residual(
        (gtsam.Pose2(xa, ya, tha), np.array([0.2, 0.0, 0.5])),
        gtsam.Pose2(xk, yk, thk),
        np.array([0.1, 0.0, -0.3]),
        rho,
        0.0,
        z,
    )
    np.testing.assert_allclose(e, e_ref, atol=1e-12)


def test_constant_twist_shift_round_trip_and_unicycle_arc():
    """Interpolation round trip: shifting a frame by dt and back is the identity; the
    offset residual vanishes when the frames are the arc's poses Delta before."""
    s = VisionSample(
        t_s=1.0, pose_valid=True, velocity_valid=True, anchor_id=0, anchor_t_s=0.5,
        chain_event=False, rel_x_over_d=0.2, rel_y_over_d=-0.1, rel_theta_rad=0.3,
        world_x_over_d=0.4, world_y_over_d=0.1, world_theta_rad=0.6,
        omega_radps=0.3, v_over_d_per_s=0.09, vy_over_d_per_s=0.0,
    )  # fmt: skip
    twist = np.array([0.2, 0.0, 0.3])
    back = samples.shift_to_keyframe(samples.shift_to_keyframe(s, 0.02, twist, 2.22), -0.02,
                                     twist, 2.22)  # fmt: skip
    for name in ("rel_x_over_d", "rel_y_over_d", "rel_theta_rad", "world_x_over_d"):
        assert getattr(back, name) == pytest.approx(getattr(s, name), abs=1e-12)
    # Unicycle arc X(t) = Exp(t V): the frames captured Delta before t_a, t_k.
    delta, ta, tk = 0.03, 0.7, 1.9
    arc = [gtsam.Pose2.Expmap(twist * t) for t in (ta - delta, tk - delta)]
    rel = arc[0].between(arc[1])
    d = 2.22
    z = (rel.x() / d, rel.y() / d, rel.theta())
    e, _ = cv.offset_pose_residual(
        (gtsam.Pose2.Expmap(twist * ta), twist),
        gtsam.Pose2.Expmap(twist * tk),
        twist,
        1 / d,
        delta,
        z,
    )
    np.testing.assert_allclose(e, 0.0, atol=1e-12)


# ----------------------------------------------------------------------------- runs

MISCALIBRATED = {
    "sensors.gyro": {"scale_factor_error": 0.01},
    "sensors.encoder": {
        "wheel_radius_error_left": 0.0025,
        "wheel_radius_error_right": -0.0025,
        "axle_track_error": 0.01,
    },
}
CALIB_ON = {
    "estimator.smoother.calibration": {
        "gyro_scale": True,
        "wheel_radii": True,
        "axle_track": True,
    }
}


# Alternating arcs: the turn rate changes sign every 1.5 s, so that the gyro scale is
# separable from the bias random walk and the track from the radii.
ZIGZAG = {
    "script": [{"duration_s": 1.0, "v_mps": 0.0, "omega_radps": 0.0}]
    + [
        {"duration_s": 1.5, "v_mps": 0.2 + 0.1 * (i % 2), "omega_radps": 0.5 * (-1) ** i}
        for i in range(40)
    ]
}


@pytest.fixture(scope="module")
def calib_run():
    return run(make_cfg({**MISCALIBRATED, **CALIB_ON, "run": ZIGZAG}, duration_s=14.0))


def test_calibration_recovery(calib_run):
    """From a nominal (spec-sheet) calibration off by 1 % (gyro scale), 0.25 % (radii)
    and 1 % (track): the radii end within 0.1 % (the required tolerance), which the nominal values
    are not; the gyro scale and the track move towards the truth (measured here: gyro
    +0.40 %, matching a least-squares fit of the readings to the true rate, 1.0141;
    track -0.64 %: an open bias, the report says); every std shrinks below the prior's."""
    sm = calib_run.smoother
    truth = true_values(sm._cfg)
    est = sm.calibration_estimate()
    prior = cv.named_values(
        {p.key: p.mean for p in sm._calib_priors.values()},
        {p.key: p.cov for p in sm._calib_priors.values()},
        sm._calib.gyro_scale,
    )
    for name in ("wheel_radius_left_m", "wheel_radius_right_m"):
        value, std = est[name]
        assert abs(prior[name][0] / truth[name] - 1) > 0.001, name  # nominal is off
        assert abs(value / truth[name] - 1) < 0.001, (name, value, truth[name])
    for name, shrink in (("gyro_scale", 0.5), ("axle_track_m", 0.8)):
        err, err0 = abs(est[name][0] / truth[name] - 1), abs(prior[name][0] / truth[name] - 1)
        assert err < shrink * err0, (name, est[name][0], truth[name])
    for name, (_, std) in est.items():
        assert std < 0.7 * prior[name][1], (name, std, prior[name][1])
    hist = sm.calibration_columns(np.array([0.5, 13.9]))
    assert hist["calib_gyro_scale"][1] == pytest.approx(est["gyro_scale"][0], rel=1e-3)
    assert math.isnan(hist["calib_gyro_scale_std"][0]) or hist["calib_gyro_scale_std"][0] > 0


def test_calibration_shrinks_odometry_drift_in_a_vision_blackout():
    """The calibrated odometry drifts less: a 4 s vision blackout after 8 s of
    calibration, the position error at its end with and without the variables."""

    def blackout(s: VisionSample):
        return None if 8.0 <= s.t_s < 12.0 else s

    errors = []
    for extra in (CALIB_ON, {}):
        res = run(make_cfg({**MISCALIBRATED, **extra, "run": ZIGZAG}, duration_s=12.0), blackout)
        errors.append(l2_errors(res, t_from_s=11.9)[-1])
    assert errors[0] < 0.7 * errors[1], errors


def test_time_offset_std_shrinks_only_with_acceleration():
    """The camera time offset is unobservable under constant twist (every frame's pose,
    moved back by Delta along the same twist, differs by a constant relative transform):
    its std stays near the prior's on a constant-velocity straight line (only the start
    informs it), and shrinks on a drive that accelerates (the scripted arcs)."""
    on = {"estimator.smoother.calibration": {"time_offset": True}}
    prior_std = 0.010
    script = {"script": [{"duration_s": 100.0, "v_mps": 0.2, "omega_radps": 0.0}]}
    sm = run(make_cfg({**on, "run": script}, duration_s=6.0)).smoother
    _, std_const = sm.calibration_estimate()["camera_time_offset_s"]
    sm = run(make_cfg(on, duration_s=14.0)).smoother
    _, std_acc = sm.calibration_estimate()["camera_time_offset_s"]
    # The start (0 -> 0.2 m/s at t = 0) is the straight drive's only acceleration.
    assert std_const > 0.5 * prior_std, (std_const, std_acc)
    assert std_acc < 0.5 * std_const, (std_const, std_acc)  # measured 6.1 vs 2.0 ms


def test_time_offset_is_found_when_the_twist_is_read_at_its_interval_midpoint():
    """Ideal vision stamped at the true capture time (offset 0), vision inserted at its
    time, t_d estimated. Each frame's twist is the one executed over the control period
    before it (actuation noise held for a period; the front-end's continuous homography is
    the mean over the frame interval). Read at the frame itself ("frame"), the twist is
    half a frame late and t_d takes up the lag: -12.3 +- 1.8 ms, 7 sigma. At the interval's
    midpoint ("midpoint"): -3.1 +- 1.3 ms."""
    found = {}
    for mode in ("frame", "midpoint"):
        extra = {
            "estimator.smoother": {"vision_velocity_time": mode, "late_vision": "insert"},
            "estimator.smoother.calibration": {"time_offset": True},
        }
        sm = run(make_cfg(extra, duration_s=14.0)).smoother
        found[mode] = sm.calibration_estimate()["camera_time_offset_s"]
    (td_f, std_f), (td_m, std_m) = found["frame"], found["midpoint"]
    assert abs(td_f) > 4.0 * std_f, found  # the lag, far outside the stated std
    assert abs(td_m) < 0.4 * abs(td_f) and abs(td_m) < 3.0 * std_m, found


def test_midpoint_twist_factors_span_the_keyframes_around_the_midpoint():
    """With "midpoint" every vision velocity factor of a frame between two vision
    keyframes holds both keyframes' velocity keys (weights of the interpolation)."""
    extra = {"estimator.smoother": {"vision_velocity_time": "midpoint"}}
    sm = run(make_cfg(extra, duration_s=2.0)).smoother
    spans = []
    for (keys, _), kinds in sm._registry.items():
        if {"continuous_homography", "vision"} & set(kinds):
            spans.append(sum(1 for k in keys if chr(gtsam.Symbol(k).chr()) == "v"))
    assert spans and spans.count(2) >= 0.9 * len(spans), spans


def _stream(cfg):
    """The samples of a short scripted drive, in order (scenario.run's feed)."""
    return run(cfg).fed


def test_late_insertion_equals_on_time_insertion():
    cfg = override_many(make_cfg(duration_s=6.0), [("estimator.smoother.late_vision", "insert")])
    fed = _stream(cfg)
    on_time = build_smoother(cfg)
    for s in fed:
        on_time.feed(s)
    # Each vision sample delivered 40 ms after its stamp (more than a camera period).
    late_order = sorted(fed, key=lambda s: s.t_s + (0.04 if isinstance(s, VisionSample) else 0.0))
    late = build_smoother(cfg)
    for s in late_order:
        late.feed(s)
    assert late.late_vision.count > 100
    a = {round(e.t_s, 6): e for e in on_time.smoothed()}
    b = {round(e.t_s, 6): e for e in late.smoothed()}
    # Same keyframes but at the start: before the first (late) vision sample arrives the
    # smoother makes a timer keyframe (t = 0.05 s) and attaches that frame to it.
    assert sorted(set(a) ^ set(b)) == [0.033333, 0.05]
    common = [t for t in a if t in b and t > 1.0]
    assert len(common) > 140
    for t in common:  # measured: 1.6e-5 at most, the start's difference decaying
        assert b[t].x_m == pytest.approx(a[t].x_m, abs=5e-5)
        assert b[t].y_m == pytest.approx(a[t].y_m, abs=5e-5)
        assert b[t].theta_rad == pytest.approx(a[t].theta_rad, abs=5e-5)
    # "as_current" on the same late stream is worse than inserting.
    cur = build_smoother(override_many(cfg, [("estimator.smoother.late_vision", "as_current")]))
    for s in late_order:
        cur.feed(s)
    ref = on_time.smoothed()[-30:]
    err = [abs(e.x_m - r.x_m) + abs(e.y_m - r.y_m) for e, r in zip(cur.smoothed()[-30:], ref)]
    assert max(err) > 1e-3, max(err)


def test_out_of_order_rejected_beyond_horizon_and_state_unchanged():
    cfg = make_cfg(duration_s=2.0)
    fed = _stream(cfg)
    sm = build_smoother(cfg)
    for s in fed:
        sm.feed(s)
    before = sm.estimate(2.0)
    old = GyroSample(t_s=2.0 - cfg.estimator.out_of_order_horizon_s - 0.1, omega_radps=0.0)
    with pytest.raises(SampleError, match="gyro.*out of order.*out_of_order_horizon_s"):
        sm.feed(old)
    vis = next(s for s in fed if isinstance(s, VisionSample))
    with pytest.raises(SampleError, match="vision.*out of order.*out_of_order_horizon_s"):
        sm.feed(vis)
    # Inside the horizon but before the newest keyframe: an encoder sample is refused.
    enc = next(s for s in reversed(fed) if isinstance(s, EncoderSample))
    with pytest.raises(SampleError, match="encoder.*newest keyframe"):
        sm.feed(dataclasses.replace(enc, t_s=sm.smoothed()[-1].t_s - 0.01))
    assert sm.rejected == {
        "gyro_older_than_horizon": 1,
        "vision_older_than_horizon": 1,
        "encoder_before_newest_keyframe": 1,
    }
    after = sm.estimate(2.0)
    assert (after.x_m, after.y_m, after.theta_rad) == (before.x_m, before.y_m, before.theta_rad)
    assert sm.extra_metrics()["out_of_order_rejected"]["gyro_older_than_horizon"] == 1


@pytest.mark.parametrize("threshold", [None, 10.0])
def test_chi_square_rejects_an_injected_outlier(threshold):
    """A discrete homography 0.3 m off (about 1e4 sigma) at t = 4 s: with the threshold
    it is rejected and counted (one more rejection than on the clean drive: the test
    whitens with the measurement noise only, no prediction covariance, so a few good
    frames exceed it too, measured 1 in 150 at 10, 4 at 5); without, it pulls the
    estimate off."""
    cfg = make_cfg(duration_s=5.0)
    if threshold is not None:
        cfg = override_many(cfg, [("estimator.smoother.vision_rejection_threshold", threshold)])
    hit = []

    def outlier(s: VisionSample):
        if s.pose_valid and not s.chain_event and not hit and s.t_s > 4.0:
            hit.append(s.t_s)
            return dataclasses.replace(s, rel_x_over_d=s.rel_x_over_d + 0.3 / 2.22)
        return s

    res = run(cfg, vision_filter=outlier)
    sm = res.smoother
    e = rms(l2_errors(res, t_from_s=4.0))
    if threshold is None:
        assert sm.vision_rejected == {}
        assert e > 0.01, e
        return
    clean = run(cfg).smoother.vision_rejected
    n0 = clean.get("discrete_homography", 0)
    assert sm.vision_rejected.get("discrete_homography", 0) == n0 + 1
    assert sm.extra_metrics()["vision_rejected_chi2"] == sm.vision_rejected
    assert e < 0.01, e


def test_encoder_wheel_rates_invert_the_conversion():
    """wheel_rates inverts (2a)/(2b) with the calibrated radii: v, omega back exactly."""
    radii, track = (0.0974, 0.0977), 0.382
    phi_l, phi_r = cv.wheel_rates(0.3, -0.4, radii, track)
    v = 0.5 * (radii[0] * phi_l + radii[1] * phi_r)
    w = (radii[1] * phi_r - radii[0] * phi_l) / track
    assert (v, w) == pytest.approx((0.3, -0.4), abs=1e-14)
    assert aggregate.encoder_time_s(EncoderSample(1.0, 0, 0, 0.02, 0.0, 0.0)) == 0.99


def test_calibrate_writes_an_overlay_that_any_backend_loads(calib_run, tmp_path):
    """`graphnav calibrate RUNDIR --out calibrated.toml --extends base.toml`: the
    calibrated copy of the overlay's config is the smoother's final estimates."""
    import json

    from graphnav.cli import main
    from graphnav.config import load
    from graphnav.estimators.registry import build_estimator
    from graphnav.sim.calibration import calibrated_copy

    run_dir = tmp_path / "run"
    run_dir.mkdir()
    metrics = calib_run.smoother.extra_metrics()
    (run_dir / "metrics.json").write_text(json.dumps(metrics))
    base = tmp_path / "base.toml"
    base.write_text('[vision]\nmode = "ideal"\n')
    out = tmp_path / "calibrated.toml"
    assert main(["calibrate", str(run_dir), "--out", str(out), "--extends", str(base)]) == 0
    cal = calibrated_copy(load(out))
    for name, entry in metrics["online_calibration"].items():
        assert getattr(cal, name) == entry["estimate"], name
    ekf = build_estimator(load(out), "ekf")
    assert ekf.gyro_scale == metrics["online_calibration"]["gyro_scale"]["estimate"]
    # The overlay exists now: refused without --force, replaced with it.
    assert main(["calibrate", str(run_dir), "--out", str(out)]) == 2
    out.write_text("# stale")
    assert main(["calibrate", str(run_dir), "--out", str(out), "--force"]) == 0
    assert "stale" not in out.read_text()
    # A run folder without online calibration: a one-line error, exit code 2.
    (run_dir / "metrics.json").write_text("{}")
    assert main(["calibrate", str(run_dir), "--out", str(tmp_path / "other.toml")]) == 2


def test_stamp_offsets_hold_vision_until_the_odometry_has_passed_it():
    """Camera on time, encoders 12 ms and gyro 9 ms late (stamp offsets): on the capture
    clock the odometry arrives after vision of a later time; held, every sample reaches
    the graph (none rejected "before the newest keyframe")."""
    cfg = make_cfg(
        {
            "sensors.encoder": {"time_offset_s": 0.012},
            "sensors.gyro": {"time_offset_s": 0.009},
            "estimator.smoother": {"late_vision": "insert"},
            "estimator.smoother.calibration": {"stamp_offsets": True},
        },
        duration_s=3.0,
    )
    res = run(cfg)
    sm = res.smoother
    assert sm.rejected == {}
    assert sm.out_of_order == {}  # no odometry sample older than the newest keyframe
    assert rms(l2_errors(res)) < 0.005


def test_vision_time_before_frame_end_moves_the_vision_keyframes():
    """[estimator] vision_time_before_frame_end_s: with stamp_offsets a vision sample's
    keyframe is at stamp - camera offset - that time (the rolling-shutter image's
    mid-exposure)."""
    base = {
        "sensors.camera": {"time_offset_s": 0.03},
        "estimator.smoother": {"late_vision": "insert"},
        "estimator.smoother.calibration": {"stamp_offsets": True},
    }
    cfg0 = make_cfg(base, duration_s=2.0)
    fed = run(cfg0).fed
    vision_stamps = [s.t_s for s in fed if isinstance(s, VisionSample)]
    for before_s in (0.0, 0.02):
        sm = build_smoother(
            override_many(cfg0, [("estimator.vision_time_before_frame_end_s", before_s)])
        )
        for s in fed:
            sm.feed(s)
        kf_t = np.array([e.t_s for e in sm.smoothed()])
        placed = [np.min(np.abs(kf_t - (t - 0.03 - before_s))) < 1e-9 for t in vision_stamps]
        assert np.mean(placed) > 0.9, (before_s, np.mean(placed))
