"""Adapter: graphnav Config -> the paper's EKF (``ekf_reference``).

The shared noise figures come from the sections that the simulator and the smoother
also read (issue 4 item 7); only structural constants come from [estimator.ekf]:

* [sensors.encoder] delta_v, delta_omega, v_std_floor_mps, omega_std_floor_radps (16).
* [sensors.gyro] per-sample std = noise_density * sqrt(rate_hz); bias random-walk
  intensity q_bias = bias_rw_density**2 (unless ekf.bias_q_from_gyro = false).
* [vision] sigma_theta_d_rad, sigma_xy_d_over_d, sigma_omega_c_radps, sigma_v_c_over_d_per_s.
* [estimator.depth] estimate / initial_m / initial_std_m; known depth = the CALIBRATED
  d* (graphnav.sim.calibration: what the robot was told, not the truth).
* [estimator] out_of_order_horizon_s and [estimator.ekf] history_length_s,
  *_rejection_threshold (0 = off -> inf), correct_time_offsets (the calibrated copy's
  stamp offsets): late samples and gating (issue 13).
"""

from __future__ import annotations

import math

from ekf_reference.ekf import Ekf, EkfNoise, EkfOptions
from graphnav.config import Config
from graphnav.core.measurements import Estimator
from graphnav.sim.calibration import Calibration, calibrated_copy, vision_time_offset_s


def ekf_noise_from_config(cfg: Config) -> EkfNoise:
    """The EKF's noise dataclass from the shared config sections."""
    enc, gyro, vis, ekf = cfg.sensors.encoder, cfg.sensors.gyro, cfg.vision, cfg.estimator.ekf
    q_bias = gyro.bias_rw_density_radps_sqrts**2 if ekf.bias_q_from_gyro else ekf.q_bias
    # A zero-noise gyro config would make R singular; keep a tiny floor.
    gyro_std = max(gyro.noise_density_radps_sqrthz * math.sqrt(gyro.rate_hz), 1e-6)
    return EkfNoise(
        delta_v=enc.delta_v,
        delta_omega=enc.delta_omega,
        v_std_floor_mps=enc.v_std_floor_mps,
        omega_std_floor_radps=enc.omega_std_floor_radps,
        gyro_std_radps=gyro_std,
        sigma_theta_d_rad=vis.sigma_theta_d_rad,
        sigma_xy_d_over_d=vis.sigma_xy_d_over_d,
        sigma_omega_c_radps=vis.sigma_omega_c_radps,
        sigma_v_c_over_d_per_s=vis.sigma_v_c_over_d_per_s,
        q_omega=ekf.q_omega,
        q_v=ekf.q_v,
        q_bias=max(q_bias, 1e-15),
        q_depth=ekf.q_depth,
        sigma_depth_meas_m=ekf.sigma_depth_meas_m,
    )


def ekf_options_from_config(cfg: Config, calibration: Calibration | None = None) -> EkfOptions:
    """The EKF's structural options from [estimator.ekf] and [estimator.depth]; the
    known d* from ``calibration`` (default: ``calibrated_copy(cfg)``)."""
    ekf, dep = cfg.estimator.ekf, cfg.estimator.depth
    calib = calibrated_copy(cfg) if calibration is None else calibration
    return EkfOptions(
        paper_literal_F=ekf.paper_literal_F,
        estimate_depth=dep.estimate,
        depth_filter=ekf.depth_filter,
        d_star_m=dep.initial_m if dep.estimate else calib.d_star_m,
        d_star_std_m=dep.initial_std_m,
        depth_converged_std_m=ekf.depth_converged_std_m,
        depth_unconverged_inflation=ekf.depth_unconverged_inflation,
        depth_inflate_v_c=ekf.depth_inflate_v_c,
        depth_min_baseline_over_d=ekf.depth_min_baseline_over_d,
        depth_coupled_jacobian=ekf.depth_coupled_jacobian,
        history=ekf.history,
        initial_pose_std_m=ekf.initial_pose_std_m,
        initial_theta_std_rad=ekf.initial_theta_std_rad,
        initial_bias_std_radps=ekf.initial_bias_std_radps,
        initial_velocity_std=ekf.initial_velocity_std,
        history_length_s=ekf.history_length_s,
        time_offsets_s=(
            (
                calib.gyro_time_offset_s,
                calib.encoder_time_offset_s,
                vision_time_offset_s(cfg, calib),
            )
            if ekf.correct_time_offsets
            else (0.0, 0.0, 0.0)
        ),
        out_of_order_horizon_s=cfg.estimator.out_of_order_horizon_s,
        gyro_rejection_threshold=_threshold(ekf.gyro_rejection_threshold),
        encoder_rejection_threshold=_threshold(ekf.encoder_rejection_threshold),
        vision_velocity_rejection_threshold=_threshold(ekf.vision_velocity_rejection_threshold),
        vision_pose_rejection_threshold=_threshold(ekf.vision_pose_rejection_threshold),
    )


def _threshold(k_sigma: float) -> float:
    """A config gate threshold: 0 (off) -> inf, robot_localization's "off"."""
    return k_sigma if k_sigma > 0.0 else math.inf


def build_ekf(cfg: Config, calibration: Calibration | None = None) -> Estimator:
    """Build the paper's EKF from a Config and the calibrated copy (an
    :class:`ekf_reference.Ekf`)."""
    return Ekf(ekf_noise_from_config(cfg), ekf_options_from_config(cfg, calibration))
