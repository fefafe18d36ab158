"""Local executor: worker processes are reused, and reuse never changes a run."""

from __future__ import annotations

import json

from graphnav import config
from graphnav.evaluation.executor import RunTask, run_tasks
from tests.conftest import CONFIGS


def _cfg(seconds: float) -> config.Config:
    cfg = config.load(CONFIGS / "lab_realistic.toml")
    return config.apply_overrides(cfg, [f"run.closed_loop_max_s={seconds}"])


def test_a_reused_worker_reproduces_a_run_bit_for_bit(tmp_path, monkeypatch) -> None:
    monkeypatch.setenv("GRAPHNAV_KILL_SEEDS", "ekf:5")
    cfg = _cfg(1.0)
    tasks = [
        RunTask(cfg, "ekf", 3, tmp_path / "a3"),
        RunTask(cfg, "ekf", 4, tmp_path / "a4"),
        RunTask(cfg, "ekf", 5, tmp_path / "killed"),  # its worker dies: replaced
        RunTask(cfg, "ekf", 3, tmp_path / "b3"),
    ]
    out = {o.run_dir.name: o for o in run_tasks(tasks, jobs=1, progress=False)}
    assert out["a3"].ok and out["a4"].ok and out["b3"].ok
    assert not out["killed"].ok and "exit code 9" in out["killed"].error
    # a3 and a4 ran in one worker; b3 in the replacement, after the kill
    assert out["a3"].worker == out["a4"].worker != out["b3"].worker
    first = json.loads((tmp_path / "a3" / "metrics.json").read_text())
    again = json.loads((tmp_path / "b3" / "metrics.json").read_text())
    for key in ("rms_l2_m", "rms_theta_deg", "duration_s"):
        assert first[key] == again[key]
    assert (tmp_path / "a3" / "estimate.npz").read_bytes() == (
        tmp_path / "b3" / "estimate.npz"
    ).read_bytes()


def test_a_worker_runs_on_after_a_task_raises(tmp_path, monkeypatch) -> None:
    monkeypatch.setenv("GRAPHNAV_FAIL_SEEDS", "ekf:1")
    cfg = _cfg(0.5)
    tasks = [RunTask(cfg, "ekf", 1, tmp_path / "f1"), RunTask(cfg, "ekf", 2, tmp_path / "ok2")]
    out = {o.run_dir.name: o for o in run_tasks(tasks, jobs=1, progress=False)}
    assert not out["f1"].ok and "injected failure" in out["f1"].error
    assert out["ok2"].ok
    assert out["f1"].worker == out["ok2"].worker
