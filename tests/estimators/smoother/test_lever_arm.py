"""The camera's lever arm as a smoother variable: the factor's Jacobians (with and without
the yaw), its value at zero error, and observability: on arcs its std shrinks and it finds
an error injected into the relative poses; on a straight drive (no rotation between an
anchor and its frames) its std stays at the prior's."""

from __future__ import annotations

import math

import gtsam
import numpy as np
import pytest

from graphnav.estimators.smoother import calibration as cv
from graphnav.estimators.smoother import factors
from graphnav.estimators.smoother.keys import depth_key, pose_key

from .scenario import make_cfg, run
from .test_calibration import _check
from .test_revisit import DriftingChainWithRevisits

UNIT3 = factors.gaussian([1.0, 1.0, 1.0])
D_STAR_M = 2.22  # the scenario's ceiling (make_cfg: the default [world] d*)


def _values(rng, psi: float, delta) -> gtsam.Values:
    v = gtsam.Values()
    v.insert(pose_key(0), gtsam.Pose2(*rng.normal(0, 1.0, 3)))
    v.insert(pose_key(1), gtsam.Pose2(*rng.normal(0, 1.0, 3)))
    v.insert(depth_key(), np.array([math.log(1 / 2.22) + rng.normal(0, 0.1)]))
    v.insert(cv.MOUNT_YAW, np.array([psi]))
    v.insert(cv.LEVER_ARM, np.asarray(delta, dtype=float))
    return v


@pytest.mark.parametrize("case", range(6))
@pytest.mark.parametrize("with_yaw", [False, True])
def test_mount_pose_factor_jacobians(case, with_yaw):
    rng = np.random.default_rng(500 + case)
    z = tuple(rng.normal(0, 0.3, 3))
    yaw = cv.MOUNT_YAW if with_yaw else None
    f = cv.mount_pose_factor(pose_key(0), pose_key(1), depth_key(), yaw, cv.LEVER_ARM, z, UNIT3)
    _check(f, _values(rng, rng.normal(0, 0.3), rng.normal(0, 0.05, 2)))


def test_at_zero_error_it_is_the_discrete_homography_and_otherwise_the_lever_term():
    rng = np.random.default_rng(9)
    z = (0.1, -0.05, 0.2)
    values = _values(rng, 0.0, (0.0, 0.0))
    f = cv.mount_pose_factor(pose_key(0), pose_key(1), depth_key(), None, cv.LEVER_ARM, z, UNIT3)
    plain = factors.discrete_homography_factor(pose_key(0), pose_key(1), depth_key(), z, UNIT3)
    np.testing.assert_allclose(f.unwhitenedError(values), plain.unwhitenedError(values))
    delta = np.array([0.03, -0.02])
    values.update(cv.LEVER_ARM, delta)
    th = values.atPose2(pose_key(1)).theta() - values.atPose2(pose_key(0)).theta()
    c, s = math.cos(th), math.sin(th)
    rho = math.exp(float(values.atVector(depth_key())[0]))
    want = plain.unwhitenedError(values)[:2] - (np.eye(2) - [[c, -s], [s, c]]) @ delta * rho
    np.testing.assert_allclose(f.unwhitenedError(values)[:2], want, atol=1e-12)
    with pytest.raises(ValueError, match="neither"):
        cv.mount_pose_factor(pose_key(0), pose_key(1), depth_key(), None, None, z, UNIT3)


class LeverArmError(DriftingChainWithRevisits):
    """Vision filter: every relative translation short by (I - R(theta_rel)) delta / d*, as
    the front-end reports it when the true lever arm is delta beyond the calibrated one;
    the world chain (17) rebuilt from the changed relative poses."""

    def __init__(self, delta_m: tuple[float, float]) -> None:
        super().__init__(eps=0.0, revisits=False)
        self.delta = np.asarray(delta_m) / D_STAR_M

    def _bias(self, rel):
        c, s = math.cos(rel[2]), math.sin(rel[2])
        dx, dy = (np.eye(2) - [[c, -s], [s, c]]) @ self.delta
        return (rel[0] - dx, rel[1] - dy, rel[2])


def _estimate(extra: dict, delta, duration_s: float = 14.0):
    cfg = make_cfg({"estimator.smoother.calibration": {"lever_arm": True}, **extra}, duration_s)
    sm = run(cfg, vision_filter=LeverArmError(delta)).smoother
    cal = sm.calibration_estimate()
    prior = cfg.estimator.smoother.calibration.lever_arm_prior_std_m
    return cal["lever_arm_x_m"], cal["lever_arm_y_m"], prior


def test_lever_arm_is_observable_on_arcs():
    delta = (0.01, -0.008)  # m: the calibrated copy is told (0, 0)
    # 30 s of the scenario's arcs (measured: stds 0.9 / 1.8 mm; 1.3 / 2.5 mm after 14 s)
    (ex, sx), (ey, sy), prior = _estimate({}, delta, 30.0)
    assert max(sx, sy) < 0.5 * prior, (sx, sy)
    assert abs(ex - delta[0]) < 3 * sx + 1e-3, (ex, sx)
    assert abs(ey - delta[1]) < 3 * sy + 1e-3, (ey, sy)


def test_lever_arm_is_not_observable_on_a_straight_drive():
    script = [
        {"duration_s": 1.0, "v_mps": 0.0, "omega_radps": 0.0},
        {"duration_s": 100.0, "v_mps": 0.2, "omega_radps": 0.0},
    ]
    straight = {"run": {"script": script}}
    (ex, sx), (ey, sy), prior = _estimate(straight, (0.01, -0.008))
    assert min(sx, sy) > 0.9 * prior, (sx, sy)
