"""The smoother against simulator truth (ideal vision), and its boundary behaviour."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from graphnav.config import from_dict
from graphnav.core.measurements import (
    EncoderSample,
    Estimator,
    EstimatorMode,
    GyroSample,
    SampleError,
    VisionSample,
)
from graphnav.estimators.smoother import Smoother, build_smoother
from graphnav.estimators.smoother.keys import pose_key, velocity_key

from .scenario import l2_errors, make_cfg, rms, run, smoothed_l2_errors

D_TRUE = 2.22


@pytest.fixture(scope="module")
def known_depth_run():
    return run(make_cfg(duration_s=15.0))


def test_protocol():
    sm = build_smoother(from_dict({}))
    assert isinstance(sm, Estimator)
    assert isinstance(sm, Smoother)
    assert sm.name == "smoother"


def test_accuracy_known_depth(known_depth_run):
    res = known_depth_run
    assert sum(v.chain_event for v in res.vision) >= 5  # chained over several anchors
    e = l2_errors(res)
    assert np.all(np.isfinite(e))
    assert rms(e) < 0.02, rms(e)
    s = smoothed_l2_errors(res)
    assert len(s) == len(res.smoother.smoothed()) and len(s) > 400
    assert rms(s) < 0.02, rms(s)
    last, truth = res.estimates[-1], res.truth[-1]
    assert abs(math.remainder(last.theta_rad - truth.theta_rad, 2 * math.pi)) < 0.02
    assert abs(last.v_mps - truth.v_mps) < 0.03
    assert last.mode is EstimatorMode.FULL
    assert last.d_star_m == pytest.approx(D_TRUE, abs=1e-3)


def test_smoothed_keeps_final_values(known_depth_run):
    sm = known_depth_run.smoother
    out = sm.smoothed()
    times = [e.t_s for e in out]
    assert times == sorted(times) and times[0] < 0.05 and times[-1] > 14.9
    # Keyframes long gone from the window keep their values: calling again changes nothing.
    again = sm.smoothed()
    key = [(e.t_s, e.x_m, e.y_m, e.theta_rad, e.v_mps, e.gyro_bias_radps) for e in out[:100]]
    assert key == [
        (e.t_s, e.x_m, e.y_m, e.theta_rad, e.v_mps, e.gyro_bias_radps) for e in again[:100]
    ]


def test_newest_covariance_equals_per_key_marginals(known_depth_run):
    """The read-out's one joint query gives the pose and twist marginals that two
    marginalCovariance calls give (to rounding), the pose rotated to the world frame."""
    sm = known_depth_run.smoother
    P, _ = sm.newest_covariance(with_depth=False)
    twist_cov = sm._cov[2]
    k = len(sm._kf_t) - 1
    fls = sm.fixed_lag_smoother
    c, s = math.cos(sm._pose.theta()), math.sin(sm._pose.theta())
    J = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    P_want = J @ fls.marginalCovariance(pose_key(k)) @ J.T
    np.testing.assert_allclose(P, P_want, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(twist_cov, fls.marginalCovariance(velocity_key(k)), rtol=1e-9)


def test_graph_snapshot(known_depth_run):
    nodes, edges = known_depth_run.smoother.graph_snapshot()
    kinds = {k for _, k, _ in nodes}
    assert kinds == {"pose", "velocity", "bias", "depth"}
    types = {t for t, _ in edges}
    expected = {"motion", "encoder", "gyro", "continuous_homography", "discrete_homography"}
    assert expected <= types
    assert types <= expected | {"prior", "marginal"}
    names = {n for n, _, _ in nodes}
    for _, keys in edges:
        assert set(keys) <= names


def test_unknown_depth_converges():
    cfg = make_cfg(
        {"estimator.depth": {"estimate": True, "initial_m": 1.5 * D_TRUE, "initial_std_m": 1.0}},
        duration_s=5.0,
    )
    res = run(cfg)
    assert res.estimates[0] is None or res.estimates[5].d_star_m > 3.0  # starts 50 % off
    last = res.estimates[-1]
    assert abs(last.d_star_m - D_TRUE) < 0.02 * D_TRUE, last.d_star_m
    P, d_var = res.smoother.newest_covariance()
    assert 0.0 < d_var < 0.05**2
    _, edges = res.smoother.graph_snapshot()  # stacked vision factors shown as two edges
    types = {t for t, _ in edges}
    assert {"continuous_homography", "discrete_homography"} <= types
    assert all(k[-1] == "d0" for t, k in edges if t.endswith("homography"))
    assert np.all(np.linalg.eigvalsh(P) > 0.0)


def test_vision_blackout_recovers():
    def blackout(s: VisionSample) -> VisionSample:
        if 6.0 <= s.t_s < 16.0:
            return dataclasses.replace(
                s, pose_valid=False, velocity_valid=False, reason="blackout", rel_x_over_d=math.nan
            )
        return s

    res = run(make_cfg(duration_s=22.0), vision_filter=blackout)
    modes = {(round(g.t_s, 2)): e.mode for g, e in zip(res.truth, res.estimates, strict=True) if e}
    assert modes[10.0] is EstimatorMode.REDUCED and modes[20.0] is EstimatorMode.FULL
    e = l2_errors(res)
    assert np.all(np.isfinite(e))
    during = l2_errors(res, 6.0, 16.0)
    after = l2_errors(res, 19.0, 22.0)
    assert during.max() < 0.1  # encoders + gyro keep it bounded over 10 s
    # Vision is anchor-relative: the heading error odometry accumulated in the blackout
    # (mostly the encoders' wheel-radius mismatch, ~0.13 deg/s) is not observable
    # afterwards, so the position error keeps the blackout's heading offset (about
    # 1 deg here, 17 mm per metre driven) but stops drifting at odometry's rate.
    assert rms(after) < 0.05
    drift_during = (during[-1] - during[0]) / 10.0
    drift_after = (after[-1] - after[0]) / 3.0
    assert drift_after < drift_during + 0.002
    assert all(math.isfinite(x.x_m) for x in res.smoother.smoothed())


def test_anchor_kept_across_long_segment():
    cfg = make_cfg(
        {"vision.ideal": {"chain_distance_m": 50.0}, "estimator.smoother": {"lag_s": 1.0}},
        duration_s=6.0,
    )
    res = run(cfg)
    assert sum(v.chain_event for v in res.vision) == 1  # one anchor for the whole run
    nodes, edges = res.smoother.graph_snapshot()
    names = {n: t for n, _, t in nodes}
    anchors = {keys[0] for t, keys in edges if t == "discrete_homography"}
    assert len(anchors) == 1
    anchor = anchors.pop()
    assert names[anchor] < 0.1  # the anchor (first vision frame) is ~6 s old, lag 1 s
    assert min(t for n, t in names.items() if n.startswith("v")) > 4.5  # the rest is windowed
    newest = max((t, n) for n, t in names.items() if n.startswith("x"))[1]
    assert any(t == "discrete_homography" and k[:2] == [anchor, newest] for t, k in edges)
    assert rms(l2_errors(res)) < 0.01


def test_chain_event_starts_new_anchor(known_depth_run):
    nodes, edges = known_depth_run.smoother.graph_snapshot()
    times = {n: t for n, _, t in nodes}
    newest = max((t, n) for n, t in times.items() if n.startswith("x"))[1]
    last_chain_t = max(v.t_s for v in known_depth_run.vision if v.chain_event)
    (anchor,) = [k[0] for t, k in edges if t == "discrete_homography" and k[1] == newest]
    assert times[anchor] == pytest.approx(last_chain_t)
    # Anchors of earlier sets are released: none older than lag + chunk + one segment.
    assert all(times[k[0]] > 15.0 - 2.25 - 3.0 for t, k in edges if t == "discrete_homography")


@pytest.mark.parametrize(("kind", "builtin"), [("batch", True), ("incremental", False)])
def test_options_run(kind, builtin):
    cfg = make_cfg(
        {
            "estimator.smoother": {
                "kind": kind,
                "known_depth_builtin_factors": builtin,
                "lag_s": 0.5,
                "robust_kernel": "huber",
                "covariance_every_n_keyframes": 10,  # default 1; batch: reduced rate
            }
        },
        duration_s=3.0,
    )
    res = run(cfg)
    assert rms(l2_errors(res)) < 0.02
    last = res.estimates[-1]
    assert np.all(np.isfinite(last.P_pose))
    assert np.all(np.linalg.eigvalsh(last.P_pose) > 0.0)


def test_sample_errors():
    sm = build_smoother(make_cfg())
    sm.feed(GyroSample(0.01, 0.0))
    with pytest.raises(SampleError, match="gyro.*omega_radps"):
        sm.feed(GyroSample(0.02, math.nan))
    with pytest.raises(SampleError, match="encoder.*out of order"):
        sm.feed(EncoderSample(0.005, 0, 0, 0.02, 0.0, 0.0))
    with pytest.raises(SampleError, match="encoder.*dt_s"):
        sm.feed(EncoderSample(0.03, 0, 0, 0.0, 0.0, 0.0))
    bad = VisionSample(
        0.04, 0, 0.04, True, math.nan, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, True, False
    )
    with pytest.raises(SampleError, match="vision.*rel_x_over_d"):
        sm.feed(bad)
    # State unchanged: a good sample is still accepted, estimate finite.
    sm.feed(EncoderSample(0.05, 0, 0, 0.02, 0.0, 0.0))
    est = sm.estimate(0.1)
    assert est.t_s == 0.1 and math.isfinite(est.x_m)


def test_anchor_outside_window_falls_back_to_chained_pose():
    """A feature set whose anchor frame the smoother never saw uses world_* (EKF form)."""

    def late_start(s: VisionSample) -> VisionSample | None:
        return None if s.t_s < 0.5 else s  # camera frames before 0.5 s never arrive

    cfg = make_cfg({"vision.ideal": {"chain_distance_m": 0.3}}, duration_s=3.0)
    res = run(cfg, vision_filter=late_start)
    # Anchor 0 (acquired at t = 1/30 s, kept until t ~ 2.5 s) was never a keyframe ->
    # chained-pose factors on one pose; later anchors are keyframes -> anchor-relative.
    nodes, edges = res.smoother.graph_snapshot()
    sizes = {len(k) for t, k in edges if t == "discrete_homography"}
    assert sizes == {1, 2}
    assert rms(l2_errors(res)) < 0.01


@pytest.mark.parametrize("seed", [3, 4])
def test_jitter_dropouts_and_textureless_patch(seed):
    """Regression: late frames right after timer keyframes once made iSAM2 fail
    (indeterminate system); now they attach to the keyframe. Unknown depth, 30 %
    camera dropouts, jitter on every stream, a textureless patch (reduced mode)."""
    cfg = make_cfg(
        {
            "sensors.camera": {"jitter_std_s": 0.003, "dropout_prob": 0.3},
            "sensors.encoder": {"jitter_std_s": 0.002, "dropout_prob": 0.1},
            "sensors.gyro": {"jitter_std_s": 0.001, "dropout_prob": 0.1},
            "world": {
                "textureless_patches": [
                    {"x_min_m": 0.6, "y_min_m": -1.0, "x_max_m": 1.0, "y_max_m": 1.0}
                ]
            },
            "estimator.depth": {"estimate": True, "initial_m": 1.5 * D_TRUE},
        },
        duration_s=15.0,
    )
    res = run(dataclasses.replace(cfg, run=dataclasses.replace(cfg.run, seed=seed)))
    modes = {e.mode for e in res.estimates if e}
    assert modes == {EstimatorMode.FULL, EstimatorMode.REDUCED}
    assert rms(l2_errors(res)) < 0.02
    assert abs(res.estimates[-1].d_star_m - D_TRUE) < 0.02 * D_TRUE


def test_every_sample_reaches_the_graph():
    """Within the lag nothing is marginalised: the encoder / gyro factors hold exactly
    one row pair / row per sample fed (no sample dropped, none counted twice)."""
    res = run(make_cfg(duration_s=1.5))
    sm = res.smoother
    n_enc = sum(1 for s in res.fed if isinstance(s, EncoderSample))
    n_gyro = sum(1 for s in res.fed if isinstance(s, GyroSample))
    graph = sm.fixed_lag_smoother.getFactors()
    factors_ = [graph.at(i) for i in range(graph.size()) if graph.at(i) is not None]
    _, edges = sm.graph_snapshot()
    assert len(edges) == len(factors_)  # known depth: one edge per factor
    rows = {"encoder": 0, "gyro": 0}
    for (kind, _), f in zip(edges, factors_, strict=True):
        if kind in rows:
            rows[kind] += f.dim()
    assert "marginal" not in {k for k, _ in edges}
    assert rows["encoder"] % 2 == 0
    assert rows["encoder"] // 2 + rows["gyro"] + sm.pending_samples == n_enc + n_gyro
    assert n_enc > 50 and n_gyro > 100


def test_chain_events_linked_and_first_anchor_pinned():
    """Noise-free ideal vision: the new anchor of a chain event is tied to the old
    anchor (the old set's rel at the switch frame), the first anchor to the world
    origin, so the smoother follows the exact vision closely."""
    zero = {"rel_pos_std_over_d": 0.0, "rel_theta_std_rad": 0.0}
    zero |= {"omega_std_radps": 0.0, "v_std_over_d_per_s": 0.0}
    res = run(make_cfg({"vision.ideal": zero}, duration_s=8.0))
    chain_t = [v.t_s for v in res.vision if v.chain_event]
    assert len(chain_t) >= 3
    nodes, edges = res.smoother.graph_snapshot()
    key_at = {round(t, 6): n for n, _, t in nodes if n.startswith("x")}
    t_last = chain_t[-1]
    assert round(t_last, 6) in key_at
    new_anchor = key_at[round(t_last, 6)]
    links = [k for t, k in edges if t == "discrete_homography" and k[1] == new_anchor]
    assert links and all(k[0] != new_anchor for k in links)
    # Deterministic (seed 3): 1.3e-4 m with the links, 2.0e-4 m without.
    assert rms(smoothed_l2_errors(res)) < 1.6e-4, rms(smoothed_l2_errors(res))


def test_late_vision_at_start_keeps_depth_positive():
    """Realistic-lab seed 1 in miniature: the first vision sample, captured with the robot
    at rest (v_c / d* = -0.004 1/s, pixel noise) but delivered late and applied as if
    current at a keyframe where the encoders say 0.15 m/s, under the broad Table II depth
    prior (3.33 m, std 1.5 m). With the depth variable rho = 1/d* its least-squares
    solution was rho < 0 (d* = -101 m in the closed loop); with log(1/d*) d* stays > 0
    and the next consistent samples bring it back."""
    cfg = make_cfg(
        {"estimator.depth": {"estimate": True, "initial_m": 1.5 * D_TRUE, "initial_std_m": 1.5}}
    )
    sm = Smoother(cfg)
    v, dt = 0.15, 0.01
    t = 0.0
    for i in range(10):  # 0.1 s of encoder + gyro at 0.15 m/s
        t = 0.01 * (i + 1)
        sm.feed(EncoderSample(t, 0, 0, dt, v, 0.0))
        sm.feed(GyroSample(t, 0.0))

    def vision(t_s: float, x_m: float, v_over_d: float, chain: bool) -> VisionSample:
        x = x_m / D_TRUE
        return VisionSample(
            t_s, 0, 0.03, chain, x, 0.0, 0.0, x, 0.0, 0.0, 0.0, v_over_d, 0.0, True, True
        )

    sm.feed(vision(0.07, 0.0, -0.004, True))  # late by 0.03 s, seen at rest
    assert sm.late_vision.count == 1
    d_first = sm.estimate().d_star_m
    assert d_first > 0.0, d_first
    x_m = 0.0
    for i in range(30):  # then consistent samples at 0.15 m/s (0.3 s)
        t += 0.01
        x_m += v * dt
        sm.feed(EncoderSample(t, 0, 0, dt, v, 0.0))
        sm.feed(GyroSample(t, 0.0))
        if i % 3 == 2:
            sm.feed(vision(t, x_m, v / D_TRUE, False))
        assert sm.estimate().d_star_m > 0.0
    assert abs(sm.estimate().d_star_m - D_TRUE) < 0.5, sm.estimate().d_star_m


def test_failure_after_reset_is_one_line(monkeypatch):
    """If the re-initialised window fails too, SmootherError (an EstimatorError, which
    the CLI prints as one line) names the time and GTSAM's first lines, not the page."""
    import graphnav.estimators.smoother.smoother as smoother_mod
    from graphnav.core.errors import EstimatorError

    msg = "\nIndeterminate linear system detected while working near variable\nx3.\n\nThrown when"

    class Broken:
        def __init__(self, real):
            self.real = real

        def __getattr__(self, name):
            return getattr(self.real, name)

        def update(self, *args):
            raise RuntimeError(msg)

    sm = Smoother(make_cfg())
    for i in range(1, 4):
        sm.feed(GyroSample(i / 30, 0.0))
    n_kf = len(sm._kf_t)
    real_new = smoother_mod._new_fixed_lag_smoother
    monkeypatch.setattr(
        smoother_mod, "_new_fixed_lag_smoother", lambda *args: Broken(real_new(*args))
    )
    sm._fls = Broken(sm._fls)
    with pytest.raises(EstimatorError) as info:
        sm.feed(GyroSample(4 / 30, 0.0))
    text = str(info.value)
    assert "\n" not in text and "t=0.133333 s" in text and "again after a window reset" in text
    assert "near variable x3." in text and len(sm._kf_t) == n_kf + 1 and sm.resets == 1


def test_cli_prints_an_estimator_failure_in_one_line(monkeypatch, capsys):
    """A back-end failure reaches the user as one line and exit status 1, no traceback."""
    import graphnav.cli as cli
    import graphnav.cli.commands as commands
    from graphnav.estimators.smoother.smoother import SmootherError

    def fail(_args):
        raise SmootherError("smoother: GTSAM update at t=1.000000 s failed, and again")

    monkeypatch.setattr(commands, "_cmd_replay", fail)
    monkeypatch.delenv("GRAPHNAV_DEBUG", raising=False)
    assert cli.main(["replay", "somewhere", "--backend", "smoother", "--out", "x"]) == 1
    err = capsys.readouterr().err
    assert err == "graphnav: error: smoother: GTSAM update at t=1.000000 s failed, and again\n"


def test_late_opening_sample_attached_to_a_keyframe_keeps_the_heading():
    """The latency check, in miniature: turning on the spot at 0.9 rad/s from t = 0,
    every camera frame delivered 50 ms after its capture. Before the first frame arrives
    the odometry has made keyframes of its own, so the frame that opens the feature set
    is attached to the nearest one, up to a keyframe period from its capture time, and
    that keyframe is the set's anchor. Every later measurement is relative to the anchor
    IMAGE; read as relative to the keyframe, the whole run kept a heading offset of
    omega x (t_keyframe - t_image): -1.03 deg here (the closed loop's +0.7 to +1.5 deg).
    Re-expressed from the keyframe, the offset is below 0.01 deg (noise-free samples)."""
    omega, latency, t_first = 0.9, 0.05, 0.03
    t0 = 0.01  # the first keyframe (first odometry sample): heading 0 there
    cfg = make_cfg({"estimator.smoother": {"late_vision": "insert"}})
    sm = Smoother(cfg)
    frames = [t_first + i / 30.0 for i in range(90)]  # 30 Hz captures, 3 s
    due = list(frames)
    for i in range(1, 331):  # 100 Hz gyro, 50 Hz encoder, to 3.3 s
        t = 0.01 * i
        while due and due[0] + latency <= t + 1e-9:  # a frame becomes available
            t_c = due.pop(0)
            th = omega * (t_c - t_first)
            first = t_c == t_first
            sm.feed(
                VisionSample(
                    t_c,
                    0,
                    t_first,
                    first,
                    0.0,
                    0.0,
                    th,
                    0.0,
                    0.0,
                    omega * (t_c - t0),
                    omega,
                    0.0,
                    0.0,
                    True,
                    True,
                )  # fmt: skip
            )
        sm.feed(GyroSample(t, omega))
        if i % 2 == 0:
            sm.feed(EncoderSample(t, 0, 0, 0.02, 0.0, omega))
    assert sm.late_vision.count == len(frames)
    assert sm.vision_attached >= 1  # the opening frame went to an existing keyframe
    errors = [e.theta_rad - omega * (e.t_s - t0) for e in sm.smoothed() if e.t_s > 2.0]
    assert len(errors) > 10
    mean_deg = math.degrees(float(np.mean(errors)))
    assert abs(mean_deg) < 0.01, mean_deg


def test_the_covariance_grows_over_the_interval_after_the_newest_keyframe(known_depth_run):
    # P(t_kf + dt) = P_kf + J (dt^2 Sigma_V + dt^3 / 3 diag(q)) J^T, J = blockdiag(R, 1)
    sm = known_depth_run.smoother
    t_kf = sm._kf_t[-1]
    P_kf = sm.estimate(t_kf).P_pose
    _, _, twist_cov = sm._cov
    assert np.all(np.linalg.eigvalsh(twist_cov) > 0.0)
    for dt in (0.01, 0.1, 1.0):
        est = sm.estimate(t_kf + dt)
        c, s = math.cos(est.theta_rad), math.sin(est.theta_rad)
        J = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        grow = dt**2 * twist_cov + dt**3 / 3.0 * np.diag(sm._q_psd)
        np.testing.assert_allclose(est.P_pose, P_kf + J @ grow @ J.T, rtol=1e-9, atol=1e-15)
        assert np.all(np.linalg.eigvalsh(est.P_pose - P_kf) > 0.0)  # strictly larger
    # one second of extrapolation: the heading's variance grows by at least the twist's
    assert sm.estimate(t_kf + 1.0).P_pose[2, 2] >= P_kf[2, 2] + twist_cov[2, 2]


def test_before_the_first_update_the_start_prior_grows_with_the_twist_prior():
    # The first keyframe holds the start priors (pose and twist independent): a moving
    # robot's estimate 0.067 s later is the prior pose, and its covariance says so.
    sm = build_smoother(make_cfg(duration_s=1.0))
    sm.feed(GyroSample(0.0, 0.0))
    P0 = sm.estimate(0.0).P_pose
    P1 = sm.estimate(0.067).P_pose
    assert P1[2, 2] > 100.0 * P0[2, 2]
