"""ROS message fields -> graphnav's conventions: covariances, quaternions, the IMU mount.

Covariances follow REP-145 and the sensor_msgs comments, as robot_localization reads them
(docs/design/import.md "Message covariances"): a first element of -1 means the field is
not provided (the sample is not imported into that stream), all zeros means unknown
(NaN: the estimator's configured figure), a NaN or negative diagonal element is a bad
covariance (NaN: the configured figure, counted). :class:`FieldLedger` counts each
outcome per stream so that the import reports it in one line.

Frames (docs/design/conventions.md "Frames", "Quaternions"): ``R_base_sensor`` takes
sensor-frame vectors into base_link; an Imu orientation ``R_world_sensor`` becomes the
robot's ``R_world_base = R_world_sensor R_base_sensor^T``; roll, pitch, yaw are the
intrinsic Z-Y-X angles, ``R = Rz(yaw) Ry(pitch) Rx(roll)``.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "QUATERNION_NORM_TOLERANCE",
    "Covariance",
    "FieldLedger",
    "classify_covariance",
    "matrix_from_rpy",
    "quaternion_matrix",
    "rpy_from_matrix",
    "variance_along",
]

#: |q| may differ from 1 by this much (float32 round-off of a driver, about 1e-7, and
#: a quaternion re-normalised at the source); beyond it the sample is refused.
QUATERNION_NORM_TOLERANCE = 1e-3


class Covariance(enum.Enum):
    """What a message's covariance matrix says about its field."""

    GIVEN = "given"
    NOT_PROVIDED = "not provided"  # first element -1 (REP-145)
    UNKNOWN = "unknown"  # all zeros, or a zero variance of the field used
    BAD = "bad"  # a NaN or negative diagonal element (other than the -1 marker)


def classify_covariance(values: Sequence[float], n: int, used: Sequence[int]) -> Covariance:
    """The outcome of an ``n`` x ``n`` row-major covariance whose diagonal elements
    ``used`` (indices 0..n-1) are the variances graphnav reads."""
    c = np.asarray(values, dtype=float).reshape(n, n)
    if abs(c[0, 0] + 1.0) < 1e-9:  # robot_localization's test of the marker
        return Covariance.NOT_PROVIDED
    diag = np.diag(c)
    if np.any(np.isnan(diag)) or np.any(diag < 0.0):
        return Covariance.BAD
    if not np.any(c) or any(diag[i] == 0.0 for i in used):
        return Covariance.UNKNOWN
    if not all(math.isfinite(diag[i]) for i in used):
        return Covariance.BAD
    return Covariance.GIVEN


def variance_along(cov3: Sequence[float], row: np.ndarray) -> float:
    """Variance of ``row . w`` for a 3-vector ``w`` of row-major covariance ``cov3``:
    ``row C row^T`` (a sensor-frame variance rotated into base_link)."""
    c = np.asarray(cov3, dtype=float).reshape(3, 3)
    return float(row @ c @ row)


def matrix_from_rpy(roll_rad: float, pitch_rad: float, yaw_rad: float) -> np.ndarray:
    """3x3 ``Rz(yaw) Ry(pitch) Rx(roll)``."""
    cr, sr = math.cos(roll_rad), math.sin(roll_rad)
    cp, sp = math.cos(pitch_rad), math.sin(pitch_rad)
    cy, sy = math.cos(yaw_rad), math.sin(yaw_rad)
    return np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])  # fmt: skip


def rpy_from_matrix(R: np.ndarray) -> tuple[float, float, float]:
    """(roll, pitch, yaw) [rad] of a rotation matrix, the inverse of
    :func:`matrix_from_rpy` for |pitch| < pi/2."""
    yaw = math.atan2(R[1, 0], R[0, 0])
    pitch = math.atan2(-R[2, 0], math.hypot(R[2, 1], R[2, 2]))
    roll = math.atan2(R[2, 1], R[2, 2])
    return roll, pitch, yaw


def quaternion_matrix(x: float, y: float, z: float, w: float) -> tuple[np.ndarray | None, float]:
    """(rotation matrix of the normalised quaternion, |q|); the matrix is None when |q|
    differs from 1 by more than :data:`QUATERNION_NORM_TOLERANCE` (or is not finite)."""
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    if not abs(norm - 1.0) <= QUATERNION_NORM_TOLERANCE:
        return None, norm
    x, y, z, w = x / norm, y / norm, z / norm, w / norm
    R = np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])  # fmt: skip
    return R, norm


@dataclass
class _Tally:
    count: int = 0
    first_index: int = -1
    first_t_ns: int = 0


@dataclass
class FieldLedger:
    """Counts, per (stream, field, outcome), the messages that were not imported as
    given; :meth:`notes` says each in one line with the count, the first message and
    the outcome (what graphnav did with them)."""

    tallies: dict[tuple[str, str, str], _Tally] = field(default_factory=dict)
    totals: dict[str, int] = field(default_factory=dict)

    def seen(self, stream: str) -> int:
        """Count one message of ``stream``; returns its index (0-based)."""
        self.totals[stream] = self.totals.get(stream, 0) + 1
        return self.totals[stream] - 1

    def add(self, stream: str, what: str, outcome: str, index: int, t_ns: int) -> None:
        """One message of ``stream`` whose ``what`` (e.g. "orientation covariance: -1")
        had ``outcome`` (e.g. "sample not imported")."""
        t = self.tallies.setdefault((stream, what, outcome), _Tally())
        if t.count == 0:
            t.first_index, t.first_t_ns = index, t_ns
        t.count += 1

    def count(self, stream: str, what: str) -> int:
        """Messages of ``stream`` counted under ``what`` (any outcome)."""
        return sum(t.count for (s, w, _), t in self.tallies.items() if s == stream and w == what)

    def notes(self, sources: dict[str, str]) -> list[str]:
        """One line per (stream, field, outcome); ``sources``: stream -> topic."""
        out = []
        for (stream, what, outcome), t in sorted(self.tallies.items()):
            total = self.totals.get(stream, t.count)
            every = "every message" if t.count == total else f"{t.count} of {total} messages"
            out.append(
                f"{sources.get(stream, stream)} ({stream}): {what} in {every} (first: message "
                f"{t.first_index}, stamp {t.first_t_ns // 10**9}.{t.first_t_ns % 10**9:09d} s): "
                f"{outcome}"
            )
        return out
