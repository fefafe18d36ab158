"""Progress: a bar only on a terminal; a few plain lines anywhere else."""

from __future__ import annotations

import io
import subprocess
import sys

from graphnav.runtime.progress import Progress
from tests.conftest import CONFIGS, REPO


class FakeTerminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_plain_lines_every_few_percent_when_not_a_terminal():
    stream = io.StringIO()
    bar = Progress(1000, "run", unit="ticks", step_pct=5.0, stream=stream)
    assert not bar.is_bar
    bar.set_counts(running=2, failed=1)
    for _ in range(1000):
        bar.update(1)
    bar.close()
    lines = stream.getvalue().splitlines()
    assert "\r" not in stream.getvalue()
    assert len(lines) == 20  # 5 %, 10 %, ..., 100 %; no repeat at close
    assert lines[0] == "run:   5% (50/1000 ticks) running 2 failed 1"
    assert lines[-1].startswith("run: 100% (1000/1000 ticks)")


def test_close_prints_the_final_count_once_and_quiet_prints_nothing():
    stream = io.StringIO()
    bar = Progress(100, "run", step_pct=10.0, stream=stream)
    for _ in range(37):
        bar.update()
    bar.close()
    bar.close()
    assert stream.getvalue().splitlines()[-1] == "run:  37% (37/100 it)"
    assert len(stream.getvalue().splitlines()) == 4
    quiet = io.StringIO()
    q = Progress(10, "q", enabled=False, stream=quiet)
    q.update(10)
    q.close()
    assert quiet.getvalue() == ""


def test_a_terminal_gets_a_bar():
    term = FakeTerminal()
    bar = Progress(10, "run", stream=term)
    assert bar.is_bar
    bar.update(10)
    bar.close()
    assert "\r" in term.getvalue()


def test_graphnav_run_piped_to_a_file_writes_no_carriage_returns(tmp_path):
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "graphnav.cli",
            "run",
            str(CONFIGS / "default.toml"),
            "--out",
            str(tmp_path / "run"),
            "--set",
            'vision.mode="ideal"',
            "--set",
            "run.closed_loop_max_s=2",
        ],
        capture_output=True,
        text=True,
        env={**__import__("os").environ, "PYTHONPATH": str(REPO)},
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "\r" not in proc.stderr
    progress = [ln for ln in proc.stderr.splitlines() if ln.startswith("run ekf seed 0:")]
    assert len(progress) == 10 and progress[-1].endswith("100% (60/60 ticks)")
