"""The paper's Lissajous test path (Section V-A, Fig. 6), as this project reconstructs it.

The 1:2 Lissajous (figure eight) ``x = Ax sin t``, ``y = Ay sin 2t`` about its centre C,
through its 7 extreme and centre points in the order of increasing t, C given twice:

    C, (Ax/sqrt2, Ay), (Ax, 0), (Ax/sqrt2, -Ay), C, (-Ax/sqrt2, Ay), (-Ax, 0), (-Ax/sqrt2, -Ay)

(relative to C), interpolated by a closed C2 spline. World frame = the robot's initial pose;
``start_offset_m`` is C's position in it, metres. The path's s = 0 is C; the controller
joins at the nearest point and runs ``circuits`` circuits from there. Why these figures
(Ax = 1.0 m, Ay = 0.5 m, C at (1.5, 1.5) m): docs/design/runtime.md, "Path following".
"""

from __future__ import annotations

import math

import numpy as np

from control.path import Path

__all__ = ["lissajous_path", "lissajous_waypoints"]


def lissajous_waypoints(
    ax_m: float = 1.0, ay_m: float = 0.5, centre_xy_m: tuple[float, float] = (1.5, 1.5)
) -> np.ndarray:
    """The 8 waypoints (7 extreme/centre points, C twice) in the world frame, shape (8, 2) [m]."""
    if not (ax_m > 0.0 and ay_m > 0.0):
        raise ValueError(f"ax_m, ay_m: must be > 0, got {ax_m}, {ay_m}")
    t = np.arange(8) * (math.pi / 4.0)
    pts = np.stack([ax_m * np.sin(t), ay_m * np.sin(2.0 * t)], axis=1)
    pts[np.abs(pts) < 1e-12] = 0.0
    return pts + np.asarray(centre_xy_m, dtype=float)


def lissajous_path(
    ax_m: float = 1.0,
    ay_m: float = 0.5,
    circuits: int = 3,
    start_offset_m: tuple[float, float] = (1.5, 1.5),
) -> Path:
    """Closed spline through :func:`lissajous_waypoints`, ``circuits`` laps.

    ``start_offset_m``: position of the centre C relative to the robot's start pose, i.e. in
    the world frame (our reconstruction, see the module docstring).
    """
    return Path(lissajous_waypoints(ax_m, ay_m, start_offset_m), closed=True, laps=circuits)
