"""`graphnav compare`: parallel seeded runs, tables, figures, and failure isolation."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from graphnav import config
from graphnav.evaluation.compare import run_compare
from tests.conftest import CONFIGS
from tests.evaluation.faulty_task import FaultyTask

SUMMARY_KEYS = [
    f"{k}_{s}" for k in ("rms_x_m", "rms_y_m", "rms_theta_deg", "rms_l2_m") for s in ("mean", "std")
] + [
    "avg_path_rms_l2_m",
    "avg_path_rms_theta_deg",
    "pct_l2_of_distance",
    "pct_theta_of_rotation",
]


@pytest.fixture(scope="module")
def compare_out(tmp_path_factory):
    """3 seeds x (ekf, smoother, oracle) in 2 worker processes; smoother seed 11 raises
    and ekf seed 12 kills its worker (tests/evaluation/faulty_task.py)."""
    out = tmp_path_factory.mktemp("compare")
    overrides = ['vision.mode="ideal"', "run.closed_loop_max_s=6.0"]
    cfg = config.apply_overrides(config.load(CONFIGS / "paper_known_depth.toml"), overrides)
    report = run_compare(
        cfg,
        config_path=CONFIGS / "paper_known_depth.toml",
        out_dir=out,
        backends=["ekf", "smoother", "oracle"],
        runs=3,
        first_seed=10,
        jobs=2,
        progress=False,
        overrides=overrides,
        task=FaultyTask(fail=frozenset({("smoother", 11)}), kill=frozenset({("ekf", 12)})),
    )
    return out, report


def test_compare_completes_despite_a_failed_and_a_killed_run(compare_out):
    out, report = compare_out
    summary = json.loads((out / "summary.json").read_text())
    failed = {(f["backend"], f["seed"]) for f in summary["failed_runs"]}
    assert failed == {("smoother", 11), ("ekf", 12)}
    assert summary["backends"]["ekf"]["runs_ok"] == 2
    assert summary["backends"]["smoother"]["runs_ok"] == 2
    assert summary["backends"]["oracle"]["runs_ok"] == 3
    assert report == (out / "report.md").read_text()
    assert "smoother seed 11" in report and "injected failure" in report
    assert "ekf seed 12" in report and "exit code" in report


def test_summary_has_the_table_keys(compare_out):
    out, _ = compare_out
    summary = json.loads((out / "summary.json").read_text())
    for backend in ("ekf", "smoother"):
        entry = summary["backends"][backend]
        for key in SUMMARY_KEYS:
            assert isinstance(entry[key], float), (backend, key)
        for q in ("median", "p95", "p99"):
            assert entry["latency_us"][q] > 0
    assert summary["backends"]["oracle"]["rms_l2_m_mean"] == pytest.approx(0.0, abs=1e-9)
    assert "smoother_over_ekf_rms_l2" in summary


def test_report_has_both_tables_and_figures(compare_out):
    out, _ = compare_out
    report = (out / "report.md").read_text()
    assert "## Side by side" in report
    assert "### ekf: average RMS error" in report and "### smoother: average RMS error" in report
    assert "paper, Table I" in report
    assert "graphnav 0.1.0" in report.splitlines()[2]  # the code version in the header
    metrics = json.loads((out / "runs" / "ekf" / "10" / "metrics.json").read_text())
    assert metrics["code_version"]["package"] == "0.1.0"
    for name in ("path_xy.png", "errors_vs_time.png", "latency_hist.png"):
        assert (out / "figures" / name).stat().st_size > 10_000
    assert not (out / "figures" / "depth_vs_time.png").exists()  # d* known: flat lines
    for backend, seed in (("ekf", 10), ("smoother", 12), ("oracle", 11)):
        assert (out / "runs" / backend / str(seed) / "metrics.json").exists()


def test_report_can_be_rebuilt_from_the_run_folders(compare_out):
    out, _ = compare_out
    before = json.loads((out / "summary.json").read_text())
    proc = subprocess.run(
        [sys.executable, "-m", "graphnav.cli", "report", str(out)],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    after = json.loads((out / "summary.json").read_text())
    assert after["backends"]["ekf"]["rms_l2_m_mean"] == before["backends"]["ekf"]["rms_l2_m_mean"]
    assert {(f["backend"], f["seed"]) for f in after["failed_runs"]} == {
        ("smoother", 11),
        ("ekf", 12),
    }


def test_paired_difference_uses_only_seeds_both_back_ends_completed(compare_out):
    out, _ = compare_out
    summary = json.loads((out / "summary.json").read_text())
    paired = summary["smoother_minus_ekf_rms_l2_m"]
    # ekf completed seeds 10, 11 and smoother 10, 12: only seed 10 pairs.
    assert paired["n"] == 1
    runs = out / "runs"
    ekf = json.loads((runs / "ekf" / "10" / "metrics.json").read_text())["rms_l2_m"]
    smoother = json.loads((runs / "smoother" / "10" / "metrics.json").read_text())["rms_l2_m"]
    assert paired["mean"] == pytest.approx(smoother - ekf, abs=1e-12)
    assert "One seed both completed: smoother - EKF RMS L2" in (out / "report.md").read_text()


def test_paired_difference_statistics():
    from pathlib import Path

    from graphnav.evaluation.compare import RunOutcome
    from graphnav.evaluation.report import paired_difference

    def run(backend, seed, value, ok=True):
        return RunOutcome(backend, seed, Path("."), ok, metrics={"rms_l2_m": value})

    outcomes = [
        run("ekf", 0, 2.0),
        run("ekf", 1, 3.0),
        run("ekf", 2, 5.0),
        run("smoother", 0, 1.0),
        run("smoother", 1, 3.5),
        run("smoother", 2, 4.0),
        run("smoother", 3, 0.0, ok=False),
    ]
    p = paired_difference(outcomes, "smoother", "ekf", "rms_l2_m")
    # differences -1.0, +0.5, -1.0: mean -0.5, sample std sqrt(0.75), sem 0.5
    assert p["n"] == 3 and p["a_lower"] == 2
    assert p["mean"] == pytest.approx(-0.5)
    assert p["sem"] == pytest.approx(0.5)
    assert paired_difference(outcomes, "smoother", "oracle", "rms_l2_m") is None
