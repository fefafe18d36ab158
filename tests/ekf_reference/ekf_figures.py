"""Figures for tests of the filter on its own (no config): loose noise, paper options.

The filter's types have no defaults (the configuration is the one home of those);
these are test data, chosen loose so that the toy scenarios stay well conditioned.
"""

from __future__ import annotations

import dataclasses

from ekf_reference.params import EkfNoise, EkfOptions

NOISE = EkfNoise(
    delta_v=2.0,
    delta_omega=4.0,
    v_std_floor_mps=0.002,
    omega_std_floor_radps=0.004,
    gyro_std_radps=0.035,
    sigma_theta_d_rad=0.01,
    sigma_xy_d_over_d=0.005,
    sigma_omega_c_radps=0.02,
    sigma_v_c_over_d_per_s=0.006,
    q_omega=0.5,
    q_v=0.05,
    q_bias=4e-8,
    q_depth=1e-6,
    sigma_depth_meas_m=0.2,
)

OPTIONS = EkfOptions(
    paper_literal_F=False,
    estimate_depth=False,
    depth_filter=False,
    d_star_m=2.22,
    d_star_std_m=1.0,
    depth_converged_std_m=0.05,
    depth_unconverged_inflation=10.0,
    depth_inflate_v_c=True,
    depth_min_baseline_over_d=0.05,
    depth_coupled_jacobian=True,
    history="vision",
    initial_pose_std_m=1e-3,
    initial_theta_std_rad=1e-3,
    initial_bias_std_radps=0.03,
    initial_velocity_std=0.1,
)


def options(**kw) -> EkfOptions:
    """:data:`OPTIONS` with ``kw`` replaced."""
    return dataclasses.replace(OPTIONS, **kw)
