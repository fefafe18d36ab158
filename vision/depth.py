"""Depth measurement (18), (20) from the scaled discrete-homography translation.

T_d = T / d* is the scaled translation from the discrete homography (4). With T the
estimated metric translation over the same interval,

    d* = T_d^T T / |T_d|^2                                                  (18), (20)

T_d and T are both taken since the LAST CHAINING EVENT, and a tiny |T_d|^2 is replaced
by the floor ``eps`` (docs/design/paper_errata.md "Depth measurement [E10]"). The
result is then finite but carries no information, so callers skip (or inflate the
variance of) the measurement while |T_d| is small.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "depth_measurement",
]


def depth_measurement(T_d_over_d: np.ndarray, T_est_m: np.ndarray, eps: float = 1e-6) -> float:
    """Depth measurement y_d (20) [m].

    Args:
        T_d_over_d: (2,) or (3,) translation since the anchor from the homography, units of d*.
        T_est_m: same shape, the estimated translation over the same interval [m], same frame.
        eps: floor on |T_d|^2 (erratum 10's small constant), > 0.

    Returns:
        y_d = T_d^T T / max(|T_d|^2, eps) [m].

    Raises:
        ValueError: mismatched shapes, non-finite values or eps <= 0.
    """
    T_d = np.asarray(T_d_over_d, dtype=float).ravel()
    T = np.asarray(T_est_m, dtype=float).ravel()
    if T_d.shape != T.shape:
        raise ValueError(f"T_d_over_d, T_est_m: shapes differ ({T_d.shape} vs {T.shape})")
    if not (np.all(np.isfinite(T_d)) and np.all(np.isfinite(T))):
        raise ValueError("T_d_over_d, T_est_m: non-finite values")
    if not eps > 0.0:
        raise ValueError(f"eps: must be > 0, got {eps!r}")
    den = float(T_d @ T_d)
    if den < eps:  # erratum 10: T_d = 0 replaced by a small constant
        den = eps
    return float(T_d @ T) / den  # (20)
