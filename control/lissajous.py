"""The paper's Lissajous test path (Section V-A, Fig. 6), as this project reconstructs it.

OUR RECONSTRUCTION (NOTES.md, "Experiment protocol"): the paper gives neither Ax, Ay nor the
exact points. We take the 1:2 Lissajous (figure eight) ``x = Ax sin t``, ``y = Ay sin 2t``
about its centre C and its 7 extreme/centre points ("x in (-Ax, Ox, Ax) or y in (-Ay, Oy, Ay)"),
in the order of increasing t, with C given twice (t = 0 and t = pi), 8 points in all:

    C, (Ax/sqrt2, Ay), (Ax, 0), (Ax/sqrt2, -Ay), C, (-Ax/sqrt2, Ay), (-Ax, 0), (-Ax/sqrt2, -Ay)

(relative to C), interpolated by a closed (periodic) C2 spline - the stand-in for SISL's NURBS.
With Ax = 1.0 m, Ay = 0.5 m one circuit is about 6.1 m, three circuits about 18 m (the paper's
distance). The right lobe is traversed clockwise, the left lobe counter-clockwise.

Frame: the world frame is the robot's initial pose (robot starts at (0, 0), heading 0). The
paper starts the robot at [-4524, -1524] mm, "approximately 1.5 m away along both the X and Y
axes" from C; we read that as C = start + (1.5, 1.5) m, i.e. ``start_offset_m = (1.5, 1.5)``
is C's position in the world frame. With that sign the nearest point of the curve to the start
is (0.73, 1.04) m, just before the bottom of the left lobe, where the path heads -35 deg (and
+x a little further on): the robot, starting with heading 0, joins the path naturally.
The path's s = 0 is C (first waypoint); the controller joins at the nearest point and runs
``circuits`` circuits from there (``total_length_m``).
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
