"""The smoother's absolute-yaw factor and zero-velocity prior (graphnav's; not in the
paper). Variables as in :mod:`graphnav.estimators.smoother.factors` (x_k Pose2, v_k
twist [v_x, v_y, omega]).

Yaw factor: an absolute heading z measured at t_s <= t_k, before keyframe k, ties
x_k and v_k through the constant-twist (WNOA mean) extrapolation back to t_s:

    e = wrap(theta_k - omega_k (t_k - t_s) - z)                    (1,)

Linear in the local coordinates of x_k (a right perturbation moves theta by dtheta)
and in v_k, so it is a ``LinearContainerFactor`` like the odometry factors: exact at
any linearisation point, the wrap within (-pi, pi] as Pose2's local coordinates wrap.
Zero-velocity prior: v_k = 0 with stds (v, v, omega), during standstill (zupt.py).
Why the sample goes to the next keyframe: docs/design/absolute_heading.md.
"""

from __future__ import annotations

import gtsam
import numpy as np

from graphnav.core.measurements import wrap_angle
from graphnav.estimators.smoother.factors import cached_model

__all__ = ["yaw_factor", "yaw_residual", "zero_velocity_prior"]


def yaw_residual(
    theta_k_rad: float, omega_k_radps: float, dt_s: float, z_rad: float
) -> tuple[float, np.ndarray, np.ndarray]:
    """e = wrap(theta_k - omega_k dt - z), dt = t_k - t_s, with its Jacobians with
    respect to x_k's local coordinates (1, 3) and to v_k (1, 3)."""
    e = wrap_angle(theta_k_rad - omega_k_radps * dt_s - z_rad)
    return e, np.array([[0.0, 0.0, 1.0]]), np.array([[0.0, 0.0, -dt_s]])


def yaw_factor(
    key_pose: int, key_velocity: int, z_rad: float, dt_s: float, sigma_rad: float
) -> gtsam.LinearContainerFactor:
    """The absolute-yaw factor (module docstring) of a heading ``z_rad`` measured
    ``dt_s`` before keyframe k, std ``sigma_rad``; linearised at theta_k = z, v_k = 0,
    where e = 0 (exact elsewhere too)."""
    lin = gtsam.Values()
    lin.insert(key_pose, gtsam.Pose2(0.0, 0.0, z_rad))
    lin.insert(key_velocity, np.zeros(3))
    _, j_pose, j_vel = yaw_residual(z_rad, 0.0, dt_s, z_rad)
    model = cached_model((float(sigma_rad),))
    jf = gtsam.JacobianFactor(key_pose, j_pose, key_velocity, j_vel, np.zeros(1), model)
    return gtsam.LinearContainerFactor(jf, lin)


def zero_velocity_prior(key_velocity: int, v_std_mps: float, omega_std_radps: float):
    """The zero-velocity update's prior v_k = [0, 0, 0] (robot frame), stds
    (v, v, omega): a GTSAM ``PriorFactorVector``."""
    model = cached_model((float(v_std_mps), float(v_std_mps), float(omega_std_radps)))
    return gtsam.PriorFactorVector(key_velocity, np.zeros(3), model)
