"""The camera's mount yaw as a smoother variable: the factor's Jacobians, its value at
zero yaw error, and observability on a unicycle (its std shrinks far below the prior's
and the estimate finds a yaw error injected into the relative poses)."""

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


def _values(rng, psi: float) -> gtsam.Values:
    v = gtsam.Values()
    v.insert(pose_key(0), gtsam.Pose2(*rng.normal(0, 1.0, 3)))
    v.insert(pose_key(1), gtsam.Pose2(*rng.normal(0, 1.0, 3)))
    v.insert(depth_key(), np.array([math.log(1 / 2.22) + rng.normal(0, 0.1)]))
    v.insert(cv.MOUNT_YAW, np.array([psi]))
    return v


@pytest.mark.parametrize("case", range(8))
def test_yaw_pose_factor_jacobians(case):
    rng = np.random.default_rng(400 + case)
    z = tuple(rng.normal(0, 0.3, 3))
    f = cv.yaw_pose_factor(pose_key(0), pose_key(1), depth_key(), cv.MOUNT_YAW, z, UNIT3)
    _check(f, _values(rng, rng.normal(0, 0.3)))


def test_yaw_pose_factor_at_zero_is_the_discrete_homography_and_rotates_otherwise():
    rng = np.random.default_rng(7)
    z = (0.1, -0.05, 0.2)
    values = _values(rng, 0.0)
    f = cv.yaw_pose_factor(pose_key(0), pose_key(1), depth_key(), cv.MOUNT_YAW, z, UNIT3)
    plain = factors.discrete_homography_factor(pose_key(0), pose_key(1), depth_key(), z, UNIT3)
    np.testing.assert_allclose(f.unwhitenedError(values), plain.unwhitenedError(values))
    # at psi the prediction is R(-psi) times the plain one
    pred = plain.unwhitenedError(values)[:2] + np.array(z[:2])
    values.update(cv.MOUNT_YAW, np.array([0.3]))
    c, s = math.cos(0.3), math.sin(0.3)
    want = np.array([[c, s], [-s, c]]) @ pred - np.array(z[:2])
    np.testing.assert_allclose(f.unwhitenedError(values)[:2], want, atol=1e-12)


class YawedCamera(DriftingChainWithRevisits):
    """Vision filter: every relative translation rotated by R(-psi), as the front-end
    reports it when the true mount yaw is psi above the calibrated one; the world chain
    (17) rebuilt from the rotated relative poses (the drifting-chain filter's machinery)."""

    def __init__(self, psi: float) -> None:
        super().__init__(eps=0.0, revisits=False)
        self.c, self.s = math.cos(psi), math.sin(psi)

    def _bias(self, rel):
        return (self.c * rel[0] + self.s * rel[1], -self.s * rel[0] + self.c * rel[1], rel[2])


def test_mount_yaw_is_observable_on_a_unicycle():
    psi = 0.01  # rad, 0.57 deg: the calibrated copy is told 0
    cfg = make_cfg({"estimator.smoother.calibration": {"camera_yaw": True}}, duration_s=14.0)
    sm = run(cfg, vision_filter=YawedCamera(psi)).smoother
    est, std = sm.calibration_estimate()["mount_yaw_rad"]
    prior = cfg.estimator.smoother.calibration.camera_yaw_prior_std_rad
    assert std < 0.2 * prior, (est, std)
    assert abs(est - psi) < 3 * std + 1e-3, (est, std)
