"""Depth estimation, Section IV-B: (19) random walk and the measurement (20).

y_d = T_d^T T / |T_d|^2, with T_d = (rel_x_over_d, rel_y_over_d) the scaled
translation from the discrete homography since the last chaining event and T the
filter's ESTIMATED translation over the same interval, both in the anchor robot frame
(erratum 10). Pure functions plus the update of the separate 1-D Kalman filter (its
prediction (19), var += q_depth dt, is inlined in ``Ekf.step``).
"""

from __future__ import annotations

import math

__all__ = ["TD_NORM2_EPS", "depth_kf_update", "depth_measurement", "translation_in_anchor"]

# Replacement for |T_d|^2 = 0 (erratum 10, "a small constant"); in practice the
# filter gates the measurement by a minimum baseline first (see depth_measurement).
TD_NORM2_EPS = 1e-12


def translation_in_anchor(
    x_m: float, y_m: float, anchor_x_m: float, anchor_y_m: float, anchor_theta_rad: float
) -> tuple[float, float]:
    """Estimated translation T since the anchor, rotated into the anchor robot frame [m]."""
    dx, dy = x_m - anchor_x_m, y_m - anchor_y_m
    c, s = math.cos(anchor_theta_rad), math.sin(anchor_theta_rad)
    return c * dx + s * dy, -s * dx + c * dy


def depth_measurement(
    T_m: tuple[float, float],
    T_d_over_d: tuple[float, float],
    sigma_meas_m: float,
    sigma_xy_over_d: float,
    d_hat_m: float,
    min_baseline_over_d: float,
) -> tuple[float, float] | None:
    """(20): (y_d [m], variance [m^2]) or None when |T_d| < ``min_baseline_over_d``.

    Variance = sigma_meas^2 + (d_hat * sigma_xy_over_d / |T_d|)^2: the paper's constant
    r_d plus the first-order effect of the T_d noise, which blows up as |T_d| -> 0
    (a documented addition; with the gate it is the T_d = 0 guard of erratum 10).
    """
    tdx, tdy = T_d_over_d
    n2 = tdx * tdx + tdy * tdy
    if n2 < min_baseline_over_d * min_baseline_over_d:
        return None
    n2 = max(n2, TD_NORM2_EPS)
    y_d = (tdx * T_m[0] + tdy * T_m[1]) / n2  # (20)
    var = sigma_meas_m**2 + (d_hat_m * sigma_xy_over_d) ** 2 / n2
    return y_d, var


def depth_kf_update(d_m: float, var_m2: float, y_d_m: float, r_m2: float) -> tuple[float, float]:
    """1-D KF update with H = 1 (20)."""
    k = var_m2 / (var_m2 + r_m2)
    return d_m + k * (y_d_m - d_m), (1.0 - k) * var_m2
