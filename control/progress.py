"""Progress along a path, shared by the controllers: where the robot joined, where it
ends, and whether it is done.

The robot joins the path at its nearest point (a global projection, at the first
control tick); the end is ``s = L`` on an open path and ``s_start + total_length_m``
(``laps`` circuits from the joining point) on a closed one. Arclengths are unwrapped
[m]; the path gives the lap.
"""

from __future__ import annotations

import math

import numpy as np

from control.path import Path

__all__ = ["PathProgress", "check_pose"]


def check_pose(who: str, t_s: float, x_m: float, y_m: float, theta_rad: float) -> None:
    """ValueError naming ``who`` and the field when a step's time or pose is not finite."""
    for name, val in (("t_s", t_s), ("x_m", x_m), ("y_m", y_m), ("theta_rad", theta_rad)):
        if not math.isfinite(val):
            raise ValueError(f"{who}: {name} = {val!r} is not finite")


class PathProgress:
    """The arclength ``s`` [m] a controller tracks (NaN-free once joined) and its end."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.s: float | None = None  # None until joined
        self.s_start_m = math.nan
        self.s_end_m = math.nan
        self.done = False

    @property
    def joined(self) -> bool:
        return self.s is not None

    @property
    def s_m(self) -> float:
        """The arclength (unwrapped; NaN before the robot joined)."""
        return math.nan if self.s is None else self.s

    @property
    def lap(self) -> int:
        """Circuit index of ``s`` (0-based; 0 for open paths and before joining)."""
        return 0 if self.s is None else self.path.lap(self.s)

    def join(self, x_m: float, y_m: float) -> float:
        """Join at the path point nearest to (x_m, y_m) [m, world]; returns its arclength."""
        s = float(self.path.project(np.array([x_m, y_m])))
        self.s = s
        self.s_start_m = s
        self.s_end_m = s + self.path.total_length_m if self.path.closed else self.path.length_m
        return s

    def at_end(self, s_m: float) -> bool:
        """True when ``s_m`` has reached the end (to 1e-9 m)."""
        return s_m >= self.s_end_m - 1e-9
