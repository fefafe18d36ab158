"""SE(2) on (x, y, theta) tuples: pure functions shared by the simulator's ideal vision
and the smoother's vision factors. Translations in any common unit (metres, or over
d*); angles wrapped to (-pi, pi] (graphnav.core.measurements.wrap_angle).
"""

from __future__ import annotations

import math

from graphnav.core.measurements import wrap_angle

__all__ = ["Pose2", "between", "compose", "inverse"]

Pose2 = tuple[float, float, float]


def compose(a: Pose2, b: Pose2) -> Pose2:
    """SE(2) composition a * b: b expressed in a's frame -> a's parent frame."""
    c, s = math.cos(a[2]), math.sin(a[2])
    return (a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], wrap_angle(a[2] + b[2]))


def inverse(a: Pose2) -> Pose2:
    """SE(2) inverse."""
    c, s = math.cos(a[2]), math.sin(a[2])
    return (-c * a[0] - s * a[1], s * a[0] - c * a[1], wrap_angle(-a[2]))


def between(a: Pose2, b: Pose2) -> Pose2:
    """a^-1 * b: pose b expressed in frame a."""
    return compose(inverse(a), b)
