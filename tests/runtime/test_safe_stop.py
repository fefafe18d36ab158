"""Safe stop (graphnav/runtime/safety.py): a lost estimator stops the robot within one control
period, the run records why, and no controller ever drives on a NaN."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from graphnav import config
from graphnav.config.runtime import LostParams
from graphnav.core.measurements import StateEstimate
from graphnav.estimators import registry as backends
from graphnav.estimators.ekf import build_ekf
from graphnav.logs.runlog import read_npz
from graphnav.runtime.closed_loop import run_closed_loop
from graphnav.runtime.safety import SafeStop, position_std_m
from tests.conftest import CONFIGS

T_LOST_S = 2.0


class _ForcedLost:
    """The EKF, except that from T_LOST_S on its estimate is ``bad(est)``."""

    def __init__(self, cfg, bad):
        self._inner = build_ekf(cfg)
        self._bad = bad
        self.name = "forced"

    def feed(self, sample):
        self._inner.feed(sample)

    def estimate(self, t_s=None):
        est = self._inner.estimate(t_s)
        return self._bad(est) if est.t_s >= T_LOST_S else est

    def smoothed(self):
        return self._inner.smoothed()


def _huge_cov(est):
    return dataclasses.replace(est, P_pose=np.diag([4.0, 4.0, 0.1]))


def _nan(est):
    return dataclasses.replace(est, x_m=math.nan)


def _run(tmp_path, monkeypatch, bad, **lost):
    monkeypatch.setitem(backends.BACKENDS, "ekf", lambda cfg, calib=None: _ForcedLost(cfg, bad))
    cfg = config.load(CONFIGS / "default.toml")
    cfg = config.apply_overrides(
        cfg,
        ['vision.mode="ideal"', "run.closed_loop_max_s=4.0"]
        + [f"estimator.lost.{k}={v}" for k, v in lost.items()],
    )
    m = run_closed_loop(cfg, tmp_path, progress=False)
    cmd = read_npz(tmp_path / "command.npz")
    return cfg, m, cmd


@pytest.mark.parametrize(
    ("bad", "lost", "reason"),
    [
        (_huge_cov, {"max_position_std_m": 0.26}, "position std"),
        (_nan, {}, "non-finite estimate"),  # the NaN guard needs no configuration
    ],
)
def test_forced_lost_estimator_stops_the_robot_within_one_control_period(
    tmp_path, monkeypatch, bad, lost, reason
):
    cfg, m, cmd = _run(tmp_path, monkeypatch, bad, **lost)
    period = 1.0 / cfg.controller.rate_hz
    stop = m["safe_stop"]
    assert stop is not None and reason in stop["reason"]
    assert T_LOST_S <= stop["t_s"] <= T_LOST_S + period + 1e-9
    t, v, w = cmd["t_s"], cmd["v_mps"], cmd["omega_radps"]
    before = t < T_LOST_S - 1e-9
    assert np.any(v[before] != 0.0)  # it was driving
    after = t >= stop["t_s"] - 1e-9
    assert np.all(v[after] == 0.0) and np.all(w[after] == 0.0)
    assert np.all(np.isfinite(v)) and np.all(np.isfinite(w))
    meta = json.loads((tmp_path / "meta.json").read_text())
    assert meta["extra"]["safe_stop"]["reason"] == stop["reason"]


def test_no_safe_stop_when_nothing_is_wrong(tmp_path, monkeypatch):
    _, m, cmd = _run(tmp_path, monkeypatch, lambda est: est, max_position_std_m=0.26)
    assert m["safe_stop"] is None
    assert np.any(cmd["v_mps"][-10:] != 0.0)


def _est(P=None, **kw):
    base = dict(t_s=0.0, x_m=0.0, y_m=0.0, theta_rad=0.0, v_mps=0.0, omega_radps=0.0,
                gyro_bias_radps=0.0, d_star_m=2.22)  # fmt: skip
    base.update(kw)
    return StateEstimate(**base, P_pose=np.eye(3) * 0.01 if P is None else P)


def test_lost_tests_and_latch():
    s = SafeStop(LostParams(max_position_std_m=0.5, max_consecutive_rejections=3))
    assert not s.check(0.0, _est())
    for _ in range(2):
        s.sample_outcome(False)
    s.sample_outcome(True)  # the run of rejections is broken
    s.sample_outcome(False)
    assert not s.check(0.1, _est())
    for _ in range(2):  # 1 + 2 = 3 in a row
        s.sample_outcome(False)
    assert s.check(0.2, _est()) and "3 consecutive rejected" in s.reason
    assert s.check(0.3, _est())  # latched
    assert s.record() == {"t_s": 0.2, "reason": s.reason}


def test_position_std_is_the_largest_axis():
    P = np.array([[0.09, 0.0, 0.0], [0.0, 0.01, 0.0], [0.0, 0.0, 1.0]])
    assert position_std_m(_est(P)) == pytest.approx(0.3)
    R = np.array([[math.cos(0.5), -math.sin(0.5)], [math.sin(0.5), math.cos(0.5)]])
    P[:2, :2] = R @ P[:2, :2] @ R.T
    assert position_std_m(_est(P)) == pytest.approx(0.3)
    assert math.isnan(position_std_m(_est(np.full((3, 3), np.nan))))
