"""The Frenet-Serret path-following controller (Section III, (9), (12), (14); Appendix A (21)).

Counter-clockwise yaw rate, so ``omega_cmd = -u2`` (erratum 1); left normal and signed
curvature (erratum 2). The virtual target ``s_dot = u3`` (14c) is integrated as a
zero-order hold in :meth:`FrenetController.step`; ``saturate`` clips omega_cmd to the
robot's limit (outside Theorem 1). The robot joins the path at its nearest point and stops
for good at the end (control/progress.py). Errata: docs/design/paper_errata.md; the sign
conventions, the hold and the stop rule: docs/design/runtime.md, "Path following".
"""

from __future__ import annotations

import math

import numpy as np

from control.params import ControllerParams
from control.path import Path, PathSample
from control.progress import PathProgress, check_pose
from graphnav.core.measurements import ControlCommand

__all__ = [
    "FrenetController",
    "frenet_control",
    "frenet_errors",
    "frenet_scalar",
    "lyapunov_v",
    "lyapunov_v_dot",
]


def frenet_errors(
    x_m: np.ndarray | float, y_m: np.ndarray | float, theta_rad: np.ndarray | float, g: PathSample
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Frenet errors (9a), (9b) of the robot pose w.r.t. the path point ``g`` (left normal).

    Returns ``(x1, x2, x3)``: along-track and left-normal offset [m] of the robot from the
    target, and heading error [rad] wrapped to (-pi, pi].
    """
    dx = np.asarray(x_m) - g.x_m
    dy = np.asarray(y_m) - g.y_m
    c, s = np.cos(g.theta_rad), np.sin(g.theta_rad)
    x1 = c * dx + s * dy  # (9a): R(theta_f)^T (p_r - gamma)
    x2 = -s * dx + c * dy
    x3 = np.angle(np.exp(1j * (np.asarray(theta_rad) - g.theta_rad)))  # (9b), wrapped
    return x1, x2, x3


def frenet_control(
    x1: np.ndarray | float,
    x2: np.ndarray | float,
    x3: np.ndarray | float,
    kappa: np.ndarray | float,
    u10: float,
    lambda2: float,
    lambda3: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The control law (14), in this project's CCW convention.

    Returns ``(v_mps, omega_radps, s_dot_mps)`` with ``v = u1 = u10`` (14a),
    ``omega = -u2`` (14b) (erratum 1) and ``s_dot = u3`` (14c). Vectorised over arrays.
    """
    x1 = np.asarray(x1, dtype=float)
    u1 = np.full(np.broadcast(x1, x2, x3, kappa).shape, u10)  # (14a)
    u2 = x2 - u10 * kappa * np.cos(x3) + lambda2 * u10 * np.sin(x3) - lambda3 * kappa * x1  # (14b)
    u3 = u10 * np.cos(x3) + lambda3 * x1  # (14c)
    return u1, -u2, u3


def frenet_scalar(
    x_m: float,
    y_m: float,
    theta_rad: float,
    g: tuple[float, float, float, float],
    u10: float,
    l2: float,
    l3: float,
) -> tuple[float, float, float, float]:
    """(x1, x2, omega, s_dot) of :func:`frenet_errors` and :func:`frenet_control` for
    one pose and the path sample ``g`` = (x_m, y_m, theta_rad, kappa_per_m) as float64
    scalars (``Path.evaluate_floats``): the same operations in the same order and the
    same numpy trigonometry, so the same bits, without the 0-d array calls (a tick)."""
    gx, gy, gth, kappa = g
    dx = x_m - gx
    dy = y_m - gy
    c, s = np.cos(gth), np.sin(gth)
    x1 = c * dx + s * dy  # (9a)
    x2 = -s * dx + c * dy
    z = np.exp(1j * (theta_rad - gth))
    x3 = np.arctan2(z.imag, z.real)  # (9b), wrapped: np.angle's own arithmetic
    cos3 = np.cos(x3)
    u2 = x2 - u10 * kappa * cos3 + l2 * u10 * np.sin(x3) - l3 * kappa * x1  # (14b)
    u3 = u10 * cos3 + l3 * x1  # (14c)
    return float(x1), float(x2), float(-u2), float(u3)


def lyapunov_v(
    x1: np.ndarray | float, x2: np.ndarray | float, x3: np.ndarray | float, u10: float
) -> np.ndarray:
    """Lyapunov function (21): ``V = (x1^2 + x2^2) / 2 + (1 - cos x3) u10``."""
    return 0.5 * (np.asarray(x1) ** 2 + np.asarray(x2) ** 2) + (1.0 - np.cos(x3)) * u10


def lyapunov_v_dot(
    x1: np.ndarray | float, x3: np.ndarray | float, u10: float, lambda2: float, lambda3: float
) -> np.ndarray:
    """Closed-loop Lie derivative (23): ``V_dot = -lambda2 u10^2 sin(x3)^2 - lambda3 x1^2``."""
    return -lambda2 * u10**2 * np.sin(x3) ** 2 - lambda3 * np.asarray(x1) ** 2


class FrenetController:
    """Stateful wrapper: owns the virtual target s (and its lap) and the stop logic.

    Args:
        path: the arclength path to follow.
        params: gains and speed (``u10_mps``, ``lambda2``, ``lambda3``, ``saturate``,
            ``stop_radius_m``).
        omega_max_radps: robot yaw-rate limit used when ``params.saturate``.
    """

    name = "frenet"

    def __init__(self, path: Path, params: ControllerParams, omega_max_radps: float) -> None:
        if not omega_max_radps > 0.0:
            raise ValueError(f"omega_max_radps: must be > 0, got {omega_max_radps}")
        self.path = path
        self.params = params
        self.omega_max_radps = float(omega_max_radps)
        self.progress = PathProgress(path)
        self._s_dot = 0.0
        self._t_prev = math.nan
        self._gains = (params.u10_mps, params.lambda2, params.lambda3)  # read once per run

    @property
    def s_m(self) -> float:
        """Virtual-target arclength (unwrapped; NaN before the first step)."""
        return self.progress.s_m

    @property
    def lap(self) -> int:
        """Circuit index of the virtual target (0-based; 0 for open paths)."""
        return self.progress.lap

    @property
    def s_start_m(self) -> float:
        return self.progress.s_start_m

    @property
    def done(self) -> bool:
        return self.progress.done

    def _stop(self, t_s: float) -> ControlCommand:
        self.progress.done = True
        self._s_dot = 0.0
        return ControlCommand(t_s=t_s, v_mps=0.0, omega_radps=0.0, s_m=self.s_m)

    def step(self, t_s: float, x_m: float, y_m: float, theta_rad: float) -> ControlCommand:
        """One control tick at time ``t_s`` with the (estimated) robot pose, world frame."""
        check_pose("FrenetController.step", t_s, x_m, y_m, theta_rad)
        p, prog = self.params, self.progress
        if not prog.joined:  # first call: join at the nearest point (global search)
            s = prog.join(x_m, y_m)
        else:
            dt = t_s - self._t_prev
            if dt < 0.0:
                raise ValueError(
                    f"FrenetController.step: time went backwards ({t_s} < {self._t_prev})"
                )
            s = min(prog.s + self._s_dot * dt, prog.s_end_m)  # s_dot = u3 (14c), ZOH
            if not self.path.closed:
                s = max(s, 0.0)
            prog.s = s
        self._t_prev = t_s
        if prog.done:
            return self._stop(t_s)
        gx, gy, gth, kappa, _ = self.path.evaluate_floats(s)
        x1, x2, omega, s_dot = frenet_scalar(
            float(x_m), float(y_m), float(theta_rad), (gx, gy, gth, kappa), *self._gains
        )
        if prog.at_end(s):
            if x1 >= 0.0 or math.hypot(x1, x2) <= p.stop_radius_m:
                return self._stop(t_s)
            s_dot = 0.0 * s_dot  # target frozen at the end
        if not self.path.closed and s <= 0.0:
            s_dot = np.maximum(s_dot, 0.0)  # the target cannot run off the start
        if p.saturate:  # outside Theorem 1
            omega = min(max(omega, -self.omega_max_radps), self.omega_max_radps)
        self._s_dot = float(s_dot)
        return ControlCommand(t_s=t_s, v_mps=float(p.u10_mps), omega_radps=omega, s_m=s)
