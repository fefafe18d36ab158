"""[estimator.smoother] config section: structural settings of the smoother only.

Noise figures are NOT here: the smoother reads the same as the EKF ([estimator.noise],
the sensor model, with its gyro bias random walk; [estimator.depth]; the motion
intensities q_v / q_omega of [estimator.ekf], so that both back-ends use one
continuous-time model, erratum 6). What is here is the smoother's own:
window, keyframing, relinearisation, kernels, and the unicycle / prior settings
that have no EKF counterpart.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from graphnav.config.fieldmeta import meta

__all__ = ["CalibrationParams", "SmootherParams"]


@dataclass(frozen=True)
class CalibrationParams:
    """[estimator.smoother.calibration]: online calibration variables.

    Each switch adds one variable to the smoother, with a prior at the CALIBRATED copy
    (graphnav.core.calibration.Calibration) and the [calibration] std of that
    parameter; the variables are re-stamped at every update so the fixed-lag window never
    marginalises them (graphnav/estimators/smoother/calibration.py). All off (default) =
    the smoother without calibration variables, factor for factor.

    A [calibration] std of 0 says "exactly known" to the simulator, but an estimator that
    estimates the parameter needs a finite prior: the ``*_prior_std*`` fields below are
    used then (each with its source).
    """

    # Every stream's stamps moved back by its calibrated offset (camera / encoder / gyro
    # *_time_offset_s of the calibrated copy): the smoother's clock is then the capture
    # clock. Not a variable: the calibrated offsets are used as given.
    stamp_offsets: bool = field(
        default=False,
        metadata=meta(
            "dimensionless",
            "move every stream's stamps back by its calibrated time offset (not a variable)",
        ),
    )
    # Camera time offset t_d [s] (stamp = capture + t_d) as a variable: vision pose
    # factors evaluated at stamp - t_d. Implies stamp_offsets (the keyframe is made at
    # stamp - t_d_cal and t_d is the camera's own offset on the capture clock).
    time_offset: bool = field(
        default=False,
        metadata=meta(
            "dimensionless",
            "estimate the camera time offset t_d as a variable (implies stamp_offsets)",
        ),
    )
    # Prior std when [calibration] camera_time_offset_std_s = 0: 10 ms, a third of the
    # realistic lab's derived 30 ms offset (lab_realistic.toml: "derived, not measured").
    time_offset_prior_std_s: float = field(
        default=0.010,
        metadata=meta(
            "s", "prior std of t_d when calibration.camera_time_offset_std_s = 0", gt=0.0
        ),
    )
    # Gyro scale factor s (reading = s omega + b): estimated as k = s / s_cal beside the
    # bias, because graphnav.estimators.registry.GyroScaleCorrected already divides the readings by
    # the calibrated s_cal (calibration.py says why this and not the raw readings).
    gyro_scale: bool = field(
        default=False,
        metadata=meta("dimensionless", "estimate the gyro scale (as s / s_cal) as a variable"),
    )
    # Prior std of s / s_cal when [calibration] gyro_scale_rel_std = 0 (datasheet
    # sensitivity): InvenSense PS-MPU-6000A Rev. 3.4 Table 6.1, +-3 % taken as 3 sigma.
    gyro_scale_prior_rel_std: float = field(
        default=0.01,
        metadata=meta(
            "dimensionless",
            "prior std of s / s_cal when calibration.gyro_scale_rel_std = 0",
            gt=0.0,
        ),
    )
    # Wheel radii left / right [m] and axle track [m]: the encoder factor becomes a
    # function of them (factors.encoder_calibration_factor).
    wheel_radii: bool = field(
        default=False,
        metadata=meta("dimensionless", "estimate the left and right wheel radii as variables"),
    )
    axle_track: bool = field(
        default=False, metadata=meta("dimensionless", "estimate the axle track as a variable")
    )
    # Prior stds when [calibration] odometry stds are 0 (odometry_from = "nominal" and no
    # UMBmark): radius 0.25 % (default.toml's UMBmark E_d of +-0.25 %), track 1 %
    # (lab_realistic.toml's "1 % is taken as typical" effective-track error).
    wheel_radius_prior_rel_std: float = field(
        default=0.0025,
        metadata=meta(
            "dimensionless",
            "relative prior std of a wheel radius when the [calibration] stds are 0",
            gt=0.0,
        ),
    )
    axle_track_prior_rel_std: float = field(
        default=0.01,
        metadata=meta(
            "dimensionless",
            "relative prior std of the axle track when the [calibration] stds are 0",
            gt=0.0,
        ),
    )

    # Vision scale with d* "known": the depth variable keeps a prior at the calibrated d*
    # with the std that the calibration leaves on the metric scale of vision,
    # sqrt(d_star_std^2 + (d* (fx_rel_std + fy_rel_std) / 2)^2) (a focal-length error acts
    # on x/d* like a depth error), instead of known_depth_std_m, and the vision factors
    # are the (X, D) custom ones. Without it the wheel radii take up the vision's scale
    # error (docs/results/estimators.md "Online calibration").
    vision_scale: bool = field(
        default=False,
        metadata=meta(
            "dimensionless",
            "known d*: depth prior with the std calibration leaves on vision's scale",
        ),
    )
    # Camera yaw about the optical axis (mount yaw) as a variable: every anchor-relative
    # discrete-homography factor predicts its translation rotated by the yaw's error
    # against the calibrated copy (calibration.yaw_pose_factor). Observable on a unicycle
    # (calibration.py says why). Not with time_offset (the offset factors do not carry it;
    # it is then off) nor in the chained-pose fallback.
    camera_yaw: bool = field(
        default=False, metadata=meta("dimensionless", "estimate the camera mount yaw as a variable")
    )
    # Prior std when [calibration] mount_yaw_std_rad = 0: 0.5 deg, the bracket aligned by
    # eye (lab_realistic.toml's mount_yaw_std_rad and its source).
    camera_yaw_prior_std_rad: float = field(
        default=0.0087,
        metadata=meta(
            "rad", "prior std of the mount yaw when calibration.mount_yaw_std_rad = 0", gt=0.0
        ),
    )
    # Camera lever arm (camera centre in the robot frame) as a variable, (x, y) [m]: every
    # anchor-relative discrete-homography factor predicts the translation the front-end
    # reports when its calibrated lever arm is off by the variable
    # (calibration.mount_pose_factor). Observable only through rotation between the
    # anchor and the current frame (calibration.py). Same restrictions as camera_yaw.
    lever_arm: bool = field(
        default=False,
        metadata=meta("dimensionless", "estimate the camera lever arm (x, y) as a variable"),
    )
    # Prior std per axis when [calibration] lever_arm_std_m = 0: 5 mm, a ruler to the
    # lens (lab_realistic.toml's lever_arm_std_m and its source).
    lever_arm_prior_std_m: float = field(
        default=0.005,
        metadata=meta(
            "m", "prior std per axis of the lever arm when calibration.lever_arm_std_m = 0", gt=0.0
        ),
    )

    @property
    def any(self) -> bool:
        return (
            self.time_offset
            or self.gyro_scale
            or self.wheel_radii
            or self.axle_track
            or self.camera_yaw
            or self.lever_arm
        )


@dataclass(frozen=True)
class SmootherParams:
    kind: Literal["incremental", "batch"] = field(
        default="incremental",
        metadata=meta("dimensionless", "GTSAM fixed-lag smoother: incremental (iSAM2) or batch"),
    )
    # How the linearised window is factorised: "qr" (Householder QR of the whitened
    # Jacobian) or "cholesky" (of the information matrix, whose condition number is the
    # Jacobian's squared). Without vision the absolute pose is bounded by nothing and
    # Cholesky meets IndeterminateSystemException after ~30 s; QR does not
    # (docs/design/smoother_conditioning.md; cost: docs/results/smoother_conditioning.md).
    factorization: Literal["qr", "cholesky"] = field(
        default="qr",
        metadata=meta(
            "dimensionless",
            "factorisation of the linearised window: QR of the Jacobian or Cholesky",
        ),
    )
    lag_s: float = field(default=2.0, metadata=meta("s", "fixed-lag window", gt=0.0))
    keyframe_rate_hz: float = field(
        default=30.0,
        metadata=meta("Hz", "keyframe rate when no vision samples arrive", gt=0.0),
    )
    # Keyframe keys are stamped with the end of their marginalisation chunk, so that
    # the fixed-lag smoother marginalises a chunk of keyframes at once every
    # marginalize_every_s (0 = every keyframe). Marginalising touches the oldest
    # (deepest) cliques and re-eliminates the whole window; chunking makes most
    # updates cheap. The window then holds between lag_s and lag_s + chunk.
    marginalize_every_s: float = field(
        default=0.25,
        metadata=meta(
            "s", "keyframes are marginalised in chunks of this span; 0 = every keyframe", ge=0.0
        ),
    )
    # A vision sample closer than this to the newest keyframe is attached to it (its
    # pose moved back with the motion model) instead of making a keyframe: two
    # keyframes ms apart make the motion prior ill-conditioned (see intake.py).
    min_keyframe_interval_s: float = field(
        default=0.01,
        metadata=meta(
            "s", "a vision sample closer than this to the newest keyframe is attached to it", gt=0.0
        ),
    )
    # iSAM2's step: "gauss_newton" (one GN step per update) or "dogleg" (Powell's dogleg,
    # adaptive trust region; costlier per update, docs/results/estimators.md). GN is safe
    # with an estimated depth because the depth variable is 1/d* (factors.py says why).
    optimizer: Literal["gauss_newton", "dogleg"] = field(
        default="gauss_newton",
        metadata=meta("dimensionless", "iSAM2's step: one Gauss-Newton step or Powell's dogleg"),
    )
    relinearize_threshold: float = field(
        default=0.01,
        metadata=meta(
            "dimensionless",
            "iSAM2 relinearisation threshold on a variable's update (tangent space), for "
            "poses and depth; twists and gyro biases are relinearised only where a factor "
            "is nonlinear in them",
            gt=0.0,
        ),
    )
    relinearize_skip: int = field(
        default=1,
        metadata=meta(
            "dimensionless", "iSAM2 checks for relinearisation every this many updates", ge=1
        ),
    )
    robust_kernel: Literal["none", "huber", "cauchy"] = field(
        default="none",
        metadata=meta(
            "dimensionless", "robust kernel on the vision factors: none, Huber or Cauchy"
        ),
    )
    robust_k: float = field(default=1.345, metadata=meta("sigma", "robust kernel width", gt=0.0))
    # Unicycle: the body's lateral velocity is held at zero by a prior on each keyframe
    # velocity, and its white-noise intensity in the motion prior is small.
    lateral_velocity_std_mps: float = field(
        default=1e-3,
        metadata=meta(
            "m/s", "std of the prior holding each keyframe's lateral velocity at zero", gt=0.0
        ),
    )
    q_lateral: float = field(
        default=1e-2,
        metadata=meta(
            "m^2/s^3", "white-noise intensity of the lateral velocity in the motion prior", gt=0.0
        ),
    )
    # Priors on the first keyframe (world frame = initial robot pose).
    initial_pose_std_m: float = field(
        default=1e-4, metadata=meta("m", "prior std of the first keyframe's x and y", gt=0.0)
    )
    initial_pose_std_rad: float = field(
        default=1e-4, metadata=meta("rad", "prior std of the first keyframe's heading", gt=0.0)
    )
    initial_velocity_std_mps: float = field(
        default=1.0, metadata=meta("m/s", "prior std of the first keyframe's v", gt=0.0)
    )
    initial_omega_std_radps: float = field(
        default=1.0, metadata=meta("rad/s", "prior std of the first keyframe's omega", gt=0.0)
    )
    # (unless [estimator.noise.gyro] bias_prior_std_radps is set)
    initial_bias_std_radps: float = field(
        default=0.02,
        metadata=meta(
            "rad/s",
            "prior std of the first gyro bias (unless noise.gyro.bias_prior_std_radps)",
            gt=0.0,
        ),
    )
    # Known depth (estimator.depth.estimate = false): tight prior at the calibrated d*.
    known_depth_std_m: float = field(
        default=1e-4,
        metadata=meta("m", "known d*: std of the tight prior at the calibrated d*", gt=0.0),
    )
    # Known depth: vision factors as GTSAM built-ins with d* fixed (fast; see
    # smoother/factors.py "known depth"); false = the (X, D) custom factors with the
    # tight depth prior (the literal form, slower: docs/results/estimators.md).
    known_depth_builtin_factors: bool = field(
        default=True,
        metadata=meta(
            "dimensionless",
            "known d*: vision factors as GTSAM built-ins, d* fixed; false = (X, D) custom",
        ),
    )
    # Marginal covariance of the newest pose in estimate(): at most once per N keyframes
    # (0 = never, P_pose is NaN; Smoother.newest_covariance() computes it on request).
    # iSAM2 gives it cheaply; the batch smoother needs a full gtsam.Marginals (a
    # window-size cost): raise N or use 0 there (docs/results/estimators.md).
    covariance_every_n_keyframes: int = field(
        default=1,
        metadata=meta(
            "dimensionless",
            "newest pose's covariance at most once per this many keyframes; 0 = never",
            ge=0,
        ),
    )
    # A vision sample older than this no longer counts for the FULL mode flag [s].
    vision_timeout_s: float = field(
        default=0.2,
        metadata=meta(
            "s", "a vision sample older than this no longer counts for the FULL mode flag", gt=0.0
        ),
    )
    # A sample more than this after the previous one [s] restarts the window from the
    # last estimate and its marginal, the next motion factor spanning the gap (its
    # covariance grows by the process noise integrated over the gap); counted in
    # metrics.json gap_restarts. Before, a gap of 10-30 s after start-up made GTSAM
    # report an indeterminate system (fuzzing). 5 s: no stream of a running robot
    # pauses that long (docs/design/smoother_conditioning.md "Gaps"). 0 = never.
    max_gap_s: float = field(
        default=5.0,
        metadata=meta(
            "s", "a gap between samples longer than this restarts the window; 0 = never", ge=0.0
        ),
    )
    # A vision sample older than the newest sample (delivered after its processing
    # time): "insert" = a keyframe at its own (capture) time, between the keyframes
    # around it, or attached to the nearest one when that is closer than
    # min_keyframe_interval_s; "as_current" = applied at the newest time
    # (measurements.as_current, the paper's behaviour; the default, which the Table I
    # baselines and the golden test hold). paper_known_depth_calib.toml selects "insert".
    late_vision: Literal["insert", "as_current"] = field(
        default="as_current",
        metadata=meta(
            "dimensionless",
            "a late vision sample: a keyframe at its own time or applied as current",
        ),
    )
    # Chi-square test at insertion, robot_localization's *_rejection_threshold
    # convention: a vision factor whose whitened residual at the
    # current estimate has a Mahalanobis distance (sqrt of chi^2, not squared) above
    # this is not added, and counted per sensor. Unset (None, the default) = off (the
    # config loader takes finite numbers only, so "inf" cannot be written).
    vision_rejection_threshold: float | None = field(
        default=None,
        metadata=meta(
            "sigma", "Mahalanobis gate on a vision factor at insertion; unset = off", gt=0.0
        ),
    )
    # The same test on each encoder sample, the EKF's encoder_rejection_threshold: the
    # Mahalanobis distance [sigma] of its fused fields against the twist predicted from
    # the newest keyframe (constant twist), S = the twist's marginal + q dt + the
    # sample's noise; a sample above it is not added, counted. None = off.
    encoder_rejection_threshold: float | None = field(
        default=None,
        metadata=meta(
            "sigma",
            "Mahalanobis gate on an encoder sample against the predicted twist; unset = off",
            gt=0.0,
        ),
    )
    # When a frame's continuous-homography twist applies. "frame": at the frame's own
    # (keyframe) time, as the paper's EKF reads it (the current velocity; the default).
    # "midpoint": half a camera frame period (0.5 / [sensors.camera] rate_hz) before
    # the frame, between the keyframes around that time (Smoother._velocity_at): the
    # front-end's twist is the mean over the interval from the previous frame. Read at
    # the frame it is half a frame late, which an estimated camera time offset absorbs
    # (docs/design/estimators.md "Vision velocity time").
    vision_velocity_time: Literal["frame", "midpoint"] = field(
        default="frame",
        metadata=meta(
            "dimensionless",
            "when a frame's twist applies: at the frame or half a frame period before",
        ),
    )
    calibration: CalibrationParams = field(default_factory=CalibrationParams)

    def __post_init__(self) -> None:
        if self.keyframe_rate_hz * self.min_keyframe_interval_s > 1.0:
            raise ValueError("keyframe_rate_hz: must be <= 1 / min_keyframe_interval_s")
        if self.lag_s * self.keyframe_rate_hz < 2.0:
            raise ValueError(
                "lag_s: must hold at least 2 keyframes (lag_s * keyframe_rate_hz >= 2)"
            )
