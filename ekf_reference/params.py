"""The figures and options the paper's EKF is given (Section IV).

Neither type has defaults for what the configuration sets: the one home of those is
``[sensors.*]``, ``[vision]``, ``[estimator.depth]`` and ``[estimator.ekf]``, mapped by
field name in ``graphnav.estimators.ekf``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

__all__ = ["EkfNoise", "EkfOptions"]


@dataclass(frozen=True)
class EkfNoise:
    """Noise figures: standard deviations, except the q_* (white-noise intensities).

    Encoder (16): std = delta * dt * (|omega_w| + |v_w|) + floor (erratum 7).
    Gyro: per-sample std [rad/s]. Vision: theta_d [rad], x_d/y_d [units of d*],
    omega_c [rad/s], v_c [(m/s)/d*]. Process (15a), erratum 6: q_omega [rad^2/s^3],
    q_v [m^2/s^3], q_bias [rad^2/s^3], q_depth (19) [m^2/s]. Depth measurement (20) [m].
    """

    delta_v: float
    delta_omega: float
    v_std_floor_mps: float
    omega_std_floor_radps: float
    gyro_std_radps: float
    sigma_theta_d_rad: float
    sigma_xy_d_over_d: float
    sigma_omega_c_radps: float
    sigma_v_c_over_d_per_s: float
    q_omega: float
    q_v: float
    q_bias: float
    q_depth: float
    sigma_depth_meas_m: float


@dataclass(frozen=True)
class EkfOptions:
    """Structural options of the filter.

    ``paper_literal_F``: the paper's F of (15a) (erratum 5). ``estimate_depth``: d* is
    estimated, as the 7th state (19)/(20), or by the separate 1-D filter when
    ``depth_filter``. ``d_star_m``: the known depth, or the initial guess when
    estimated, with prior std ``d_star_std_m`` [m]. Until the depth std falls below
    ``depth_converged_std_m`` (latched) sigma_x_d, sigma_y_d (and sigma_v_c when
    ``depth_inflate_v_c``) are multiplied by ``depth_unconverged_inflation``; (20) is
    used when |T_d| >= ``depth_min_baseline_over_d`` (erratum 10).
    ``depth_coupled_jacobian``: the vision rows carry d/d(d*) (erratum 5, a deviation;
    false = the paper's H). ``history``: what ``smoothed()`` returns (after every
    sample, after vision samples, none). Initial stds: pose [m], theta [rad], bias
    [rad/s], velocities [m/s, rad/s]. ``t0_s``: the filter's start time;
    ``initial_state``: the initial mean (6 or 7 values in (15a) order), None = at rest
    at the world origin (the initial robot pose) with zero bias and d* = ``d_star_m``.
    """

    paper_literal_F: bool  # noqa: N815 (the paper's symbol F)
    estimate_depth: bool
    depth_filter: bool
    d_star_m: float
    d_star_std_m: float
    depth_converged_std_m: float
    depth_unconverged_inflation: float
    depth_inflate_v_c: bool
    depth_min_baseline_over_d: float
    depth_coupled_jacobian: bool
    history: Literal["all", "vision", "none"]
    initial_pose_std_m: float
    initial_theta_std_rad: float
    initial_bias_std_radps: float
    initial_velocity_std: float
    t0_s: float = 0.0
    initial_state: tuple[float, ...] | None = None
