"""Absolute yaw for both back-ends: the offset of the yaw source's reference, the
measured heading in the world frame and its variance, the EKF's absolute-yaw row, the
Mahalanobis gate, and the frame the estimates are reported in. Pure functions over
immutable state (the EKF saves :class:`YawState` with its own state, so a rewind of
its history mode restores it).

Frames (docs/design/conventions.md "Frames"): the world frame is the robot's start
pose; an :class:`~graphnav.core.measurements.OrientationSample`'s ``yaw_rad`` is the
robot's heading in the yaw source's reference (east for an ENU IMU). The first sample
sets the offset ``yaw - theta_hat`` (theta_hat: the back-end's heading at its time);
later samples measure theta = wrap(yaw - offset). With ``start_at_first_yaw`` the
estimates are reported rotated by the offset about the world origin (the yaw source's
frame, where robot_localization's odometry frame is). Why: docs/design/absolute_heading.md.
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import numpy as np

from ekf_reference.model import TH, Row
from graphnav.config.absolute import OrientationParams
from graphnav.core.measurements import EncoderSample, OrientationSample, StateEstimate, wrap_angle

__all__ = [
    "YAW_START",
    "YawState",
    "gate_passes",
    "measured_theta",
    "output_angle",
    "project_speed",
    "reference_offset",
    "rotate_estimate",
    "yaw_metrics",
    "yaw_row",
    "yaw_variance",
]


class YawState(NamedTuple):
    """What absolute yaw has learnt and counted: the reference offset [rad] (None until
    the first sample), samples used (a row or a factor), and the gate's tested and
    rejected counts."""

    offset_rad: float | None
    used: int
    tested: int
    rejected: int


YAW_START = YawState(None, 0, 0, 0)


def yaw_variance(sample: OrientationSample, floor_std_rad: float) -> float:
    """max(the sample's yaw variance, floor^2) [rad^2]; floor^2 when the sample gives
    none (NaN), as robot_localization floors every measurement variance."""
    floor = floor_std_rad * floor_std_rad
    var = sample.yaw_var_rad2
    return floor if math.isnan(var) else max(var, floor)


def reference_offset(yaw_rad: float, theta_hat_rad: float) -> float:
    """The yaw source's reference relative to the world frame [rad], from one sample
    and the back-end's heading at its time: wrap(yaw - theta_hat)."""
    return wrap_angle(yaw_rad - theta_hat_rad)


def measured_theta(sample: OrientationSample, offset_rad: float) -> float:
    """The heading in the world frame that ``sample`` measures: wrap(yaw - offset)."""
    return wrap_angle(sample.yaw_rad - offset_rad)


def yaw_row(x: np.ndarray, theta_rad: float, var_rad2: float) -> Row:
    """The EKF's absolute-yaw row (graphnav's, not the paper's): h(x) = theta, H = e_theta,
    the residual wrapped to (-pi, pi] (an angle row of (15b))."""
    return Row("theta_abs", theta_rad, float(x[TH]), ((TH, 1.0),), var_rad2, True)


def gate_passes(innovation_rad: float, s_rad2: float, k_sigma: float) -> bool:
    """Mahalanobis gate: |wrap(y)| / sqrt(S) <= k (one row; k = inf passes all)."""
    y = wrap_angle(innovation_rad)
    return y * y <= k_sigma * k_sigma * s_rad2


def project_speed(s: EncoderSample, pitch_rad: float) -> EncoderSample:
    """``s`` with its speed and its variance on the horizontal plane: v cos(pitch), the
    planar model's v (the body's x axis has horizontal length cos(pitch))."""
    c = math.cos(pitch_rad)
    if c == 1.0:
        return s
    return dataclasses.replace(s, v_mps=s.v_mps * c, v_var_m2ps2=s.v_var_m2ps2 * c * c)


def output_angle(params: OrientationParams, state: YawState) -> float:
    """The rotation [rad] from the world frame to the reported one: the offset with
    ``start_at_first_yaw`` once known, else 0."""
    if params.start_at_first_yaw and state.offset_rad is not None:
        return state.offset_rad
    return 0.0


def rotate_estimate(est: StateEstimate, angle_rad: float) -> StateEstimate:
    """``est`` in a frame rotated by ``angle_rad`` about the world origin: p' = R p,
    theta' = theta + angle, P' = J P J^T with J = blockdiag(R, 1). 0 returns ``est``."""
    if angle_rad == 0.0:
        return est
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    J = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return dataclasses.replace(
        est,
        x_m=c * est.x_m - s * est.y_m,
        y_m=s * est.x_m + c * est.y_m,
        theta_rad=wrap_angle(est.theta_rad + angle_rad),
        P_pose=J @ est.P_pose @ J.T,
    )


def yaw_metrics(
    params: OrientationParams, state: YawState, received: int, ignored: int
) -> dict[str, object]:
    """metrics.json's ``absolute_yaw``: enabled, samples received / ignored (fusion off)
    / used, the reference offset [rad] (None: none yet), the frame, and the gate."""
    k = params.yaw_rejection_threshold
    return {
        "enabled": params.enabled,
        "received": received,
        "ignored": ignored,
        "used": state.used,
        "offset_rad": state.offset_rad,
        "start_at_first_yaw": params.start_at_first_yaw,
        "gate": {
            "threshold_sigma": k if k > 0.0 else None,
            "tested": state.tested,
            "rejected": state.rejected,
        },
    }
