"""experiments/theta_gap.py: the lag finder and the heading error under a truth shift."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from experiments.theta_gap import estimate_lag_s, rms_deg, run_errors


def _write_tum(path: Path, t: np.ndarray, x: np.ndarray, y: np.ndarray, yaw: np.ndarray) -> None:
    rows = np.column_stack(
        [
            t,
            x,
            y,
            np.zeros_like(t),
            np.zeros_like(t),
            np.zeros_like(t),
            np.sin(yaw / 2),
            np.cos(yaw / 2),
        ]
    )
    np.savetxt(path, rows)


def _run(tmp_path: Path, lag_s: float) -> Path:
    """Truth: a turn at 0.3 rad/s + a slow sine; estimate = truth delayed by lag_s."""

    def pose(t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        yaw = 0.3 * t + 0.5 * np.sin(0.7 * t)
        return 0.15 * np.cos(yaw), 0.15 * np.sin(yaw), yaw

    tg = np.arange(0.0, 40.0, 0.01)
    _write_tum(tmp_path / "groundtruth.tum", tg, *pose(tg))
    te = np.arange(1.0, 39.0, 1.0 / 30.0)
    _write_tum(tmp_path / "estimate.tum", te, *pose(te - lag_s))
    return tmp_path


def test_lag_found(tmp_path: Path) -> None:
    run = _run(tmp_path, 0.12)
    assert math.isclose(estimate_lag_s(run), -0.12, abs_tol=0.006)
    # compared at the right time the heading error vanishes; at dt = 0 it is omega * lag
    assert rms_deg(run_errors(run, -0.12)[1]) < 0.01
    e0 = rms_deg(run_errors(run, 0.0)[1])
    assert 0.5 < e0 < 4.0


def test_no_lag(tmp_path: Path) -> None:
    run = _run(tmp_path, 0.0)
    assert abs(estimate_lag_s(run)) < 0.006
    assert rms_deg(run_errors(run, 0.0)[1]) < 1e-3  # linear interpolation of the 100 Hz truth
