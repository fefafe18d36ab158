"""Accuracy, consistency and latency metrics (pure functions on arrays).

The evaluation protocol (docs/design/runtime.md, "Metrics"): per run, the RMS of the x,
y, theta and L2 (Euclidean) position errors of the estimate against ground truth;
percentages are RMS / distance travelled and RMS / total rotation.

Association: each estimate is paired with the ground-truth sample nearest in time
(within ``max_diff_s``), the same rule as evo's ``sync.associate_trajectories``, so
that the figures here agree with ``evo_ape`` on the TUM files this project writes
(no alignment: both trajectories are in the world frame).
"""

from __future__ import annotations

import contextlib
import math
from dataclasses import dataclass

import numpy as np
from scipy import stats

__all__ = [
    "PoseErrors",
    "accuracy_summary",
    "after_first_circuit",
    "associate",
    "chi2_band",
    "distance_travelled_m",
    "latency_stats_us",
    "nees",
    "pose_errors",
    "rms",
    "total_rotation_deg",
    "wrap",
]


def wrap(a: np.ndarray) -> np.ndarray:
    """Wrap angles to (-pi, pi]."""
    w = np.remainder(a + np.pi, 2 * np.pi) - np.pi
    return np.where(w == -np.pi, np.pi, w)


def associate(t_ref_s: np.ndarray, t_est_s: np.ndarray, max_diff_s: float) -> tuple:
    """Indices (i_ref, i_est) pairing each estimate with the nearest reference stamp.

    Mirrors evo's association: for every estimate stamp the closest reference stamp
    is taken if it is within ``max_diff_s``.
    """
    t_ref_s = np.asarray(t_ref_s, dtype=float)
    t_est_s = np.asarray(t_est_s, dtype=float)
    if t_ref_s.size == 0 or t_est_s.size == 0:
        return np.zeros(0, dtype=int), np.zeros(0, dtype=int)
    j = np.searchsorted(t_ref_s, t_est_s)
    j0 = np.clip(j - 1, 0, t_ref_s.size - 1)
    j1 = np.clip(j, 0, t_ref_s.size - 1)
    pick = np.where(np.abs(t_ref_s[j1] - t_est_s) < np.abs(t_ref_s[j0] - t_est_s), j1, j0)
    ok = np.abs(t_ref_s[pick] - t_est_s) <= max_diff_s
    return pick[ok], np.nonzero(ok)[0]


@dataclass(frozen=True)
class PoseErrors:
    """Per-sample errors estimate - truth, world frame: metres and radians."""

    t_s: np.ndarray
    ex_m: np.ndarray
    ey_m: np.ndarray
    etheta_rad: np.ndarray

    @property
    def l2_m(self) -> np.ndarray:
        return np.hypot(self.ex_m, self.ey_m)


def pose_errors(truth: np.ndarray, est: np.ndarray, max_diff_s: float) -> PoseErrors:
    """Errors of ``est`` against ``truth``; both (N, 4) arrays [t_s, x_m, y_m, theta_rad]."""
    i_ref, i_est = associate(truth[:, 0], est[:, 0], max_diff_s)
    tr, es = truth[i_ref], est[i_est]
    return PoseErrors(
        t_s=es[:, 0],
        ex_m=es[:, 1] - tr[:, 1],
        ey_m=es[:, 2] - tr[:, 2],
        etheta_rad=wrap(es[:, 3] - tr[:, 3]),
    )


def rms(a: np.ndarray) -> float:
    a = np.asarray(a, dtype=float)
    return float(np.sqrt(np.mean(a**2))) if a.size else float("nan")


def after_first_circuit(s_m: np.ndarray, lap_length_m: float) -> np.ndarray:
    """Mask of the control ticks after the first circuit of a closed path: the virtual
    target's arclength ``s_m`` [m] (monotone over laps) at least one lap
    (``lap_length_m``) past its FIRST value, since the run starts wherever the robot
    projects onto the path (docs/design/runtime.md, "Metrics")."""
    s = np.asarray(s_m, dtype=float)
    if s.size == 0:
        return np.zeros(0, dtype=bool)
    return s >= s[0] + float(lap_length_m)


def distance_travelled_m(truth: np.ndarray) -> float:
    """Path length of the true trajectory (N, >=3) [t, x, y, ...]."""
    return float(np.sum(np.hypot(np.diff(truth[:, 1]), np.diff(truth[:, 2]))))


def total_rotation_deg(truth: np.ndarray) -> float:
    """Total absolute rotation of the true trajectory, degrees."""
    return float(np.degrees(np.sum(np.abs(wrap(np.diff(truth[:, 3]))))))


def nees(errors: np.ndarray, covariances: np.ndarray) -> np.ndarray:
    """Normalised estimation error squared e^T P^-1 e per sample.

    ``errors`` (N, k), ``covariances`` (N, k, k); samples with a non-finite or
    singular covariance give NaN.
    """
    errors = np.asarray(errors, dtype=float)
    covariances = np.asarray(covariances, dtype=float)
    out = np.full(errors.shape[0], np.nan)
    ok = np.all(np.isfinite(covariances.reshape(errors.shape[0], -1)), axis=1)
    if ok.all() and errors.shape[0] > 0:
        # One batched LAPACK solve (the same gesv per sample as the loop below); if some
        # covariance is singular, fall through to the loop: NaN for those samples.
        with contextlib.suppress(np.linalg.LinAlgError):
            x = np.linalg.solve(covariances, errors[..., None])[..., 0]
            return np.einsum("ij,ij->i", errors, x)
    for i, (e, P) in enumerate(zip(errors, covariances)):
        if not np.all(np.isfinite(P)):
            continue
        try:
            out[i] = float(e @ np.linalg.solve(P, e))
        except np.linalg.LinAlgError:
            continue
    return out


def chi2_band(dof: int, n_runs: int = 1, confidence: float = 0.95) -> tuple[float, float]:
    """Two-sided band of the average NEES over ``n_runs`` independent runs."""
    lo = stats.chi2.ppf((1 - confidence) / 2, dof * n_runs) / n_runs
    hi = stats.chi2.ppf(1 - (1 - confidence) / 2, dof * n_runs) / n_runs
    return float(lo), float(hi)


def latency_stats_us(latencies_s: np.ndarray) -> dict[str, float]:
    """Median, p95, p99 and max of per-update latencies, in microseconds."""
    lat = np.asarray(latencies_s, dtype=float) * 1e6
    if lat.size == 0:
        return {"median": math.nan, "p95": math.nan, "p99": math.nan, "max": math.nan, "n": 0}
    return {
        "median": float(np.median(lat)),
        "p95": float(np.percentile(lat, 95)),
        "p99": float(np.percentile(lat, 99)),
        "max": float(np.max(lat)),
        "n": int(lat.size),
    }


def accuracy_summary(truth: np.ndarray, est: np.ndarray, max_diff_s: float) -> dict[str, float]:
    """The per-run figures of Tables I/II for one estimate trajectory."""
    err = pose_errors(truth, est, max_diff_s)
    dist = distance_travelled_m(truth)
    rot = total_rotation_deg(truth)
    rms_l2 = rms(err.l2_m)
    rms_theta_deg = math.degrees(rms(err.etheta_rad))
    return {
        "rms_x_m": rms(err.ex_m),
        "rms_y_m": rms(err.ey_m),
        "rms_l2_m": rms_l2,
        "rms_theta_deg": rms_theta_deg,
        "distance_m": dist,
        "rotation_deg": rot,
        "pct_l2_of_distance": 100.0 * rms_l2 / dist if dist > 0 else math.nan,
        "pct_theta_of_rotation": 100.0 * rms_theta_deg / rot if rot > 0 else math.nan,
        "n_associated": int(err.t_s.size),
    }
