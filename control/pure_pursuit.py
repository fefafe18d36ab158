"""Pure-pursuit baseline tracker (Coulter 1992), same path, limits and interface as Frenet.

Not in the paper: a standard geometric baseline for comparison runs. Each tick: project
the robot onto the path (globally at the first tick, then within 0.1 m of the previous
projection, so a self-crossing path is not jumped across); take the goal point
``gamma(s_proj + lookahead_m)`` (clipped to the end); in the robot frame (x forward,
y left) the arc through it has curvature ``k = 2 gy / (gx^2 + gy^2)``, so ``v = u10``,
``omega = v k`` (CCW positive, (1c)), clipped to ``omega_max_radps`` when ``saturate``.
It stops for good when its projection reaches the end (control/progress.py), or the goal
is the end point and the robot is within ``stop_radius_m`` of it.
"""

from __future__ import annotations

import math

import numpy as np

from control.params import ControllerParams
from control.path import Path
from control.progress import PathProgress, check_pose
from graphnav.core.measurements import ControlCommand

__all__ = ["PurePursuitController", "pure_pursuit_omega"]


def pure_pursuit_omega(
    x_m: float,
    y_m: float,
    theta_rad: float,
    goal_xy_m: np.ndarray,
    v_mps: float,
) -> float:
    """Yaw rate [rad/s, CCW] of the circular arc from the robot pose through the goal point."""
    dx = float(goal_xy_m[0]) - x_m
    dy = float(goal_xy_m[1]) - y_m
    c, s = math.cos(theta_rad), math.sin(theta_rad)
    gx = c * dx + s * dy  # goal in the robot frame
    gy = -s * dx + c * dy
    d2 = gx * gx + gy * gy
    if d2 < 1e-12:
        return 0.0
    return v_mps * 2.0 * gy / d2


class PurePursuitController:
    """Stateful pure pursuit; ``step(t_s, x, y, theta) -> ControlCommand``, ``done``, ``s_m``."""

    name = "pure_pursuit"

    def __init__(self, path: Path, params: ControllerParams, omega_max_radps: float) -> None:
        if not omega_max_radps > 0.0:
            raise ValueError(f"omega_max_radps: must be > 0, got {omega_max_radps}")
        self.path = path
        self.params = params
        self.omega_max_radps = float(omega_max_radps)
        self.progress = PathProgress(path)

    @property
    def s_m(self) -> float:
        """Arclength of the robot's projection on the path (unwrapped; NaN before step 1)."""
        return self.progress.s_m

    @property
    def lap(self) -> int:
        return self.progress.lap

    @property
    def done(self) -> bool:
        return self.progress.done

    def step(self, t_s: float, x_m: float, y_m: float, theta_rad: float) -> ControlCommand:
        """One control tick at time ``t_s`` with the (estimated) robot pose, world frame."""
        check_pose("PurePursuitController.step", t_s, x_m, y_m, theta_rad)
        p, prog = self.params, self.progress
        if not prog.joined:
            prog.join(x_m, y_m)
        elif not prog.done:
            window = 0.1  # the robot moves millimetres per tick
            s_new = float(self.path.project(np.array([x_m, y_m]), s_hint_m=prog.s, window_m=window))
            prog.s = min(max(s_new, prog.s - window), prog.s_end_m)
        s = prog.s
        if prog.done:
            return ControlCommand(t_s=t_s, v_mps=0.0, omega_radps=0.0, s_m=s)
        s_goal = min(s + p.lookahead_m, prog.s_end_m)
        goal = self.path.position(s_goal)
        near_end = prog.at_end(s_goal) and (
            math.hypot(goal[0] - x_m, goal[1] - y_m) <= p.stop_radius_m
        )
        if prog.at_end(s) or near_end:
            prog.done = True
            return ControlCommand(t_s=t_s, v_mps=0.0, omega_radps=0.0, s_m=s)
        v = p.u10_mps
        omega = pure_pursuit_omega(x_m, y_m, theta_rad, goal, v)
        if p.saturate:
            omega = min(max(omega, -self.omega_max_radps), self.omega_max_radps)
        return ControlCommand(t_s=t_s, v_mps=v, omega_radps=omega, s_m=s)
