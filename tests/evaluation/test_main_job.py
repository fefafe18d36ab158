"""The main job, reduced: ``graphnav compare paper_known_depth --variants main_job`` on
2 seeds of 3 s of closed loop. Its report's first table has the four estimators, every
cell filled, and the errors-over-time figure is written."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from graphnav import config as config_mod

LABELS = ["ekf", "smoother", "smoother_graph", "ekf_same_info"]


@pytest.fixture(scope="module")
def main_job(tmp_path_factory):
    out = tmp_path_factory.mktemp("main_job") / "out"
    cmd = [sys.executable, "-m", "graphnav.cli", "compare", "paper_known_depth"]
    cmd += ["--variants", "main_job", "--runs", "2", "--jobs", "2", "--out", str(out)]
    cmd += ["--quiet", "--set", "run.closed_loop_max_s=3"]
    env = {**os.environ, "RERUN_TELEMETRY_ENABLED": "false", "MPLBACKEND": "Agg"}
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return out, proc.stdout


def _table(report: str, heading: str) -> list[list[str]]:
    """The cells of the first Markdown table after ``heading`` (header row first)."""
    lines = report[report.index(heading) :].splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("|"))
    rows = []
    for line in lines[start:]:
        if not line.startswith("|"):
            break
        rows.append([c.strip() for c in line.strip("|").split("|")])
    return [rows[0], *rows[2:]]  # without the |---| line


def test_the_report_has_the_four_rows_with_every_column_filled(main_job):
    out, stdout = main_job
    head, *rows = _table((out / "report.md").read_text(), "## The variants side by side")
    assert [r[0] for r in rows] == LABELS
    for kind in ("GyroSample", "EncoderSample", "VisionSample"):
        assert f"{kind} median / p95 [µs]" in head
    for row in rows:
        assert len(row) == len(head)
        assert all(c and c not in ("-", "n/a") and "n/a" not in c for c in row), row
        assert row[2] == "2" and " +- " in row[3] and " +- " in row[5]  # 2 runs, mean +- SE
    for row in rows[1:]:  # the paired differences against the paper's EKF, with their SE
        assert " +- " in row[4] and " +- " in row[6] and row[4].endswith("/2)")
    assert rows[0][4] == rows[0][6] == "reference"
    # the console shows that table (the report's head) and the report's path
    assert "| smoother_graph | smoother | 2 |" in stdout and "report: " in stdout


def test_the_rows_run_their_configs_on_the_same_seeds(main_job):
    out, _ = main_job
    summary = json.loads((out / "summary.json").read_text())
    assert [r["label"] for r in summary["ablation"]["variants"]] == LABELS
    assert {b: e["seeds_ok"] for b, e in summary["backends"].items()} == {b: [0, 1] for b in LABELS}
    graph = config_mod.load("paper_known_depth_graph")
    for label in ("smoother_graph", "ekf_same_info"):
        meta = json.loads((out / "runs" / label / "1" / "meta.json").read_text())
        assert meta["config"]["run"]["closed_loop_max_s"] == 3.0  # the --set reached it
        assert meta["config"]["vision"]["sigma_xy_d_over_d"] == graph.vision.sigma_xy_d_over_d


def test_one_errors_over_time_figure_for_all_four(main_job):
    out, _ = main_job
    assert (out / "figures" / "errors_vs_time.png").stat().st_size > 10_000
    assert "(figures/errors_vs_time.png)" in (out / "report.md").read_text()
