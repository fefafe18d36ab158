"""Pure EKF predict / update steps (15a), (15b). No state, no I/O.

``predict`` and ``update`` are the textbook dense forms; ``update_rows`` is the
sequential scalar form used by the stateful :class:`ekf_reference.ekf.Ekf` (exact for
a diagonal R: processing the rows one after the other equals the batch update for a
linear H; for the EKF the rows are linearised at the same prior, see ``update_rows``).
"""

from __future__ import annotations

import math

import numpy as np

from ekf_reference.model import TH, Row, motion_jacobian, motion_model, process_noise


def predict(
    x: np.ndarray,
    P: np.ndarray,
    dt_s: float,
    q_omega: float,
    q_v: float,
    q_bias: float,
    q_depth: float = 0.0,
    paper_literal_F: bool = False,
) -> tuple[np.ndarray, np.ndarray]:
    """EKF prediction over ``dt_s`` >= 0: x <- f(x), P <- F P F^T + Q (15a).

    The mean uses the nonlinear unicycle model (midpoint; Euler with
    ``paper_literal_F``), the covariance the true Jacobian or the paper's F
    (erratum 5); Q from :func:`process_noise` at the prior theta (erratum 6).
    ``dt_s == 0`` returns copies unchanged.
    """
    if dt_s == 0.0:
        return x.copy(), P.copy()
    F = motion_jacobian(x, dt_s, paper_literal_F)
    Q = process_noise(x, dt_s, q_omega, q_v, q_bias, q_depth)
    x_new = motion_model(x, dt_s, midpoint=not paper_literal_F)
    P_new = F @ P @ F.T + Q  # P = F P F' + Q
    return x_new, 0.5 * (P_new + P_new.T)


def update(
    x: np.ndarray,
    P: np.ndarray,
    z: np.ndarray,
    H: np.ndarray,
    R: np.ndarray,
    hx: np.ndarray | None = None,
    angle_rows: tuple[int, ...] = (),
) -> tuple[np.ndarray, np.ndarray]:
    """Dense EKF update (15b). Shapes: x (n,), P (n,n), z (m,), H (m,n), R (m,m).

    ``hx``: h(x) (default H x, the linear case); residual y = z - hx with the rows in
    ``angle_rows`` wrapped to (-pi, pi]. State theta wrapped afterwards.
    """
    if z.shape[0] == 0:
        return x.copy(), P.copy()
    y = z - (H @ x if hx is None else hx)  # y = z - h(x)
    for i in angle_rows:
        y[i] = math.remainder(y[i], 2.0 * math.pi)
    S = H @ P @ H.T + R  # S = H P H' + R
    K = np.linalg.solve(S, H @ P).T  # K = P H' S^-1  (S symmetric)
    x_new = x + K @ y  # x = x + K y
    x_new[TH] = math.remainder(x_new[TH], 2.0 * math.pi)
    I_KH = np.eye(x.shape[0]) - K @ H
    P_new = I_KH @ P @ I_KH.T + K @ R @ K.T  # Joseph form
    return x_new, 0.5 * (P_new + P_new.T)


def update_rows(x: np.ndarray, P: np.ndarray, rows: list[Row]) -> tuple[np.ndarray, np.ndarray]:
    """Sequential scalar updates, one per row, in place on copies of x and P.

    Each row's residual is re-evaluated after the previous rows as
    ``z - (hx + H_row (x - x_prior))`` (first order about the prior at which ``hx`` and
    the coefficients were computed), so for sparse linear rows with diagonal R the
    result equals the dense :func:`update` exactly. Angle residuals are wrapped.
    """
    x = x.copy()
    P = P.copy()
    x0 = x.copy()
    for r in rows:
        coeffs = r.coeffs
        if len(coeffs) == 1:
            j, c = coeffs[0]
            PHt = P[:, j] * c
            pred = r.hx + c * (x[j] - x0[j])
        else:
            PHt = np.zeros(x.shape[0])
            pred = r.hx
            for j, c in coeffs:
                PHt += c * P[:, j]
                pred += c * (x[j] - x0[j])
        S = r.var
        for j, c in coeffs:
            S += c * PHt[j]  # S = h P h' + r
        y = r.z - pred
        if r.angle:
            y = math.remainder(y, 2.0 * math.pi)
        K = PHt / S  # K = P h' / S
        x += K * y
        P -= np.outer(K, PHt)  # P = P - K h P
    x[TH] = math.remainder(x[TH], 2.0 * math.pi)
    return x, 0.5 * (P + P.T)


def nees(x_true: np.ndarray, x_est: np.ndarray, P: np.ndarray) -> float:
    """Normalised estimation error squared e' P^-1 e, theta error wrapped."""
    e = x_true - x_est
    e[TH] = math.remainder(e[TH], 2.0 * math.pi)
    return float(e @ np.linalg.solve(P, e))
