"""Alignment of an estimated trajectory to its truth before the accuracy metrics
(``[evaluation] align``, graphnav/config/evaluation.py); pure numpy.

An :class:`Alignment` is a planar rigid transform T_truth_est = (R(yaw), t) applied to
the estimate: p' = R p + t, theta' = theta + yaw. :func:`fit_alignment` chooses it:
"none" the identity; "first_pose" T_truth(0) T_est(0)^-1 on the first associated pair
(evo's ``--align_origin``); "se2" the least-squares fit over every associated position
(:func:`umeyama_se2`: Umeyama's method without scale in the plane, the figure of
``evo_ape --align --project_to_plane xy``). :func:`interpolate_positions` associates
a position-only truth (GPS) by time: the truth interpolated linearly at each estimate
stamp, only between two fixes at most ``max_gap_s`` apart. The rationale and the
agreement with evo: docs/design/identify.md "Aligned evaluation".
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["Alignment", "fit_alignment", "interpolate_positions", "umeyama_se2"]


@dataclass(frozen=True)
class Alignment:
    """T_truth_est: ``kind`` ("none" | "first_pose" | "se2"), ``yaw_rad`` and the
    translation (``x_m``, ``y_m``) [m], truth frame."""

    kind: str
    yaw_rad: float = 0.0
    x_m: float = 0.0
    y_m: float = 0.0

    @property
    def R(self) -> np.ndarray:
        """The 2x2 rotation R(yaw)."""
        c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        return np.array([[c, -s], [s, c]])

    def apply(self, traj: np.ndarray) -> np.ndarray:
        """(N, >=3) [t, x, y, (theta)] in the estimate's frame -> the truth's (a copy;
        theta, when given, rotated by yaw and left unwrapped)."""
        out = np.array(traj, dtype=float, copy=True)
        if self.kind == "none":
            return out
        out[:, 1:3] = out[:, 1:3] @ self.R.T + np.array([self.x_m, self.y_m])
        if out.shape[1] > 3:
            out[:, 3] = out[:, 3] + self.yaw_rad
        return out

    def as_dict(self, truth: str) -> dict:
        """metrics.json's ``alignment``: kind, the truth stream used and the transform."""
        return {"kind": self.kind, "truth": truth, "yaw_rad": self.yaw_rad,
                "x_m": self.x_m, "y_m": self.y_m}  # fmt: skip


def umeyama_se2(src_xy: np.ndarray, dst_xy: np.ndarray) -> tuple[float, np.ndarray]:
    """(yaw [rad], t (2,) [m]) minimising sum |dst - (R(yaw) src + t)|^2 over (N, 2)
    point pairs, N >= 2: Umeyama (1991) eqs. (38)-(42) with c = 1 in 2D (the SVD of
    the cross-covariance, its sign fixed so that det R = +1)."""
    src, dst = np.asarray(src_xy, dtype=float), np.asarray(dst_xy, dtype=float)
    if src.shape != dst.shape or src.ndim != 2 or src.shape[1] != 2 or src.shape[0] < 2:
        raise ValueError(
            f"umeyama_se2: need two (N, 2) arrays with N >= 2, got {src.shape}, {dst.shape}"
        )
    mu_s, mu_d = src.mean(axis=0), dst.mean(axis=0)
    sigma = (dst - mu_d).T @ (src - mu_s) / src.shape[0]
    U, _, Vt = np.linalg.svd(sigma)
    S = np.diag([1.0, np.sign(np.linalg.det(U) * np.linalg.det(Vt)) or 1.0])
    R = U @ S @ Vt
    return math.atan2(R[1, 0], R[0, 0]), mu_d - R @ mu_s


def fit_alignment(kind: str, est: np.ndarray, truth: np.ndarray) -> Alignment:
    """The :class:`Alignment` of ``kind`` from associated rows (same length, row i of
    ``est`` paired with row i of ``truth``), each (N, >=3) [t, x, y, (theta)];
    "first_pose" needs the truth's theta (column 3), ValueError otherwise."""
    if kind == "none":
        return Alignment("none")
    if est.shape[0] == 0:
        raise ValueError(f"align = {kind!r}: no estimate associated with the truth")
    if kind == "first_pose":
        if truth.shape[1] < 4 or not np.isfinite(truth[0, 3]):
            raise ValueError("align = 'first_pose' needs the truth's heading (use 'se2')")
        yaw = float(truth[0, 3] - est[0, 3])
        c, s = math.cos(yaw), math.sin(yaw)
        x0, y0 = est[0, 1], est[0, 2]
        return Alignment(kind, yaw, float(truth[0, 1] - (c * x0 - s * y0)),
                         float(truth[0, 2] - (s * x0 + c * y0)))  # fmt: skip
    if kind == "se2":
        yaw, t = umeyama_se2(est[:, 1:3], truth[:, 1:3])
        return Alignment(kind, yaw, float(t[0]), float(t[1]))
    raise ValueError(f"align: expected 'none', 'first_pose' or 'se2', got {kind!r}")


def interpolate_positions(
    t_truth_s: np.ndarray, xy_truth_m: np.ndarray, t_query_s: np.ndarray, max_gap_s: float
) -> tuple[np.ndarray, np.ndarray]:
    """(indices of the queries that have a truth, (M, 2) truth positions there):
    linear interpolation between the two fixes around each query stamp, used only
    when they are at most ``max_gap_s`` apart (a query on a fix's stamp always is)."""
    t = np.asarray(t_truth_s, dtype=float)
    q = np.asarray(t_query_s, dtype=float)
    if t.size == 0 or q.size == 0:
        return np.zeros(0, dtype=int), np.zeros((0, 2))
    j = np.searchsorted(t, q, side="right")
    inside = (q >= t[0]) & (q <= t[-1])
    j0, j1 = np.clip(j - 1, 0, t.size - 1), np.clip(j, 0, t.size - 1)
    exact = inside & (t[j0] == q)
    ok = exact | (inside & (t[j1] - t[j0] <= max_gap_s))
    idx = np.flatnonzero(ok)
    xy = np.column_stack([np.interp(q[idx], t, xy_truth_m[:, k]) for k in (0, 1)])
    return idx, xy
