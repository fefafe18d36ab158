"""Data behind the comparison figures: loading run folders and the "average path".

Input is one ``graphnav compare`` run folder ``DIR/runs/<backend>/<seed>/`` (see
:mod:`graphnav.evaluation.figures`). :func:`load_run` reads it into column dicts (rows of estimate
and truth paired by ``t_s``); :func:`average_path` averages runs sample by sample;
:func:`circular_mean`, :func:`unwrap_nan`, :func:`unwrap_like`, :func:`rms_finite` and
:func:`wrap_pi` are the array helpers the figures use. Pure numpy: no matplotlib, so
:mod:`graphnav.evaluation.report` can share :func:`average_path` without a plotting import.
Angles in radians, positions in metres (world frame = initial robot pose), time in s.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from graphnav.core.errors import UserError
from graphnav.logs.runlog import RunLogError, read_npz

__all__ = [
    "Columns",
    "average_path",
    "circular_mean",
    "load_run",
    "rms_finite",
    "unwrap_like",
    "unwrap_nan",
    "wrap_pi",
]

Columns = dict[str, np.ndarray]

_TIME_TOL_S = 1e-6  # estimate and truth rows are paired when their stamps agree this well


# --------------------------------------------------------------------------- loading


def _read_npz(path: Path) -> Columns:
    """All arrays of an ``.npz`` file as a dict; a UserError naming the file."""
    try:
        return {k: np.asarray(v) for k, v in read_npz(path).items()}
    except FileNotFoundError as exc:
        raise UserError(f"{path}: no such file") from exc
    except RunLogError as exc:
        raise UserError(str(exc)) from exc


def _require(cols: Columns, names: Sequence[str], path: Path) -> None:
    missing = [n for n in names if n not in cols]
    if missing:
        raise UserError(f"{path}: missing column(s) {', '.join(missing)}")
    n = {cols[k].shape[0] for k in names}
    if len(n) > 1:
        raise UserError(f"{path}: columns {', '.join(names)} differ in length ({sorted(n)})")


_POSE_COLS = ("t_s", "x_m", "y_m", "theta_rad", "v_mps", "omega_radps")


def _align(est: Columns, truth: Columns) -> tuple[Columns, Columns]:
    """Keep the rows of ``est`` and ``truth`` whose ``t_s`` agree (within 1 us).

    The two files normally hold the same control ticks row for row; a replay may
    lack truth for the first tick(s), so rows are paired by time stamp.
    """
    te, tt = est["t_s"], truth["t_s"]
    if te.shape == tt.shape and np.allclose(te, tt, atol=_TIME_TOL_S, rtol=0.0):
        return est, truth
    j = np.clip(np.searchsorted(tt, te), 0, max(tt.size - 1, 0))
    jm = np.clip(j - 1, 0, max(tt.size - 1, 0))
    if tt.size == 0:
        keep = np.zeros(te.size, dtype=bool)
        pick = np.zeros(0, dtype=int)
    else:
        pick = np.where(np.abs(tt[j] - te) <= np.abs(tt[jm] - te), j, jm)
        keep = np.abs(tt[pick] - te) <= _TIME_TOL_S
    n_e = est["t_s"].shape[0]
    n_t = truth["t_s"].shape[0]
    e2 = {k: v[keep] if v.shape[:1] == (n_e,) else v for k, v in est.items()}
    t2 = {k: v[pick[keep]] if v.shape[:1] == (n_t,) else v for k, v in truth.items()}
    return e2, t2


def load_run(run_dir: Path) -> dict:
    """One run folder as a dict (what the ``fig_*`` helpers and :func:`average_path` take).

    Keys: ``dir`` (Path); ``estimate`` and ``truth`` (column dicts, rows paired by
    ``t_s``, see ``estimate.npz`` / ``truth_at_control.npz``); ``path_xy_m`` ((M, 2)
    intended path, m, or None); ``metrics`` (dict, {} when absent); ``latency_s``
    (1-D array of per-update latencies in s, or None when ``latency.npz`` is absent).
    Raises :class:`UserError` naming the file when a required file or column is missing.
    """
    run_dir = Path(run_dir)
    est_path, truth_path = run_dir / "estimate.npz", run_dir / "truth_at_control.npz"
    est = _read_npz(est_path)
    truth = _read_npz(truth_path)
    _require(est, _POSE_COLS, est_path)
    _require(truth, _POSE_COLS, truth_path)
    est, truth = _align(est, truth)
    path_xy = None
    if (run_dir / "path.npz").exists():
        p = _read_npz(run_dir / "path.npz")
        if "xy_m" not in p or p["xy_m"].ndim != 2 or p["xy_m"].shape[1] != 2:
            raise UserError(f"{run_dir / 'path.npz'}: expected column xy_m of shape (M, 2)")
        path_xy = np.asarray(p["xy_m"], dtype=float)
    metrics: dict = {}
    if (run_dir / "metrics.json").exists():
        try:
            metrics = json.loads((run_dir / "metrics.json").read_text())
        except json.JSONDecodeError as exc:
            raise UserError(f"{run_dir / 'metrics.json'}: not valid JSON ({exc})") from exc
    latency = None
    if (run_dir / "latency.npz").exists():
        lat = _read_npz(run_dir / "latency.npz")
        if "latency_s" not in lat:
            raise UserError(f"{run_dir / 'latency.npz'}: missing column latency_s")
        latency = np.asarray(lat["latency_s"], dtype=float).ravel()
    return {
        "dir": run_dir,
        "estimate": est,
        "truth": truth,
        "path_xy_m": path_xy,
        "metrics": metrics,
        "latency_s": latency,
    }


# --------------------------------------------------------------------------- maths


def circular_mean(angles_rad: np.ndarray, axis: int = 0) -> np.ndarray:
    """atan2(mean sin, mean cos) along ``axis``, wrapped to (-pi, pi]."""
    a = np.asarray(angles_rad, dtype=float)
    m = np.arctan2(np.mean(np.sin(a), axis=axis), np.mean(np.cos(a), axis=axis))
    return np.where(m == -np.pi, np.pi, m)


def unwrap_nan(angles_rad: np.ndarray) -> np.ndarray:
    """``np.unwrap`` over the finite entries only (NaNs stay NaN and do not spread)."""
    a = np.asarray(angles_rad, dtype=float).copy()
    ok = np.isfinite(a)
    a[ok] = np.unwrap(a[ok])
    return a


def unwrap_like(est_rad: np.ndarray, truth_unwrapped_rad: np.ndarray) -> np.ndarray:
    """Unwrap ``est_rad`` and shift it by 2 pi k to start next to the unwrapped truth."""
    e = unwrap_nan(est_rad)
    both = np.isfinite(e) & np.isfinite(truth_unwrapped_rad)
    if np.any(both):
        i = int(np.argmax(both))
        e = e - 2 * np.pi * np.round((e[i] - truth_unwrapped_rad[i]) / (2 * np.pi))
    return e


def _is_angle(name: str) -> bool:
    return name.endswith("_rad")


def _average_columns(cols: Sequence[Columns], n: int) -> Columns:
    keys = [k for k in cols[0] if all(k in c for c in cols)]
    out: Columns = {}
    for k in keys:
        arrs = [np.asarray(c[k]) for c in cols]
        if any(a.ndim != 1 or a.dtype.kind not in "biuf" for a in arrs):
            continue  # P_pose (N, 3, 3), strings: not averaged
        stack = np.stack([a[:n].astype(float) for a in arrs])
        out[k] = circular_mean(stack, axis=0) if _is_angle(k) else np.mean(stack, axis=0)
    return out


def average_path(runs: Sequence[Mapping]) -> dict:
    """The "average path" of the paper (Figs. 10, 11, 17, 18; Tables I, II).

    ``runs``: dicts with ``estimate`` and ``truth`` column dicts (as from
    :func:`load_run`). Runs are averaged sample by sample (row i with row i; all runs
    are truncated to the shortest), estimate and truth separately. Columns whose name
    ends in ``_rad`` (``theta_rad``) take the circular mean atan2(mean sin, mean cos),
    wrapped to (-pi, pi], so headings near +-pi average correctly; other 1-D numeric
    columns take the arithmetic mean (a boolean such as ``reduced`` becomes the
    fraction of runs); columns that are not 1-D numeric (``P_pose``) are dropped.

    Returns ``{"estimate": Columns, "truth": Columns, "n_runs": int, "n_samples": int}``.
    """
    if not runs:
        raise ValueError("average_path: no runs given")
    for i, r in enumerate(runs):
        for part in ("estimate", "truth"):
            if part not in r or "t_s" not in r[part]:
                raise ValueError(f"average_path: run {i} has no {part}['t_s']")
    n = min(min(r["estimate"]["t_s"].shape[0], r["truth"]["t_s"].shape[0]) for r in runs)
    return {
        "estimate": _average_columns([r["estimate"] for r in runs], n),
        "truth": _average_columns([r["truth"] for r in runs], n),
        "n_runs": len(runs),
        "n_samples": int(n),
    }


def rms_finite(a: np.ndarray) -> float:
    """Root mean square over the finite entries of ``a``; NaN if there are none."""
    a = np.asarray(a, dtype=float)
    a = a[np.isfinite(a)]
    return float(np.sqrt(np.mean(a**2))) if a.size else float("nan")


def wrap_pi(a: np.ndarray) -> np.ndarray:
    """Angles [rad] wrapped to [-pi, pi] via exp(i a) (as drawn in the error panels)."""
    return np.angle(np.exp(1j * np.asarray(a, dtype=float)))
