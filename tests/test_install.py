"""A non-editable install runs the main job: ``pip install .`` into a fresh virtualenv
outside the checkout, then the main job ``graphnav compare paper_known_depth --variants
main_job`` (a packaged config and a packaged variants file, found by name) from a folder
that is no checkout, for 10 s of closed loop per row.

Slow (a minute of installing wheels from pip's cache): .ci/run runs it after the
default suite, ``pytest -m slow tests/test_install.py``.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SOURCES = ("pyproject.toml", "README.md", "graphnav", "ekf_reference", "vision", "control")


def _run(cmd: list[str], cwd: Path, env: dict, timeout: float) -> subprocess.CompletedProcess:
    proc = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert proc.returncode == 0, f"{cmd}: {proc.stdout[-2000:]}\n{proc.stderr[-4000:]}"
    return proc


@pytest.mark.slow
def test_a_non_editable_install_runs_the_main_job(tmp_path: Path) -> None:
    # A copy of the sources, so that the build's build/ and *.egg-info stay out of the
    # checkout; what the copy lacks (tests, experiments, docs) the install must not need.
    src = tmp_path / "src"
    for name in SOURCES:
        if (REPO / name).is_dir():
            shutil.copytree(REPO / name, src / name, ignore=shutil.ignore_patterns("__pycache__"))
        else:
            (src / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy(REPO / name, src / name)
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env.update(RERUN_TELEMETRY_ENABLED="false", MPLBACKEND="Agg")
    venv = tmp_path / "venv"
    _run([sys.executable, "-m", "venv", str(venv)], tmp_path, env, 300)
    _run([str(venv / "bin" / "pip"), "install", "-q", str(src)], tmp_path, env, 900)
    shutil.rmtree(src)  # the installed copy alone from here on

    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    where = _run([str(venv / "bin" / "python"), "-c", "import graphnav; print(graphnav.__file__)"],
                 elsewhere, env, 60).stdout.strip()  # fmt: skip
    assert Path(where).is_relative_to(venv), where
    out = elsewhere / "job"
    cmd = [str(venv / "bin" / "graphnav"), "compare", "paper_known_depth", "--variants", "main_job"]
    cmd += ["--out", str(out)]
    cmd += ["--runs", "1", "--jobs", "2", "--quiet", "--set", "run.closed_loop_max_s=10"]
    _run(cmd, elsewhere, env, 900)

    summary = json.loads((out / "summary.json").read_text())
    assert {b: e["runs_ok"] for b, e in summary["backends"].items()} == {
        "ekf": 1,
        "smoother": 1,
        "smoother_graph": 1,
        "ekf_same_info": 1,
    }
    metrics = json.loads((out / "runs" / "ekf" / "0" / "metrics.json").read_text())
    assert 9.9 <= metrics["duration_s"] <= 10.1
    assert metrics["code_version"]["checkout"] == "none (not a git checkout)"
    report = (out / "report.md").read_text()
    assert "none (not a git checkout)" in report
    assert (out / "figures" / "path_xy.png").stat().st_size > 10_000
