"""Ctrl-C on `graphnav compare`: exit 130, no process left, a partial report."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.conftest import CONFIGS, REPO


def _children(pid: int) -> set[int]:
    out = set()
    for task in Path(f"/proc/{pid}/task").glob("*"):
        with contextlib.suppress(OSError):
            out |= {int(c) for c in (task / "children").read_text().split()}
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0]
    except OSError:
        return False
    return state != "Z"


def _sigint_default() -> None:
    # A shell without job control (nohup, `cmd &`, some CI runners) starts background
    # commands with SIGINT ignored; the child would inherit that and Python would then
    # install no KeyboardInterrupt handler, so Ctrl-C would do nothing (the test failed
    # that way when the suite ran in the background). A terminal's Ctrl-C reaches a
    # foreground process whose SIGINT is at its default: give the child that.
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def test_ctrl_c_stops_compare_cleanly_with_a_partial_report(tmp_path):
    out = tmp_path / "cmp"
    env = dict(os.environ, PYTHONPATH=str(REPO), RERUN_TELEMETRY_ENABLED="false")
    # One job: seed 0 finishes, then seed 1 starts and is interrupted. The worker is
    # reused (graphnav.evaluation.executor), so seed 1 starts at once: its run is long
    # enough (20 s simulated) that the interrupt reaches it mid-run, not the final report.
    proc = subprocess.Popen(
        [sys.executable, "-m", "graphnav.cli", "compare", str(CONFIGS / "default.toml"),
         "--out", str(out), "--runs", "2", "--jobs", "1", "--backend", "ekf", "--quiet",
         "--set", 'vision.mode="ideal"', "--set", "run.closed_loop_max_s=20"],
        env=env, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        start_new_session=True, preexec_fn=_sigint_default,
    )  # fmt: skip
    seen: set[int] = set()
    try:
        deadline = time.monotonic() + 300
        while not (out / "runs" / "ekf" / "0" / "metrics.json").exists():
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline
            seen |= _children(proc.pid)
            time.sleep(0.05)
        seen |= _children(proc.pid)
        if (out / "runs" / "ekf" / "1" / "metrics.json").exists():
            pytest.skip("both runs finished before the interrupt")
        os.killpg(proc.pid, signal.SIGINT)  # Ctrl-C goes to the whole process group
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    assert (out / "report.md").exists(), err
    assert "partial report" in err
    time.sleep(0.5)
    assert not [p for p in seen if _alive(p)], "processes outlived the compare"
