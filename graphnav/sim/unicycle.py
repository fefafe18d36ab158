"""The unicycle robot (1a)-(1c), integrated exactly over constant-twist arcs.

    x_dot = v cos(theta)   (1a)
    y_dot = v sin(theta)   (1b)
    theta_dot = omega      (1c)   (CCW positive, docs/design/paper_errata.md [E1])

With (v, omega) constant over dt the solution is a circular arc of radius v / omega:

    x' = x + v/omega (sin(theta + omega dt) - sin(theta))
    y' = y - v/omega (cos(theta + omega dt) - cos(theta))
    theta' = theta + omega dt

and for |omega dt| -> 0 the series form x' = x + v dt sinc-like terms (below) is used.
"""

from __future__ import annotations

import math

__all__ = [
    "integrate_arc",
    "apply_limits",
    "wheel_speeds",
    "body_twist",
]


def integrate_arc(
    x_m: float, y_m: float, theta_rad: float, v_mps: float, omega_radps: float, dt_s: float
) -> tuple[float, float, float]:
    """Exact solution of (1a)-(1c) for constant (v, omega) over dt_s; theta wrapped."""
    dth = omega_radps * dt_s
    if abs(dth) > 1e-6:
        r = v_mps / omega_radps
        x = x_m + r * (math.sin(theta_rad + dth) - math.sin(theta_rad))  # (1a)
        y = y_m - r * (math.cos(theta_rad + dth) - math.cos(theta_rad))  # (1b)
    else:
        # Second-order series of the arc (error O(dth^3 v dt)): mid-point heading.
        d = v_mps * dt_s * (1.0 - dth * dth / 24.0)
        x = x_m + d * math.cos(theta_rad + 0.5 * dth)  # (1a)
        y = y_m + d * math.sin(theta_rad + 0.5 * dth)  # (1b)
    th = math.remainder(theta_rad + dth, 2.0 * math.pi)  # (1c), wrap_angle inline
    return x, y, (math.pi if th == -math.pi else th)


def apply_limits(
    v_mps: float, omega_radps: float, v_max_mps: float, omega_max_radps: float
) -> tuple[float, float]:
    """Saturate a command to |v| <= v_max, |omega| <= omega_max."""
    v = min(max(v_mps, -v_max_mps), v_max_mps)
    w = min(max(omega_radps, -omega_max_radps), omega_max_radps)
    return v, w


def wheel_speeds(v_mps: float, omega_radps: float, axle_track_m: float) -> tuple[float, float]:
    """(v_L, v_R) [m/s] of a differential drive: inverse of (2a), (2b), CCW omega."""
    half = 0.5 * axle_track_m * omega_radps
    return v_mps - half, v_mps + half


def body_twist(v_left_mps: float, v_right_mps: float, axle_track_m: float) -> tuple[float, float]:
    """(v, omega) from wheel speeds.

    v = (v_R + v_L) / 2 (2a); omega = (v_R - v_L) / b (2b, counter-clockwise positive:
    docs/design/paper_errata.md "Sign of omega [E1]").
    """
    return 0.5 * (v_right_mps + v_left_mps), (v_right_mps - v_left_mps) / axle_track_m
