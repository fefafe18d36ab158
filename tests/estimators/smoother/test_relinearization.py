"""The twists and gyro biases are not relinearised where every factor is linear in
them (graphnav/estimators/smoother/smoother.py ``_relinearize_thresholds``): the
estimates stay those of a window that relinearises every variable, to far below the
estimator's own error, and iSAM2 re-eliminates fewer variables per update."""

from __future__ import annotations

import math

import gtsam
import numpy as np
import pytest

from graphnav.estimators.smoother import Smoother, factors

from .scenario import make_cfg, run


def _feed(cfg, samples, linear_in_twist: bool, monkeypatch) -> tuple[Smoother, list[int]]:
    """A smoother (relinearising the twists or not) fed ``samples``; the variables
    iSAM2 re-eliminated in each keyframe update."""
    with monkeypatch.context() as m:
        m.setattr(Smoother, "_linear_in_twist", lambda self: linear_in_twist)
        sm = Smoother(cfg)
    reelim: list[int] = []
    update = sm._update

    def counted(*args, **kwargs) -> None:
        update(*args, **kwargs)
        reelim.append(sm.fixed_lag_smoother.getISAM2Result().getVariablesReeliminated())

    sm._update = counted
    for s in samples:
        sm.feed(s)
    return sm, reelim


def test_motion_factor_is_affine_in_the_twists():
    """The premise for the WNOA factor: for fixed poses its error is affine in
    (V_1, V_2), e(a + b) + e(0) = e(a) + e(b)."""
    f = factors.motion_factor(1, 2, 0.0, 3, 4, 0.05, [1.0, 0.1, 2.0])
    rng = np.random.default_rng(0)

    def error(v1: np.ndarray, v2: np.ndarray) -> np.ndarray:
        values = gtsam.Values()
        values.insert(1, gtsam.Pose2(0.1, 0.2, 0.3))
        values.insert(3, gtsam.Pose2(0.11, 0.21, 0.32))
        values.insert(2, v1)
        values.insert(4, v2)
        return f.unwhitenedError(values)

    a1, a2, b1, b2 = (rng.normal(size=3) for _ in range(4))
    zero = np.zeros(3)
    got = error(a1 + b1, a2 + b2) + error(zero, zero)
    np.testing.assert_allclose(got, error(a1, a2) + error(b1, b2), atol=1e-12)


def test_linear_in_twist_only_where_every_factor_is():
    assert Smoother(make_cfg())._linear_in_twist()
    off = [
        {"estimator.depth": {"estimate": True}},
        {"estimator.smoother": {"robust_kernel": "huber"}},
        {"estimator.smoother.calibration": {"gyro_scale": True}},
    ]
    for extra in off:
        assert not Smoother(make_cfg(extra))._linear_in_twist(), extra


def test_estimates_match_relinearising_every_variable(monkeypatch):
    cfg = make_cfg(duration_s=12.0)
    fed = run(cfg).fed
    sm, reelim = _feed(cfg, fed, True, monkeypatch)
    ref, reelim_ref = _feed(cfg, fed, False, monkeypatch)
    a, b = sm.smoothed(), ref.smoothed()
    assert len(a) == len(b) > 300
    pos = max(math.hypot(x.x_m - y.x_m, x.y_m - y.y_m) for x, y in zip(a, b, strict=True))
    theta = max(abs(x.theta_rad - y.theta_rad) for x, y in zip(a, b, strict=True))
    v = max(abs(x.v_mps - y.v_mps) for x, y in zip(a, b, strict=True))
    assert pos < 1e-5 and theta < 1e-5 and v < 1e-5, (pos, theta, v)
    e, f = sm.estimate(), ref.estimate()
    assert e.x_m == pytest.approx(f.x_m, abs=1e-5) and e.y_m == pytest.approx(f.y_m, abs=1e-5)
    np.testing.assert_allclose(e.P_pose, f.P_pose, rtol=1e-3, atol=1e-12)
    assert np.mean(reelim) < 0.8 * np.mean(reelim_ref), (np.mean(reelim), np.mean(reelim_ref))
