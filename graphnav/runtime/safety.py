"""Safe stop: when the estimator is lost, the robot stops.

"Lost" (``[estimator.lost]``, every test off by default except the NaN guard):

* ``non-finite estimate``: any of x, y, theta, v, omega of the estimate is NaN or inf
  (always on: no controller ever drives on a NaN);
* ``position std``: sqrt of the largest eigenvalue of the (x, y) covariance exceeds
  ``max_position_std_m`` (0 = off);
* ``rejections``: ``max_consecutive_rejections`` samples in a row were rejected by the
  estimator or at the closed loop's stamp check (0 = off).

The stop latches: once fired, the command is (0, 0) for the rest of the run (a robot
that lost its position waits for an operator; resuming on the first good estimate
would drive on a belief that has just been shown unreliable). The closed loop records
``safe_stop: {t_s, reason}`` in metrics.json and an event in the recording.
"""

from __future__ import annotations

import math

import numpy as np

from graphnav.config.runtime import LostParams
from graphnav.core.measurements import ControlCommand, StateEstimate

__all__ = ["SafeStop", "estimate_is_finite", "position_std_m"]


def estimate_is_finite(est: StateEstimate) -> bool:
    """True when the fields a controller uses are finite."""
    finite = math.isfinite
    return (
        finite(est.x_m)
        and finite(est.y_m)
        and finite(est.theta_rad)
        and finite(est.v_mps)
        and finite(est.omega_radps)
    )


def position_std_m(est: StateEstimate) -> float:
    """sqrt of the largest eigenvalue of the (x, y) block of ``P_pose`` (NaN if unknown)."""
    P = np.asarray(est.P_pose, dtype=float)[:2, :2]
    if not np.all(np.isfinite(P)):
        return math.nan
    return float(math.sqrt(max(float(np.linalg.eigvalsh(0.5 * (P + P.T))[-1]), 0.0)))


class SafeStop:
    """Watches the estimates and the rejections of one run; latches a stop reason."""

    def __init__(self, params: LostParams) -> None:
        self.params = params
        self.consecutive_rejections = 0
        self.stopped_at_s: float | None = None
        self.reason: str = ""

    def sample_outcome(self, accepted: bool) -> None:
        """Count one fed sample (accepted or rejected)."""
        self.consecutive_rejections = 0 if accepted else self.consecutive_rejections + 1

    def lost_reason(self, est: StateEstimate) -> str:
        """Why the estimator is lost now ("" when it is not)."""
        if not estimate_is_finite(est):
            return "non-finite estimate"
        p = self.params
        if p.max_position_std_m > 0:
            std = position_std_m(est)
            if not math.isfinite(std) or std > p.max_position_std_m:
                return f"position std {std:.3g} m > {p.max_position_std_m:g} m"
        if 0 < p.max_consecutive_rejections <= self.consecutive_rejections:
            return f"{self.consecutive_rejections} consecutive rejected samples"
        return ""

    @property
    def stopped(self) -> bool:
        return self.stopped_at_s is not None

    def check(self, t_s: float, est: StateEstimate) -> bool:
        """Latch the stop if lost now; True when the robot must stand still."""
        if not self.stopped:
            reason = self.lost_reason(est)
            if reason:
                self.stopped_at_s, self.reason = t_s, reason
        return self.stopped

    def stop_command(self, t_s: float, s_m: float = math.nan) -> ControlCommand:
        return ControlCommand(t_s, 0.0, 0.0, s_m)

    def record(self) -> dict | None:
        """``{"t_s", "reason"}`` for metrics.json, or None when it never fired."""
        if self.stopped_at_s is None:
            return None
        return {"t_s": self.stopped_at_s, "reason": self.reason}
