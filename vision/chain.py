"""Camera-frame homography pose -> robot-frame relative pose, and chaining (17).

Conventions (docs/design/conventions.md "Frames"; docs/design/paper_errata.md "Chaining
[E9]"): the discrete homography gives ``m = R m* + T`` (anchor camera frame -> current
camera frame), so the current camera sits at ``p = -R^T T`` with orientation ``R^T`` in
the anchor camera frame.

:func:`relative_robot_pose` and :func:`robot_velocity_from_camera` assume the camera
centre on the robot's rotation centre, as the paper's (17) does. The real mount enters
through its yaw about the optical axis (``R_robot_camera`` = :func:`robot_camera_rotation`)
and its lever arm ``l`` (camera centre in the robot frame), corrected afterwards by
:func:`lever_arm_pose_correction` (translation + (I - R(theta)) l) and
:func:`lever_arm_velocity_correction` (v_robot = v_cam - omega x l), both in units of
d* (docs/design/vision.md "Chaining and the camera mount").
"""

from __future__ import annotations

import math

import numpy as np

from graphnav.core.measurements import wrap_angle

__all__ = [
    "R_ROBOT_CAMERA",
    "Pose2",
    "robot_camera_rotation",
    "lever_arm_pose_correction",
    "lever_arm_velocity_correction",
    "relative_robot_pose",
    "chain_pose",
    "robot_velocity_from_camera",
]

R_ROBOT_CAMERA = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])

Pose2 = tuple[float, float, float]  # (x_over_d, y_over_d, theta_rad)


def robot_camera_rotation(mount_yaw_rad: float = 0.0) -> np.ndarray:
    """R_robot_camera of a camera turned by ``mount_yaw_rad`` about its optical axis
    (= robot z; positive CCW about +z): Rz(yaw) R_ROBOT_CAMERA (docs/design/conventions.md
    "Frames" at yaw 0)."""
    if mount_yaw_rad == 0.0:
        return R_ROBOT_CAMERA.copy()
    c, s = math.cos(mount_yaw_rad), math.sin(mount_yaw_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ R_ROBOT_CAMERA


def lever_arm_pose_correction(rel: Pose2, lever_arm_over_d: tuple[float, float]) -> Pose2:
    """The anchor-relative ROBOT pose from the camera-centred one of
    :func:`relative_robot_pose` (camera centre at ``l`` = lever_arm_over_d * d* in the
    robot frame): p_robot = p_cam + (I - R(theta)) l, theta unchanged (units of d*)."""
    x, y, th = rel
    lx, ly = lever_arm_over_d
    c, s = math.cos(th), math.sin(th)
    return x + lx - (c * lx - s * ly), y + ly - (s * lx + c * ly), th


def lever_arm_velocity_correction(
    vel: tuple[float, float, float], lever_arm_over_d: tuple[float, float]
) -> tuple[float, float, float]:
    """(omega, v_x/d*, v_y/d*) of the robot from those of the camera centre (robot axes):
    v_robot = v_cam - omega e_z x l, with e_z x l = (-l_y, l_x) (rigid body)."""
    om, vx, vy = vel
    lx, ly = lever_arm_over_d
    return om, vx + om * ly, vy - om * lx


def relative_robot_pose(
    R: np.ndarray, t_over_d: np.ndarray, R_robot_camera: np.ndarray = R_ROBOT_CAMERA
) -> Pose2:
    """Pose of the robot now in the robot frame at the anchor, translation / d*.

    Camera: R_anchorcam_cam = R^T, p_anchorcam / d* = -R^T T / d*. Robot (same centre):
    R_anchor_robot = Rrc R^T Rrc^T, p / d* = Rrc (-R^T T / d*); yaw from the rotation.
    """
    Rrc = np.asarray(R_robot_camera, dtype=float)
    R_ar = Rrc @ R.T @ Rrc.T
    p = Rrc @ (-R.T @ np.asarray(t_over_d, dtype=float))
    return float(p[0]), float(p[1]), float(math.atan2(R_ar[1, 0], R_ar[0, 0]))


def chain_pose(anchor_world: Pose2, rel: Pose2) -> Pose2:
    """World pose from the anchor's world pose and the anchor-relative pose (17).

    Planar form of (17a) R_k = R_j (R^k_j)^T and (17b) T_k = -R_j (R^k_j)^T T^k_j + T_j
    after the camera -> robot rotation: the relative pose (x, y, theta) is the robot
    pose in the anchor frame, i.e. (R^k_j)^T and -(R^k_j)^T T^k_j conjugated by Rrc,
    and the composition is the SE(2) product anchor * rel.
    """
    ax, ay, ath = anchor_world
    rx, ry, rth = rel
    c, s = math.cos(ath), math.sin(ath)
    return ax + c * rx - s * ry, ay + s * rx + c * ry, wrap_angle(ath + rth)  # (17b), (17a)


def robot_velocity_from_camera(
    omega_cam: np.ndarray, v_over_d_cam: np.ndarray, R_robot_camera: np.ndarray = R_ROBOT_CAMERA
) -> tuple[float, float, float]:
    """(omega_z, v_x / d*, v_y / d*) of the robot from the continuous-homography output.

    The continuous homography gives the apparent scene motion w = -Omega, vt = -V/d
    (camera frame); the robot's rates are Rrc (-w) and Rrc (-vt). The robot's yaw rate
    is the z component (camera z = robot z).
    """
    Rrc = np.asarray(R_robot_camera, dtype=float)
    Om = Rrc @ (-np.asarray(omega_cam, dtype=float))
    V = Rrc @ (-np.asarray(v_over_d_cam, dtype=float))
    return float(Om[2]), float(V[0]), float(V[1])
