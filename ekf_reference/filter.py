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

__all__ = ["nees", "predict", "update", "update_rows", "update_rows_inplace"]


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
    """Sequential scalar updates, one per row; returns new (x, P) (inputs untouched).

    Each row's residual is re-evaluated after the previous rows as
    ``z - (hx + H_row (x - x_prior))`` (first order about the prior at which ``hx`` and
    the coefficients were computed), so for sparse linear rows with diagonal R the
    result equals the dense :func:`update` exactly. Angle residuals are wrapped.
    """
    x_new, P_new = x.copy(), P.copy()
    update_rows_inplace(x_new, P_new, rows, x)
    return x_new, P_new


def update_rows_inplace(x: np.ndarray, P: np.ndarray, rows: list[Row], x_prior: np.ndarray) -> None:
    """:func:`update_rows` writing into ``x`` and ``P``.

    ``x_prior``: the prior state the rows were linearised at, a different array from
    ``x`` (read only). P stays bitwise symmetric: the correction is
    outer(P h', P h') * (1 / S), and P h' is taken as row j of the symmetric P.
    """
    # scalars as Python floats (.item): the same IEEE arithmetic as numpy's, cheaper
    first = True
    for r in rows:
        coeffs = r.coeffs
        if len(coeffs) == 1:
            j, c = coeffs[0]
            # P h' (row j of the symmetric P; a view: the update of P below reads it
            # whole before it writes, and nothing reads it after)
            PHt = P[j] if c == 1.0 else P[j] * c
            S = r.var + c * PHt.item(j)  # S = h P h' + r
            pred = r.hx if first else r.hx + c * (x.item(j) - x_prior.item(j))
        else:
            PHt = np.zeros(x.shape[0])
            pred = r.hx
            for j, c in coeffs:
                PHt += c * P[j]
                if not first:
                    pred += c * (x.item(j) - x_prior.item(j))
            S = r.var
            for j, c in coeffs:
                S += c * PHt.item(j)
        y = r.z - pred  # y = z - h(x)
        if r.angle:
            y = math.remainder(y, 2.0 * math.pi)
        inv_s = 1.0 / S if S != 0.0 else math.copysign(math.inf, S)  # as numpy's 1 / 0
        x += PHt * (y * inv_s)  # x = x + K y,  K = P h' / S
        P -= (PHt[:, None] * PHt) * inv_s  # P = P - K h P
        first = False
    x[TH] = math.remainder(x.item(TH), 2.0 * math.pi)


def nees(x_true: np.ndarray, x_est: np.ndarray, P: np.ndarray) -> float:
    """Normalised estimation error squared e' P^-1 e, theta error wrapped."""
    e = x_true - x_est
    e[TH] = math.remainder(e[TH], 2.0 * math.pi)
    return float(e @ np.linalg.solve(P, e))
