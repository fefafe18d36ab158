"""A consistency gate on vision poses at the estimator input ("a wrong homography every
10th frame"), the same for every back-end.

A vision sample's world pose z = (world_x_over_d * d*, world_y_over_d * d*,
world_theta) is compared with the estimator's current estimate (predicted to the
sample's time) by the normalised innovation squared

    NIS = e' (P_pose + R)^-1 e,   e = z - (x, y, theta) (theta wrapped),
    R = diag((sigma_xy_d_over_d d*)^2, (sigma_xy_d_over_d d*)^2, sigma_theta_d_rad^2),

the figures of [vision] that both back-ends use for the pose rows (the EKF's
x_d, y_d, theta_d rows (15b); the smoother's discrete-homography factor). A sample with
NIS > ``vision_chi2`` has its pose marked invalid (reason "gated: ..."); its velocity
(the continuous homography, an independent fit) is kept. Not in the paper: the paper's
EKF takes every pose (a deviation, off by default).

Re-localisation: after ``reaccept_after`` gated poses IN A ROW the poses agree with each
other and not with the estimate, so the estimate is what is wrong (a kidnap, a long
dead-reckoning stretch); the gate then lets every pose through until one passes the
test again (the estimate has converged to them). A filter jumps in one update; a
smoother with a robust kernel (Huber) moves ~1.3 sigma per factor and needs a run of
accepted poses, which is why the gate stays open rather than passing a single pose.
An estimate without a finite covariance (deadreckoning, a smoother before its first
marginal) is not gated.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from graphnav.core.measurements import StateEstimate, VisionSample

__all__ = ["VisionGate"]


class VisionGate:
    """Stateful gate; see the module docstring."""

    def __init__(
        self, chi2: float, reaccept_after: int, sigma_xy_over_d: float, sigma_theta_rad: float
    ) -> None:
        self.chi2 = chi2
        self.reaccept_after = reaccept_after
        self._sxy = sigma_xy_over_d
        self._sth = sigma_theta_rad
        self.in_a_row = 0
        self.gated = 0
        self.relocalising = False

    @property
    def enabled(self) -> bool:
        return self.chi2 > 0

    def nis(self, vs: VisionSample, est: StateEstimate) -> float:
        """Normalised innovation squared of the pose of ``vs`` against ``est`` (NaN if
        the estimate has no finite covariance)."""
        P = np.asarray(est.P_pose, dtype=float)
        d = est.d_star_m
        if not (np.all(np.isfinite(P)) and math.isfinite(d) and d > 0):
            return math.nan
        e = np.array(
            [
                vs.world_x_over_d * d - est.x_m,
                vs.world_y_over_d * d - est.y_m,
                math.remainder(vs.world_theta_rad - est.theta_rad, 2.0 * math.pi),
            ]
        )
        S = P + np.diag([(self._sxy * d) ** 2, (self._sxy * d) ** 2, self._sth**2])
        try:
            return float(e @ np.linalg.solve(S, e))
        except np.linalg.LinAlgError:
            return math.nan

    def apply(self, vs: VisionSample, est: StateEstimate) -> VisionSample:
        """``vs``, or ``vs`` with its pose invalidated when it fails the gate."""
        if not self.enabled or not vs.pose_valid:
            return vs
        pose = (vs.world_x_over_d, vs.world_y_over_d, vs.world_theta_rad)
        if not all(math.isfinite(v) for v in pose):
            return vs  # not the gate's business: the estimator rejects it (SampleError)
        nis = self.nis(vs, est)
        if not math.isfinite(nis) or nis <= self.chi2:
            self.in_a_row = 0
            self.relocalising = False
            return vs
        if self.relocalising or self.in_a_row >= self.reaccept_after > 0:
            # consistent poses the estimate disagrees with: re-localise on them
            self.in_a_row = 0
            self.relocalising = True
            return vs
        self.in_a_row += 1
        self.gated += 1
        return dataclasses.replace(
            vs, pose_valid=False, reason=f"gated: pose NIS {nis:.3g} > {self.chi2:g}"
        )
