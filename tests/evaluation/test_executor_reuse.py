"""Local executor: worker processes are reused, and reuse never changes a run."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from graphnav import config
from graphnav.evaluation.executor import RunTask, run_tasks
from tests.conftest import CONFIGS
from tests.evaluation.faulty_task import failing, killing


def _cfg(seconds: float) -> config.Config:
    cfg = config.load(CONFIGS / "lab_realistic.toml")
    return config.apply_overrides(cfg, [f"run.closed_loop_max_s={seconds}"])


def test_a_reused_worker_reproduces_a_run_bit_for_bit(tmp_path) -> None:
    cfg = _cfg(1.0)
    tasks = [
        RunTask(cfg, "ekf", 3, tmp_path / "a3"),
        RunTask(cfg, "ekf", 4, tmp_path / "a4"),
        RunTask(cfg, "ekf", 5, tmp_path / "killed"),  # its worker dies: replaced
        RunTask(cfg, "ekf", 3, tmp_path / "b3"),
    ]
    task = killing(("ekf", 5))
    out = {o.run_dir.name: o for o in run_tasks(tasks, jobs=1, progress=False, task=task)}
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


def test_a_worker_runs_on_after_a_task_raises(tmp_path) -> None:
    cfg = _cfg(0.5)
    tasks = [RunTask(cfg, "ekf", 1, tmp_path / "f1"), RunTask(cfg, "ekf", 2, tmp_path / "ok2")]
    task = failing(("ekf", 1))
    out = {o.run_dir.name: o for o in run_tasks(tasks, jobs=1, progress=False, task=task)}
    assert not out["f1"].ok and "injected failure" in out["f1"].error
    assert out["ok2"].ok
    assert out["f1"].worker == out["ok2"].worker


def _spawned_children(pid: int) -> list[int]:
    """Worker processes (multiprocessing "spawn" children, not its resource tracker)."""
    out = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
            cmd = (entry / "cmdline").read_bytes().decode(errors="replace")
        except OSError:
            continue
        ppid = int(stat.rsplit(")", 1)[1].split()[1])
        if ppid == pid and "spawn_main" in cmd and "resource_tracker" not in cmd:
            out.append(int(entry.name))
    return out


def test_sigterm_to_the_experiment_stops_its_busy_workers(tmp_path) -> None:
    cmd = [
        sys.executable, "-m", "graphnav.cli", "compare", str(CONFIGS / "paper_known_depth.toml"),
        "--runs", "2", "--backend", "ekf", "--jobs", "2", "--out", str(tmp_path / "out"),
        "--quiet", "--set", "run.closed_loop_max_s=60",
    ]  # fmt: skip
    env = {**os.environ, "RERUN_TELEMETRY_ENABLED": "false"}
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 120
    workers: list[int] = []
    while time.monotonic() < deadline and len(workers) < 2:
        time.sleep(0.5)
        workers = _spawned_children(proc.pid)
    assert len(workers) == 2, "the workers did not start"
    # both busy: their run folders exist once a task is sent
    while time.monotonic() < deadline and not all(
        (tmp_path / "out" / "runs" / "ekf" / s).exists() for s in ("0", "1")
    ):
        time.sleep(0.2)
    time.sleep(2.0)
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=60) == 143
    for pid in workers:
        gone_by = time.monotonic() + 15
        while time.monotonic() < gone_by and Path(f"/proc/{pid}").exists():
            time.sleep(0.2)
        assert not Path(f"/proc/{pid}").exists(), f"worker {pid} outlived the experiment"


def test_worker_cv_threads_share_the_cores() -> None:
    from graphnav.evaluation.executor import worker_cv_threads

    assert worker_cv_threads(1, 2) == 2
    assert worker_cv_threads(2, 2) == 1
    assert worker_cv_threads(3, 2) == 1
    assert worker_cv_threads(2, 8) == 4
    assert worker_cv_threads(0, None) >= 1


def test_a_run_does_not_depend_on_the_workers_opencv_threads(tmp_path) -> None:
    """jobs=1 gives the worker every core's OpenCV thread, jobs=2 one each: the same run
    (real vision on the realistic lab) writes the same estimates and vision samples."""
    cfg = _cfg(1.5)
    one = run_tasks([RunTask(cfg, "ekf", 7, tmp_path / "one")], jobs=1, progress=False)
    two = run_tasks(
        [RunTask(cfg, "ekf", 7, tmp_path / "two"), RunTask(cfg, "ekf", 8, tmp_path / "other")],
        jobs=2, progress=False,
    )  # fmt: skip
    assert all(o.ok for o in one + two)
    for name in ("estimate.npz", "vision.npz"):
        assert (tmp_path / "one" / name).read_bytes() == (tmp_path / "two" / name).read_bytes()


def test_a_pool_worker_sets_its_opencv_threads() -> None:
    import multiprocessing as mp

    import cv2

    from graphnav.evaluation.executor import pool_worker

    before = cv2.getNumThreads()
    parent, child = mp.Pipe()
    parent.send(None)  # no task: the worker sets up and returns
    try:
        pool_worker(child, 1)
        assert cv2.getNumThreads() == 1
    finally:
        cv2.setNumThreads(before)
