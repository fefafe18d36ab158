"""[estimator.orientation] and [estimator.zupt]: absolute heading and zero-velocity
updates, both off by default (the simulated lab has neither).

What the back-ends do with them: graphnav/estimators/absolute_yaw.py,
graphnav/estimators/zupt.py; why: docs/design/absolute_heading.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from graphnav.config.fieldmeta import meta

__all__ = ["OrientationParams", "ZuptParams"]

# robot_localization floors every measurement variance at 1e-9 ("no measurement can be
# completely without error", src/ekf.cpp of cra-ros-pkg/robot_localization).
_RL_VARIANCE_FLOOR = 1e-9
# Earth's rotation rate (WGS 84, 7.292115e-5 rad/s): the largest yaw rate a standing
# robot's gyro truly senses; a zero-velocity update takes it as zero.
_EARTH_RATE_RADPS = 7.292115e-5


@dataclass(frozen=True)
class OrientationParams:
    """[estimator.orientation]: fuse OrientationSample's absolute yaw (an IMU's fused
    orientation, a compass, a motion-capture yaw)."""

    enabled: bool = field(
        default=False,
        metadata=meta("dimensionless", "fuse the absolute yaw of orientation samples"),
    )
    # The yaw variance used is max(the sample's yaw_var_rad2, floor^2); a sample without
    # one (NaN) gets floor^2. Default: robot_localization's floor, sqrt(1e-9) rad. Give
    # a real figure for a source whose messages carry no covariance.
    yaw_std_floor_rad: float = field(
        default=math.sqrt(_RL_VARIANCE_FLOOR),
        metadata=meta(
            "rad", "floor of the yaw std; a sample without a variance gets this", gt=0.0, le=math.pi
        ),
    )
    # false: the world frame stays the robot's start pose and the first absolute yaw
    # only sets the offset of the yaw source's reference (absolute yaw bounds heading
    # drift, not the start heading). true: the estimates are reported in the yaw
    # source's frame, rotated about the start position by that offset, as
    # robot_localization's odometry frame starts at the first IMU orientation.
    start_at_first_yaw: bool = field(
        default=False,
        metadata=meta(
            "dimensionless",
            "report estimates in the yaw source's frame; false = the start pose's frame",
        ),
    )
    # The planar model's v is the horizontal speed: each encoder speed is multiplied by
    # cos(pitch) of the newest orientation sample (a slope shortens the ground track;
    # robot_localization's 3D filter turns the body velocity by the full orientation).
    project_speed_by_pitch: bool = field(
        default=True,
        metadata=meta(
            "dimensionless",
            "multiply encoder speeds by cos(pitch) of the newest orientation sample",
        ),
    )
    # Mahalanobis gate on the yaw innovation [sigma] (robot_localization's
    # pose_rejection_threshold); 0 = off.
    yaw_rejection_threshold: float = field(
        default=0.0,
        metadata=meta("sigma", "Mahalanobis gate on the yaw innovation; 0 = off", ge=0.0),
    )


@dataclass(frozen=True)
class ZuptParams:
    """[estimator.zupt]: zero-velocity updates while the encoders report standstill."""

    enabled: bool = field(
        default=False,
        metadata=meta(
            "dimensionless", "zero-velocity updates while the encoders report standstill"
        ),
    )
    # Standstill: every encoder sample since standstill_s ago has |v| < v_threshold_mps
    # and |omega| < omega_threshold_radps. Thresholds: Autoware's gyro_odometer standstill
    # test (0.01 m/s, 0.01 rad/s). 0.5 s: a reversal crosses zero inside them for
    # 2 * 0.01 / a, 0.02 s at 1 m/s^2, so no zero crossing passes for a standstill.
    standstill_s: float = field(
        default=0.5,
        metadata=meta(
            "s", "standstill: every encoder sample over this span is below both thresholds", ge=0.0
        ),
    )
    v_threshold_mps: float = field(
        default=0.01, metadata=meta("m/s", "standstill threshold on |v|", gt=0.0)
    )
    omega_threshold_radps: float = field(
        default=0.01, metadata=meta("rad/s", "standstill threshold on |omega|", gt=0.0)
    )
    # Stds of the zero-velocity observation: v from Kimera-VIO's zero-velocity prior
    # (zeroVelocitySigma 1e-3 m/s, its GTSAM back-end at standstill); omega: Earth's
    # rotation rate, what "zero" leaves out.
    v_std_mps: float = field(
        default=1e-3, metadata=meta("m/s", "std of the zero-velocity observation of v", gt=0.0)
    )
    omega_std_radps: float = field(
        default=_EARTH_RATE_RADPS,
        metadata=meta(
            "rad/s", "std of the zero-velocity observation of omega (Earth's rate)", gt=0.0
        ),
    )
