"""Which paper table a comparison is reported against, and the code version it records."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

from graphnav import config as config_mod
from graphnav.core.provenance import (
    NOT_A_CHECKOUT,
    code_version,
    describe,
    source_root,
    version_of,
)
from graphnav.evaluation import report
from tests.conftest import CONFIGS, REPO


@pytest.mark.parametrize(
    ("name", "protocol"),
    [
        ("paper_known_depth.toml", "known"),
        ("paper_estimated_depth.toml", "estimated"),
        ("deployment_rooms.toml", "map"),
        ("depth_2p22.toml", "lissajous x1"),
        # the paper's path and d* known, but the ideal lab: no paper table
        ("default.toml", "lissajous x3"),
        ("lab_realistic.toml", "lissajous x3"),
    ],
)
def test_protocol_follows_the_config_s_paper_table_the_path_and_the_depth_mode(name, protocol):
    assert report.protocol_of(config_mod.load(CONFIGS / name)) == protocol


def test_a_paper_table_whose_depth_mode_the_config_does_not_follow_is_not_claimed():
    cfg = config_mod.load(CONFIGS / "paper_known_depth.toml")
    cfg = config_mod.override(cfg, "estimator.depth.estimate", True)
    assert report.protocol_of(cfg) == "lissajous x3"


def _entry() -> dict:
    keys = [f"{k}_{s}" for k in ("rms_x_m", "rms_y_m", "rms_theta_deg", "rms_l2_m")
            for s in ("mean", "std")]  # fmt: skip
    keys += ["avg_path_rms_x_m", "avg_path_rms_y_m", "avg_path_rms_theta_deg",
             "avg_path_rms_l2_m", "pct_theta_of_rotation", "pct_l2_of_distance",
             "pct_avg_path_theta_of_rotation", "pct_avg_path_l2_of_distance",
             "distance_m_mean", "rotation_deg_mean"]  # fmt: skip
    return {**dict.fromkeys(keys, 0.1), "runs_ok": 2}


def test_a_path_without_a_paper_table_gets_no_paper_columns():
    rows = "\n".join(report.paper_table("ekf", _entry(), report.paper_figures("map")))
    assert "124.147" not in rows and "paper" not in rows.split("\n", 2)[2]
    head = next(r for r in rows.splitlines() if r.startswith("| | X"))
    assert head == "| | X [mm] | Y [mm] | theta [deg] | L2 [mm] |"
    first = next(r for r in rows.splitlines() if r.startswith("| mean of per-run RMS"))
    assert first.count("|") == 6
    table_one = "\n".join(report.paper_table("ekf", _entry(), report.paper_figures("known")))
    assert "124.147" in table_one and "9.231" in table_one and "paper L2 [mm]" in table_one
    table_two = "\n".join(report.paper_table("ekf", _entry(), report.paper_figures("estimated")))
    assert "124.147" not in table_two and report.PAPER["estimated"]["table"].startswith("Table II")


def test_side_by_side_has_no_paper_column_for_a_map_run():
    summary = {"protocol": "map", "backends": {"ekf": _entry()}}
    text = "\n".join(report.side_by_side(summary))
    assert "paper" not in text
    row = next(r for r in text.splitlines() if r.startswith("| mean RMS L2 [mm]"))
    assert row == "| mean RMS L2 [mm] | 100.00 |"
    known = "\n".join(report.side_by_side({**summary, "protocol": "known"}))
    assert "| paper, Table I (known d*) |" in known and "124.147" in known


def test_one_run_has_no_std():
    one = {**_entry(), "runs_ok": 1, "rms_l2_m_std": 0.0}
    text = "\n".join(report.side_by_side({"protocol": "map", "backends": {"ekf": one}}))
    assert "| STD RMS L2 [mm] | n/a |" in text
    rows = report.paper_table("ekf", one, report.paper_figures("map"))
    std = next(r for r in rows if r.startswith("| STD of per-run RMS"))
    assert std == "| STD of per-run RMS | n/a | n/a | n/a | n/a |"
    two = "\n".join(report.side_by_side({"protocol": "map", "backends": {"ekf": _entry()}}))
    assert "| STD RMS L2 [mm] | 100.00 |" in two
    assert report._reused_text({"reused_runs": 1}) == " (1 run reused from earlier, --resume)"


def test_code_version_names_the_commit_in_a_git_checkout():
    v = code_version()
    assert v["package"] == "0.1.0"
    assert source_root() == REPO  # the tests import this tree's graphnav
    if (REPO / ".git").exists():
        assert re.fullmatch(r"[0-9a-f]{40}", v["git_commit"])
        assert isinstance(v["git_dirty"], bool)
        assert Path(v["checkout"]) == REPO
        assert v["git_commit"][:8] in describe(v)
    else:
        assert v["git_commit"] is None and v["checkout"] == NOT_A_CHECKOUT
    assert describe(None) == "code version not recorded"
    assert describe({"package": "0.1.0", "git_commit": "ab" * 20, "git_dirty": True}) == (
        "graphnav 0.1.0, commit abababab (with uncommitted changes)"
    )


def test_sources_outside_a_checkout_say_so(tmp_path: Path):
    """A folder that is no work tree, and one inside another repository (an installed
    copy in a repository's virtualenv), both record that they are no checkout."""
    alone = version_of(tmp_path, "0.1.0")
    assert alone["git_commit"] is None and alone["checkout"] == NOT_A_CHECKOUT
    assert describe(alone) == "graphnav 0.1.0, none (not a git checkout)"
    repo = tmp_path / "repo"
    (repo / "site-packages").mkdir(parents=True)
    subprocess.run(["git", "init", "-q", str(repo)], check=True)
    nested = version_of(repo / "site-packages", "0.1.0")
    assert nested["git_commit"] is None and nested["checkout"] == NOT_A_CHECKOUT


def test_the_report_header_says_when_there_is_no_paper_table():
    summary = {"protocol": "map", "experiment": {"config": "x.toml", "backends": ["ekf"]}}
    text = "\n".join(report.header(summary))
    assert "no paper columns" in text and "Vicon" not in text
    assert "Protocol: none" in text
    text = "\n".join(report.header({**summary, "protocol": "known"}))
    assert "Protocol: Table I" in text and "Vicon" in text


def test_consistency_table_says_by_how_much_and_on_which_axis():
    band = [1.55, 4.92]
    e = {"runs_ok": 8, "nees_band_95": band, "nees_verdict": "over-confident",
         "nees_pose_mean_mean": 24.6, "nees_x_mean_mean": 2.0, "nees_y_mean_mean": 20.5,
         "nees_theta_mean_mean": 3.0}  # fmt: skip
    ok = {**e, "nees_pose_mean_mean": 3.0, "nees_verdict": "consistent"}
    low = {**e, "nees_pose_mean_mean": 0.5, "nees_verdict": "under-confident"}
    old = {k: v for k, v in e.items() if not k.startswith(("nees_x", "nees_y", "nees_theta"))}
    none = {**e, "nees_pose_mean_mean": None, "nees_verdict": "no covariance"}
    summary = {"backends": {"a": e, "b": ok, "c": low, "d": old, "e": {"runs_ok": 0},
                            "f": none}}  # fmt: skip
    rows = {r.split("|")[1].strip(): r for r in report.consistency_table(summary) if r[:3] in
            ("| a", "| b", "| c", "| d")}  # fmt: skip
    assert "| x 5.0 | 2.86 | 2.0 / 20.5 / 3.0 |" in rows["a"]  # 24.6 / 4.92; sqrt(24.6 / 3)
    assert "| consistent | - | 1.00 |" in rows["b"]
    assert "| x 1/3.1 |" in rows["c"]  # 1.55 / 0.5
    assert rows["d"].endswith("| n/a / n/a / n/a |")  # a summary of before the per-axis NEES
    assert "e" not in rows
    no_cov = next(r for r in report.consistency_table(summary) if r.startswith("| f |"))
    assert "| n/a | [1.55, 4.92] | no covariance | - | n/a |" in no_cov  # NaN as None
    why = report.consistency_table(summary)[-1]
    assert why.startswith("Over-confident (a, d):") and "independent" in why
    assert not any(r.startswith("Over-confident") for r in report.consistency_table(
        {"backends": {"b": ok}}))  # fmt: skip


def test_a_paired_difference_of_one_seed_has_no_standard_error():
    one = "\n".join(report.paired_text({"n": 1, "mean": 0.002, "sem": None, "a_lower": 0}))
    assert one.startswith("One seed both completed: smoother - EKF RMS L2 = 2.00 mm")
    assert "+- n/a" not in one and "1 seeds" not in one
    two = "\n".join(report.paired_text({"n": 2, "mean": 0.002, "sem": 0.001, "a_lower": 1}))
    assert "2.00 +- 1.00 mm" in two and "lower on 1 of 2 seeds" in two
    assert report.paired_text(None) == []
