"""[estimator.ekf]: the EKF's tuning, its structural options and graphnav's extensions.

Sensor noise figures are not here: they are [estimator.noise] (graphnav/config/noise.py,
by default derived from [sensors.*] and [vision]), which the smoother reads too, the
gyro-bias random walk included. The white-noise intensities q_omega, q_v ((15a),
erratum 6) and q_depth (19) are filter tuning, so they live here.
Each field's meaning as the filter takes it: ``ekf_reference.params`` (the paper's
part) and ``graphnav.estimators.ekf_extensions`` (history, stamp offsets, gates).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from graphnav.config.fieldmeta import meta

__all__ = ["EkfParams"]


@dataclass(frozen=True)
class EkfParams:
    """[estimator.ekf]; the mapping to the filter is by field name (graphnav.estimators.ekf)."""

    paper_literal_F: bool = field(  # noqa: N815 (the paper's symbol F)
        default=False,
        metadata=meta("dimensionless", "use the paper's F of (15a) literally (erratum 5)"),
    )
    # White-noise (random walk) intensities q per channel, Q discretisation (erratum 6).
    q_omega: float = field(
        default=0.5,
        metadata=meta(
            "rad^2/s^3",
            "white-noise intensity of the yaw-rate random walk (15a, erratum 6)",
            gt=0.0,
        ),
    )
    q_v: float = field(
        default=0.05,
        metadata=meta(
            "m^2/s^3", "white-noise intensity of the speed random walk (15a, erratum 6)", gt=0.0
        ),
    )
    q_depth: float = field(
        default=1e-6,
        metadata=meta("m^2/s", "white-noise intensity of the d* random walk (19)", ge=0.0),
    )
    depth_converged_std_m: float = field(
        default=0.05,
        metadata=meta("m", "d* counts as converged once its std falls below this", gt=0.0),
    )
    depth_filter: bool = field(
        default=False,
        metadata=meta(
            "dimensionless", "estimate d* with the separate 1-D depth KF instead of the 7th state"
        ),
    )  # the separate 1-D depth KF instead of the 7th state
    sigma_depth_meas_m: float = field(
        default=0.2,
        metadata=meta("m", "constant std r_d of the depth measurement (20)", gt=0.0),
    )
    # Initial 1-sigma of the state (world frame = initial pose, so the pose is ~known).
    initial_pose_std_m: float = field(
        default=1e-3, metadata=meta("m", "initial 1-sigma of x and y", gt=0.0)
    )
    initial_theta_std_rad: float = field(
        default=1e-3, metadata=meta("rad", "initial 1-sigma of the heading", gt=0.0)
    )
    # (unless [estimator.noise.gyro] bias_prior_std_radps is set)
    initial_bias_std_radps: float = field(
        default=0.03,
        metadata=meta(
            "rad/s",
            "initial 1-sigma of the gyro bias (unless noise.gyro.bias_prior_std_radps)",
            gt=0.0,
        ),
    )
    initial_velocity_std: float = field(
        default=0.1, metadata=meta("m/s, rad/s", "initial 1-sigma of v and omega", gt=0.0)
    )
    # The twist (v, omega) starts at the first sample that measures it, not at the prior
    # 0 +- initial_velocity_std: a log may start in motion, and with omega measured by
    # the gyro only, a false omega prior splits the first gyro rate into the bias
    # (docs/design/estimators.md "The start-up twist"). False: the paper's start at rest.
    twist_from_first_sample: bool = field(
        default=False,
        metadata=meta(
            "dimensionless",
            "start (v, omega) at the first sample measuring it; false = at rest (paper)",
        ),
    )
    # Section IV-B: sigma_x_d, sigma_y_d x this factor until d* converged (erratum 10).
    depth_unconverged_inflation: float = field(
        default=10.0,
        metadata=meta(
            "dimensionless",
            "factor on sigma_x_d, sigma_y_d until d* converged (Section IV-B, erratum 10)",
            ge=1.0,
        ),
    )
    # Also inflate the v_c row (v_c = v_over_d * d_hat has the same scale problem).
    depth_inflate_v_c: bool = field(
        default=True, metadata=meta("dimensionless", "also inflate the v_c row until d* converged")
    )
    # (20) is used only when |T_d| >= this (T_d = 0 guard, erratum 10) [units of d*].
    depth_min_baseline_over_d: float = field(
        default=0.05,
        metadata=meta("d*", "(20) used only when |T_d| is at least this (erratum 10)", gt=0.0),
    )
    # The vision rows carry d/d(d*) (a deviation, erratum 5); false = the paper's H.
    # Why it is the default: docs/design/estimators.md "The coupled depth Jacobian".
    depth_coupled_jacobian: bool = field(
        default=True,
        metadata=meta(
            "dimensionless", "vision rows carry d/d(d*) (erratum 5); false = the paper's H"
        ),
    )
    # smoothed(): filtered estimate after every sample ("all"), vision samples only, none.
    # (Not the history of late samples: that is history_length_s.)
    history: Literal["all", "vision", "none"] = field(
        default="vision",
        metadata=meta(
            "dimensionless",
            "what smoothed() keeps: estimates after every sample, vision samples, none",
        ),
    )
    # History mode (robot_localization's history_length): the span of stamps [s] whose
    # samples and states are kept so that a late sample rewinds to its stamp; 0 = the
    # paper's filter (a late vision sample applied as current). Give it at least
    # [estimator] out_of_order_horizon_s. At most 5 s: the filter's pose buffer
    # (anchor look-ups) must outlast it for a rewind to be exact.
    history_length_s: float = field(
        default=0.0,
        metadata=meta(
            "s",
            "span of kept states so that a late sample rewinds to its stamp; 0 = off",
            ge=0.0,
            le=5.0,
        ),
    )
    # Place samples at their capture time, stamp - the CALIBRATED time offset of their
    # stream ([calibration] *_time_offset_s of the calibrated copy). Needs
    # history_length_s > 0.
    correct_time_offsets: bool = field(
        default=False,
        metadata=meta(
            "dimensionless", "place samples at stamp - their stream's calibrated time offset"
        ),
    )
    # Mahalanobis gates per sensor group (robot_localization's *_rejection_threshold):
    # a group whose innovation distance sqrt(y' S^-1 y) exceeds this [sigma] is not
    # applied; 0 = off. Good samples pass with probability chi2.cdf(k^2, m), m = 1
    # (gyro), 2 (encoder, vision velocity), 3 (vision pose): docs/design/estimators.md.
    gyro_rejection_threshold: float = field(
        default=0.0, metadata=meta("sigma", "Mahalanobis gate on gyro innovations; 0 = off", ge=0.0)
    )
    encoder_rejection_threshold: float = field(
        default=0.0,
        metadata=meta("sigma", "Mahalanobis gate on encoder innovations; 0 = off", ge=0.0),
    )
    vision_velocity_rejection_threshold: float = field(
        default=0.0,
        metadata=meta("sigma", "Mahalanobis gate on vision-velocity innovations; 0 = off", ge=0.0),
    )
    vision_pose_rejection_threshold: float = field(
        default=0.0,
        metadata=meta("sigma", "Mahalanobis gate on vision-pose innovations; 0 = off", ge=0.0),
    )

    def __post_init__(self) -> None:
        if self.correct_time_offsets and self.history_length_s == 0.0:
            raise ValueError(
                "correct_time_offsets: needs history_length_s > 0 (the corrected stamps of "
                "the streams interleave out of order; only the history mode places them)"
            )
