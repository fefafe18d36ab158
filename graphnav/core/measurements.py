"""The shared contract: timestamped sensor samples, vision samples, estimates, and the
one validation of a sample at an estimator's boundary (:func:`validate_sample`).

Only numpy and the standard library live here, so that the leaf packages (``vision``,
``control``, ``ekf_reference``) may import these types without pulling in the rest
of ``graphnav``. Conventions (``docs/design/conventions.md``): SI units; times ``t_s``
in seconds since the run start; world frame = the initial robot pose; robot frame
REP-103 (x forward, y left, z up); yaw rate counter-clockwise positive,
``theta_dot = omega`` (1c); angles wrapped to (-pi, pi]. Quantities vision measures
only up to the ceiling depth d* carry ``_over_d`` in their names and are in units of
d* (dimensionless for positions, 1/s for velocities).
"""

from __future__ import annotations

import dataclasses
import enum
import math
import numbers
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

__all__ = [
    "MAX_ABS_TIME_S",
    "MAX_ABS_VALUE",
    "MAX_ODOMETRY_OMEGA_RADPS",
    "MAX_ODOMETRY_V_MPS",
    "MAX_VISION_OMEGA_RADPS",
    "MAX_VISION_V_OVER_D_PER_S",
    "OrientationSample",
    "PositionFixSample",
    "CameraFrame",
    "ControlCommand",
    "EncoderSample",
    "Estimator",
    "EstimatorMode",
    "GroundTruthSample",
    "GyroSample",
    "LateVisionCounter",
    "Sample",
    "SampleError",
    "StateEstimate",
    "VisionSample",
    "as_current",
    "check_finite",
    "stream_name",
    "validate_sample",
    "wrap_angle",
]


def wrap_angle(angle_rad: float) -> float:
    """Wrap an angle to (-pi, pi]."""
    wrapped = math.remainder(angle_rad, 2.0 * math.pi)
    return math.pi if wrapped == -math.pi else wrapped


@dataclass(frozen=True, slots=True)
class GroundTruthSample:
    """True robot state from the simulator (the stand-in for the paper's Vicon)."""

    t_s: float
    x_m: float
    y_m: float
    theta_rad: float
    v_mps: float
    omega_radps: float
    gyro_bias_radps: float


@dataclass(frozen=True, slots=True)
class EncoderSample:
    """Wheel-encoder reading.

    ``ticks_left``/``ticks_right`` are the cumulative quantised tick counts;
    ``v_mps`` and ``omega_radps`` are the robot-frame velocities over the interval
    ``dt_s`` ending at ``t_s``, from (2a) and (2b) with the CCW-positive sign of
    erratum 1 (docs/design/paper_errata.md): ``omega = (v_R - v_L) / b``.
    """

    t_s: float
    ticks_left: int
    ticks_right: int
    dt_s: float
    v_mps: float
    omega_radps: float
    # The message's own variances [(m/s)^2], [(rad/s)^2]; NaN: not given (the
    # estimator's configured figure applies). Simulated encoders leave them NaN.
    v_var_m2ps2: float = math.nan
    omega_var_rad2ps2: float = math.nan


@dataclass(frozen=True, slots=True)
class GyroSample:
    """Yaw-rate gyro reading: ``omega_g = omega + b + noise`` (H row 2, erratum 8).
    ``omega_var_rad2ps2``: the message's variance, NaN when not given."""

    t_s: float
    omega_radps: float
    omega_var_rad2ps2: float = math.nan


@dataclass(frozen=True, slots=True)
class OrientationSample:
    """An absolute orientation of the robot (an IMU's fused orientation, a compass, a
    motion-capture yaw), already rotated from the sensor's mount into the robot frame:
    ``yaw_rad`` about z from the sensor's own reference (east for ENU IMUs), wrapped to
    (-pi, pi]; ``roll_rad``/``pitch_rad`` REP-103 (0 when not given);
    ``yaw_var_rad2`` the message's yaw variance, NaN when not given."""

    t_s: float
    yaw_rad: float
    roll_rad: float = 0.0
    pitch_rad: float = 0.0
    yaw_var_rad2: float = math.nan


@dataclass(frozen=True, slots=True)
class PositionFixSample:
    """A position fix used as ground truth (GPS): ``x_m`` east and ``y_m`` north of the
    first valid fix (a local ENU tangent plane), ``status`` the receiver's fix status
    (sensor_msgs/NavSatStatus: -1 no fix, 0 fix, 1 SBAS, 2 GBAS), and the horizontal
    variances [m^2] (NaN when not given)."""

    t_s: float
    x_m: float
    y_m: float
    status: int = 0
    var_x_m2: float = math.nan
    var_y_m2: float = math.nan


@dataclass(frozen=True, slots=True)
class CameraFrame:
    """One rendered 8-bit grayscale image of the ceiling, shape (H, W)."""

    t_s: float
    index: int
    image: np.ndarray = field(repr=False)


@dataclass(frozen=True, slots=True)
class VisionSample:
    """What the vision front-end reports for one camera frame (Section IV-A).

    Discrete homography (pose), robot frame, translations in units of d*:
    ``anchor_id`` names the current feature set, acquired at the anchor frame of time
    ``anchor_t_s``; ``rel_*`` is the robot now relative to the robot at the anchor
    frame (in the anchor robot frame); ``world_*`` the chained world pose (17a), (17b)
    (anchor world pose composed with ``rel_*``), scaled by 1/d* (the EKF multiplies by
    its d*). ``chain_event``: first sample of a new feature set (``rel_*`` restarts
    from zero).

    Continuous homography (velocity), robot frame: ``omega_radps`` yaw rate,
    ``v_over_d_per_s`` forward velocity over d*, ``vy_over_d_per_s`` lateral (zero for
    a unicycle; diagnostics).

    Quality: ``pose_valid`` / ``velocity_valid`` with ``reason`` ("" when valid), the
    tracked feature count, the RANSAC inlier ratio and the RMS reprojection error [px].
    Fields of an invalid part may be NaN; estimators check the flags.

    Revisit (a graphnav addition, :mod:`vision.revisit`): on a chain-event sample whose
    new anchor frame sees an older anchor's place again, ``revisit_anchor_id`` /
    ``revisit_anchor_t_s`` name that anchor and ``revisit_rel_*`` give the robot at this
    frame relative to the robot at the older anchor frame (like ``rel_*``);
    ``revisit_anchor_id`` = -1 (the other revisit fields 0) otherwise.
    """

    t_s: float
    anchor_id: int
    anchor_t_s: float
    chain_event: bool
    rel_x_over_d: float
    rel_y_over_d: float
    rel_theta_rad: float
    world_x_over_d: float
    world_y_over_d: float
    world_theta_rad: float
    omega_radps: float
    v_over_d_per_s: float
    vy_over_d_per_s: float
    pose_valid: bool
    velocity_valid: bool
    reason: str = ""
    n_features: int = 0
    inlier_ratio: float = float("nan")
    reproj_error_px: float = float("nan")
    # -1 = no revisit; the other revisit fields are then 0 (not NaN: a sample read back
    # from a run log must equal the one written, and NaN != NaN)
    revisit_anchor_id: int = -1
    revisit_anchor_t_s: float = 0.0
    revisit_rel_x_over_d: float = 0.0
    revisit_rel_y_over_d: float = 0.0
    revisit_rel_theta_rad: float = 0.0

    @property
    def has_revisit(self) -> bool:
        return self.revisit_anchor_id >= 0

    @classmethod
    def invalid(
        cls, t_s: float, anchor_id: int, anchor_t_s: float, reason: str, n_features: int = 0
    ) -> VisionSample:
        """A sample with neither pose nor velocity (NaN fields), for feature set
        ``anchor_id`` (-1: none), saying why in ``reason``."""
        nan = float("nan")
        return cls(
            t_s=t_s, anchor_id=anchor_id, anchor_t_s=anchor_t_s, chain_event=False,
            rel_x_over_d=nan, rel_y_over_d=nan, rel_theta_rad=nan,
            world_x_over_d=nan, world_y_over_d=nan, world_theta_rad=nan,
            omega_radps=nan, v_over_d_per_s=nan, vy_over_d_per_s=nan,
            pose_valid=False, velocity_valid=False, reason=reason, n_features=n_features,
        )  # fmt: skip


@dataclass(frozen=True, slots=True)
class ControlCommand:
    """Command sent to the robot: forward speed and CCW yaw rate, plus the
    controller's virtual-target arclength ``s_m`` (for logging)."""

    t_s: float
    v_mps: float
    omega_radps: float
    s_m: float = float("nan")


Sample = EncoderSample | GyroSample | VisionSample


class EstimatorMode(enum.Enum):
    FULL = "full"
    REDUCED = "reduced"


@dataclass(frozen=True, slots=True)
class StateEstimate:
    """An estimator's belief at ``t_s``.

    ``P_pose`` is the 3x3 covariance of (x_m, y_m, theta_rad) in the world frame;
    ``d_star_var_m2`` the variance of the depth estimate (0 when known).
    """

    t_s: float
    x_m: float
    y_m: float
    theta_rad: float
    v_mps: float
    omega_radps: float
    gyro_bias_radps: float
    d_star_m: float
    P_pose: np.ndarray = field(repr=False, default_factory=lambda: np.full((3, 3), np.nan))
    d_star_var_m2: float = 0.0
    mode: EstimatorMode = EstimatorMode.FULL


class SampleError(ValueError):
    """A sample rejected at the estimator boundary (NaN, out of order, ...)."""


@runtime_checkable
class Estimator(Protocol):
    """What every back-end implements (EKF, smoother, baselines).

    * ``feed(sample)``: consume one sample. A sample older than the newest one seen is
      accepted up to ``[estimator] out_of_order_horizon_s`` and counted: by default a
      late vision sample is applied as if current (:func:`as_current`, the paper's
      behaviour); the EKF's history mode and the smoother's ``late_vision = "insert"``
      place it at its own time. Older samples, and any bad sample
      (:func:`validate_sample`), raise :class:`SampleError` naming the reason, with the
      state unchanged.
    * ``estimate(t_s)``: the current estimate, extrapolated with the motion model to
      ``t_s`` (>= the last sample's time) when given; used by the controller.
    * ``smoothed()``: the final trajectory for evaluation (the smoother's smoothed
      window values; filters return their filtered estimates).
    """

    name: str

    def feed(self, sample: Sample) -> None: ...

    def estimate(self, t_s: float | None = None) -> StateEstimate: ...

    def smoothed(self) -> list[StateEstimate]: ...


# Magnitude limits of any field at the estimator boundary: beyond 1e6 in its SI unit a
# value is a corrupted word (squared in a covariance it overflows float64 or loses
# every other digit). Times may be Unix-epoch stamps, so they are bounded at 1e10 s.
MAX_ABS_VALUE = 1e6
MAX_ABS_TIME_S = 1e10
# Plausibility bounds of a measured motion, far outside any indoor robot: 10 m/s and
# 100 rad/s for the odometry (a MEMS gyro's full scale is at most ~35 rad/s), and for
# vision 100 rad/s and |v/d*| <= 100 1/s (10 m/s under a ceiling 0.1 m away). Where
# they come from: docs/design/estimators.md "Sample validation".
MAX_ODOMETRY_V_MPS = 10.0
MAX_ODOMETRY_OMEGA_RADPS = 100.0
MAX_VISION_V_OVER_D_PER_S = 100.0
MAX_VISION_OMEGA_RADPS = 100.0


def check_finite(stream: str, t_s: float, **values: float) -> None:
    """Raise :class:`SampleError` naming stream and time if the time or any value is
    not finite, or beyond :data:`MAX_ABS_TIME_S` / :data:`MAX_ABS_VALUE` in magnitude."""
    if (
        type(t_s) is float
        and -MAX_ABS_TIME_S <= t_s <= MAX_ABS_TIME_S
        and all(type(v) is float and -MAX_ABS_VALUE <= v <= MAX_ABS_VALUE for v in values.values())
    ):
        return  # plain floats within the bounds (NaN and inf fail the comparisons)
    if not isinstance(t_s, numbers.Real) or not math.isfinite(t_s):
        raise SampleError(f"{stream} sample has non-finite time {t_s!r}")
    if abs(t_s) > MAX_ABS_TIME_S:
        raise SampleError(f"{stream} sample time {t_s!r} s is beyond +-{MAX_ABS_TIME_S:g} s")
    for name, value in values.items():
        if not isinstance(value, numbers.Real) or not math.isfinite(value):
            raise SampleError(f"{stream} sample at t={t_s:.6f} s: {name} = {value!r} is not finite")
        if abs(value) > MAX_ABS_VALUE:
            raise SampleError(
                f"{stream} sample at t={t_s:.6f} s: {name} = {value!r} is beyond "
                f"+-{MAX_ABS_VALUE:g} (a corrupted value)"
            )


def _plain(t_s: float, *values: float) -> bool:
    """True if :func:`check_finite` would pass ``t_s`` and ``values`` (plain floats
    within its bounds), without building its keyword dict."""
    if type(t_s) is not float or not -MAX_ABS_TIME_S <= t_s <= MAX_ABS_TIME_S:
        return False
    for v in values:
        if type(v) is not float or not -MAX_ABS_VALUE <= v <= MAX_ABS_VALUE:
            return False
    return True


def _bound(stream: str, t_s: float, name: str, value: float, limit: float, unit: str) -> None:
    """SampleError naming the field when |value| > limit (a finite value: not a motion)."""
    if not -limit <= value <= limit:
        raise SampleError(
            f"{stream} sample at t={t_s:.6f} s: {name} = {value:.4g} {unit} is beyond "
            f"+-{limit:g} {unit} (not a robot's motion)"
        )


def stream_name(sample: object) -> str:
    """ "encoder" | "gyro" | "orientation" | "vision" (anything else: "vision"), for
    messages and counters."""
    if isinstance(sample, EncoderSample):
        return "encoder"
    if isinstance(sample, GyroSample):
        return "gyro"
    if isinstance(sample, OrientationSample):
        return "orientation"
    return "vision"


def validate_sample(s: object) -> None:
    """Check one sample's values (not its order): raise :class:`SampleError` naming the
    stream, the time and the field for a non-finite or corrupted field
    (:func:`check_finite`; vision: only the parts flagged valid), an encoder ``dt_s``
    <= 0, a motion beyond the plausibility bounds (:data:`MAX_ODOMETRY_V_MPS`,
    :data:`MAX_ODOMETRY_OMEGA_RADPS`, and for a valid vision velocity
    :data:`MAX_VISION_V_OVER_D_PER_S`, :data:`MAX_VISION_OMEGA_RADPS`), an orientation
    whose angles are not finite or whose yaw variance is given (not NaN) but negative or
    infinite, or a type that is not an encoder, gyro, orientation or vision sample."""
    if isinstance(s, EncoderSample):
        stream = "encoder"
        if not _plain(s.t_s, s.v_mps, s.omega_radps, s.dt_s):
            check_finite(stream, s.t_s, v_mps=s.v_mps, omega_radps=s.omega_radps, dt_s=s.dt_s)
        if s.dt_s <= 0.0:
            raise SampleError(f"encoder sample at t={s.t_s:.6f} s: dt_s = {s.dt_s} must be > 0")
        if not (
            -MAX_ODOMETRY_V_MPS <= s.v_mps <= MAX_ODOMETRY_V_MPS
            and -MAX_ODOMETRY_OMEGA_RADPS <= s.omega_radps <= MAX_ODOMETRY_OMEGA_RADPS
        ):  # the bounds' messages only for a sample beyond them
            _bound(stream, s.t_s, "v_mps", s.v_mps, MAX_ODOMETRY_V_MPS, "m/s")
            _bound(stream, s.t_s, "omega_radps", s.omega_radps, MAX_ODOMETRY_OMEGA_RADPS, "rad/s")
    elif isinstance(s, GyroSample):
        stream = "gyro"
        if not _plain(s.t_s, s.omega_radps):
            check_finite(stream, s.t_s, omega_radps=s.omega_radps)
        if not -MAX_ODOMETRY_OMEGA_RADPS <= s.omega_radps <= MAX_ODOMETRY_OMEGA_RADPS:
            _bound(stream, s.t_s, "omega_radps", s.omega_radps, MAX_ODOMETRY_OMEGA_RADPS, "rad/s")
    elif isinstance(s, VisionSample):
        stream = "vision"
        check_finite(stream, s.t_s)
        if s.pose_valid:
            check_finite(
                stream,
                s.t_s,
                anchor_t_s=s.anchor_t_s,
                rel_x_over_d=s.rel_x_over_d,
                rel_y_over_d=s.rel_y_over_d,
                rel_theta_rad=s.rel_theta_rad,
                world_x_over_d=s.world_x_over_d,
                world_y_over_d=s.world_y_over_d,
                world_theta_rad=s.world_theta_rad,
            )
        if s.velocity_valid:
            check_finite(stream, s.t_s, omega_radps=s.omega_radps, v_over_d_per_s=s.v_over_d_per_s)
            v_d, limit = s.v_over_d_per_s, MAX_VISION_V_OVER_D_PER_S
            _bound(stream, s.t_s, "v_over_d_per_s", v_d, limit, "1/s")
            _bound(stream, s.t_s, "omega_radps", s.omega_radps, MAX_VISION_OMEGA_RADPS, "rad/s")
    elif isinstance(s, OrientationSample):
        stream = "orientation"
        check_finite(stream, s.t_s, yaw_rad=s.yaw_rad, roll_rad=s.roll_rad, pitch_rad=s.pitch_rad)
        var = s.yaw_var_rad2
        if not (isinstance(var, numbers.Real) and (math.isnan(var) or 0.0 <= var < math.inf)):
            raise SampleError(
                f"orientation sample at t={s.t_s:.6f} s: yaw_var_rad2 = {var!r} must be >= 0 "
                "and finite (NaN: not given)"
            )
    else:
        raise SampleError(f"unknown sample type {type(s).__name__}")


def as_current(sample: VisionSample, t_s: float) -> VisionSample:
    """A late vision sample (stamp < ``t_s``, the back-end's newest time) as if it were
    captured at ``t_s``: the paper's behaviour (a measurement is applied when it arrives,
    as if current; Section IV processes each frame as it comes). Its anchor time moves by
    the same amount, so that a feature set's anchor frame (itself applied late, by about
    as much) is found where it was applied. The error this makes is the motion over the
    lateness, which the report shows."""
    shift = t_s - sample.t_s
    return dataclasses.replace(sample, t_s=t_s, anchor_t_s=sample.anchor_t_s + shift)


class LateVisionCounter:
    """How many vision samples a back-end received late, and by how much [s]."""

    def __init__(self) -> None:
        self.count = 0
        self.lateness_s: list[float] = []

    def add(self, lateness_s: float) -> None:
        self.count += 1
        self.lateness_s.append(float(lateness_s))

    def summary(self) -> dict[str, float | int]:
        """``late_vision_samples``, ``vision_lateness_ms_mean`` and ``_max`` (NaN if none)."""
        lat = self.lateness_s
        return {
            "late_vision_samples": self.count,
            "vision_lateness_ms_mean": 1e3 * sum(lat) / len(lat) if lat else float("nan"),
            "vision_lateness_ms_max": 1e3 * max(lat) if lat else float("nan"),
        }
