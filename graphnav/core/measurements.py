"""The shared contract: timestamped sensor samples, vision samples and estimates.

Only numpy and dataclasses live here, so that the leaf packages (``vision``,
``control``, ``ekf_reference``) may import these types without pulling in the rest
of ``graphnav``.

Conventions (``../shared/paper/NOTES.md``):

* SI units; times ``t_s`` in seconds of simulated time since the run start.
* World frame = initial robot pose; robot frame REP-103 (x forward, y left, z up).
* Yaw rate is counter-clockwise positive: ``theta_dot = omega`` (1c).
* Angles wrapped to (-pi, pi].
* Quantities measured by vision only up to the ceiling depth d* carry ``_over_d``
  in their names and are in units of d* (dimensionless for positions, 1/s for
  velocities).
"""

from __future__ import annotations

import dataclasses
import enum
import math
import numbers
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np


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
    NOTES erratum 1: ``omega = (v_R - v_L) / b``.
    """

    t_s: float
    ticks_left: int
    ticks_right: int
    dt_s: float
    v_mps: float
    omega_radps: float


@dataclass(frozen=True, slots=True)
class GyroSample:
    """Yaw-rate gyro reading: ``omega_g = omega + b + noise`` (H row 2, erratum 8)."""

    t_s: float
    omega_radps: float


@dataclass(frozen=True, slots=True)
class CameraFrame:
    """One rendered 8-bit grayscale image of the ceiling, shape (H, W)."""

    t_s: float
    index: int
    image: np.ndarray = field(repr=False)


@dataclass(frozen=True, slots=True)
class VisionSample:
    """What the vision front-end reports for one camera frame (Section IV-A).

    Discrete homography (pose), all in the ROBOT frame, translation in units of d*:

    * ``anchor_id``: integer id of the current feature set; ``anchor_t_s`` the time
      of the anchor frame where that set was acquired.
    * ``rel_x_over_d``, ``rel_y_over_d``, ``rel_theta_rad``: pose of the robot now
      relative to the robot at the anchor frame (expressed in the anchor robot frame).
    * ``world_x_over_d``, ``world_y_over_d``, ``world_theta_rad``: the chained world
      pose (17a), (17b): anchor world pose composed with the relative pose. Scaled
      by 1/d*: the EKF multiplies by its d* (known or estimated).
    * ``chain_event``: True on the first sample of a new feature set (the anchor
      switched at this frame; the relative pose restarts from zero).

    Continuous homography (velocity), robot frame: ``omega_radps`` yaw rate and
    ``v_over_d_per_s`` forward velocity divided by d*; ``vy_over_d_per_s`` lateral
    (zero for a unicycle, reported for diagnostics).

    Quality: ``pose_valid``/``velocity_valid`` with ``reason`` ("" when valid), the
    number of tracked features, the RANSAC inlier ratio and the RMS reprojection
    error in pixels. Invalid fields may hold NaN; estimators must check the flags.

    Revisit (graphnav addition, [vision.revisit], :mod:`vision.revisit`; not in the
    paper): on a chain-event sample, when the new anchor frame sees the place of an
    OLDER anchor again, ``revisit_anchor_id`` / ``revisit_anchor_t_s`` name that older
    anchor and ``revisit_rel_*`` give the robot at this (new anchor) frame relative to
    the robot at the older anchor frame, like ``rel_*``. ``revisit_anchor_id`` = -1
    (the other revisit fields 0) otherwise. The world_* chain is unchanged by a revisit.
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

    * ``feed(sample)``: consume one sample. Samples older than the newest one seen
      (vision after its processing time; any stream out of order) are accepted up to
      ``[estimator] out_of_order_horizon_s`` and counted: by default the EKF and the
      smoother apply a late vision sample as if it were current (:func:`as_current`,
      the paper's behaviour); the EKF's history mode (``[estimator.ekf]
      history_length_s``) rewinds to it and the smoother's ``late_vision = "insert"``
      puts it at its capture time (issue 13). Older samples, and any bad sample,
      raise :class:`SampleError` naming the reason, with the state unchanged.
    * ``estimate(t_s)``: the current estimate, extrapolated with the motion model to
      ``t_s`` (>= the last sample's time) when given; used by the controller.
    * ``smoothed()``: the estimator's final trajectory for evaluation (the smoother's
      smoothed window values; filters return their filtered estimates).
    """

    name: str

    def feed(self, sample: Sample) -> None: ...

    def estimate(self, t_s: float | None = None) -> StateEstimate: ...

    def smoothed(self) -> list[StateEstimate]: ...


# Magnitude limits at the estimator boundary (issue 17 fuzzing). No field of a sample
# is meaningful beyond 1e6 in its SI unit (1000 km/s, 1e6 rad/s, 1e6 d*); a larger
# value is a corrupted word, and squaring it in a covariance overflows float64
# (1e300**2 = inf) or loses every other digit. Times may be Unix-epoch stamps
# (~1.7e9 s), so they are bounded at 1e10 s (year 2286).
MAX_ABS_VALUE = 1e6
MAX_ABS_TIME_S = 1e10


def check_finite(stream: str, t_s: float, **values: float) -> None:
    """Raise :class:`SampleError` naming stream and time if the time or any value is
    not finite, or beyond :data:`MAX_ABS_TIME_S` / :data:`MAX_ABS_VALUE` in magnitude."""
    # Fast path (issue 16: ~40 us per EKF sample went here): plain floats within the
    # bounds (NaN and inf fail the comparisons and take the checks below).
    if (
        type(t_s) is float
        and -MAX_ABS_TIME_S <= t_s <= MAX_ABS_TIME_S
        and all(type(v) is float and -MAX_ABS_VALUE <= v <= MAX_ABS_VALUE for v in values.values())
    ):
        return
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


def as_current(sample: VisionSample, t_s: float) -> VisionSample:
    """A late vision sample (stamp < ``t_s``, the back-end's newest time) as if it were
    captured at ``t_s``: the paper's behaviour (a measurement is applied when it arrives,
    as if current; Section IV processes each frame as it comes). Its anchor time moves by
    the same amount, so that a feature set's anchor frame (itself applied late, by about
    as much) is found where it was applied. The error this makes is the motion over the
    lateness, which the report must show (issue 12 item 2g)."""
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
