"""`graphnav compare --variants`: named back-end + override variants and the ablation."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from graphnav import config as config_mod
from graphnav.core.errors import UserError
from graphnav.evaluation.variants import load_variants, packaged_variants, variants_path
from tests.conftest import CONFIGS

VARIANTS = """
reference = "ekf"

[[variants]]
name = "ekf"
backend = "ekf"
note = "the paper's EKF"

[[variants]]
name = "ekf_again"
backend = "ekf"

[[variants]]
name = "ekf_stiff"
backend = "ekf"
[variants.set]
"estimator.ekf.q_v" = 5.0
"""


@pytest.fixture(scope="module")
def ablation_out(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("variants")
    spec = tmp / "variants.toml"
    spec.write_text(VARIANTS)
    out = tmp / "out"
    cmd = [
        sys.executable,
        "-m",
        "graphnav.cli",
        "compare",
        str(CONFIGS / "paper_known_depth.toml"),
        "--variants",
        str(spec),
        "--runs",
        "2",
        "--jobs",
        "2",
        "--out",
        str(out),
        "--quiet",
        "--set",
        'vision.mode="ideal"',
        "--set",
        "run.closed_loop_max_s=4.0",
    ]
    env = {**os.environ, "RERUN_TELEMETRY_ENABLED": "false"}
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return out


def test_each_variant_has_its_folder_and_its_overrides(ablation_out):
    for label in ("ekf", "ekf_again", "ekf_stiff"):
        for seed in (0, 1):
            assert (ablation_out / "runs" / label / str(seed) / "metrics.json").exists()
    meta = json.loads((ablation_out / "runs" / "ekf_stiff" / "0" / "meta.json").read_text())
    assert meta["config"]["estimator"]["ekf"]["q_v"] == 5.0
    meta = json.loads((ablation_out / "runs" / "ekf" / "0" / "meta.json").read_text())
    assert meta["config"]["estimator"]["ekf"]["q_v"] != 5.0


def test_ablation_pairs_by_seed(ablation_out):
    summary = json.loads((ablation_out / "summary.json").read_text())
    rows = {r["label"]: r for r in summary["ablation"]["variants"]}
    assert summary["ablation"]["reference"] == "ekf"
    assert "paired_rms_l2_m" not in rows["ekf"]
    # The same back-end and config on the same seeds: identical runs, zero difference.
    same = rows["ekf_again"]["paired_rms_l2_m"]
    assert same["n"] == 2 and same["mean"] == 0.0 and same["a_lower"] == 0
    assert rows["ekf_again"]["rms_l2_ratio_to_reference"] == 1.0
    # A different process noise changes the estimate on every seed.
    stiff = rows["ekf_stiff"]["paired_rms_l2_m"]
    assert stiff["n"] == 2 and stiff["mean"] != 0.0
    report = (ablation_out / "report.md").read_text()
    assert "## Ablation" in report
    assert "`estimator.ekf.q_v=5.0`" in report
    assert "the paper's EKF" in report


_A = '[[variants]]\nname = "a"\nbackend = "ekf"\n'


@pytest.mark.parametrize(
    ("body", "message"),
    [
        ('[[variants]]\nname = "a"\nbackend = "nope"\n', "backend 'nope' unknown"),
        ('[[variants]]\nname = "a b"\nbackend = "ekf"\n', "name must be"),
        (_A + '[variants.set]\n"estimator.ekf.nokey" = 1\n', "variant 'a': estimator.ekf.nokey"),
        (_A + _A, "defined twice"),
        ('reference = "z"\n[[variants]]\nname = "a"\nbackend = "ekf"\n', "reference 'z'"),
        ("", "at least one [[variants]]"),
        (_A + 'config = "paper_known_depth"\n', "may change only [estimator] and [vision]"),
        (_A + 'config = "no_such_config"\n', "no such config file"),
        (_A + "config = 3\n", "config must be a config file"),
    ],
)
def test_bad_variants_file_is_one_line_naming_the_fault(tmp_path, body, message):
    path = tmp_path / "v.toml"
    path.write_text(body)
    base = config_mod.load(CONFIGS / "default.toml")
    with pytest.raises(UserError) as err:
        load_variants(path, base)
    assert str(path) in str(err.value) and message in str(err.value)
    assert "\n" not in str(err.value)


def test_progress_line_names_the_variant_not_only_its_backend(tmp_path):
    from graphnav.evaluation.compare import run_line
    from graphnav.evaluation.executor import RunOutcome

    m = {
        "rms_l2_m": 0.04362,
        "rms_theta_deg": 1.5,
        "path_rms_lateral_m": 0.03,
        "depth_final_m": 2.2,
    }
    line = run_line(
        RunOutcome("smoother", 3, tmp_path, True, metrics=m, tag="smoother_calib"), 2, 8
    )
    assert line.startswith("[2/8] smoother_calib seed 3") and "rms_l2  43.62 mm" in line
    plain = run_line(RunOutcome("ekf", 0, tmp_path, True, metrics=m), 1, 8)
    assert plain.startswith("[1/8] ekf ")


def test_a_variant_runs_its_own_config_with_the_comparisons_set_keys(tmp_path):
    # graph (paper_known_depth_graph.toml) changes only [estimator] and [vision] of
    # paper_known_depth.toml; the comparison's --set reaches it, then its own set.
    path = tmp_path / "v.toml"
    path.write_text(
        _A + '[[variants]]\nname = "g"\nbackend = "smoother"\n'
        'config = "paper_known_depth_graph"\n[variants.set]\n"estimator.ekf.q_v" = 5.0\n'
    )
    sets = ["run.closed_loop_max_s=3"]
    base = config_mod.apply_overrides(config_mod.load("paper_known_depth"), sets)
    (a, g), ref = load_variants(path, base, sets)
    graph = config_mod.load("paper_known_depth_graph")
    assert ref == "a" and a.config(base) == base
    cfg = g.config(base)
    assert cfg.run.closed_loop_max_s == 3.0 and cfg.estimator.ekf.q_v == 5.0
    assert cfg.vision == graph.vision and cfg.estimator.smoother == graph.estimator.smoother
    assert g.as_dict()["config"] == "paper_known_depth_graph" and "config" not in a.as_dict()
    # Without the comparison's --set keys the variant's config drives differently.
    with pytest.raises(UserError, match=r"differs from the comparison's config in \[run\]"):
        load_variants(path, base)


def test_variants_by_name_are_the_packaged_files(tmp_path):
    assert "main_job" in packaged_variants()
    assert variants_path("main_job").name == "main_job.toml"
    own = tmp_path / "main_job"
    own.write_text(_A)
    assert variants_path(str(own)) == own  # a file of that path comes first
    with pytest.raises(UserError, match=r"--variants nope: no such file .*packaged: main_job"):
        variants_path("nope")


def test_the_main_job_has_the_four_estimators_on_one_drive():
    base = config_mod.load("paper_known_depth")
    variants, ref = load_variants(variants_path("main_job"), base)
    rows = {v.label: (v.backend, v.config(base)) for v in variants}
    assert ref == "ekf" and list(rows) == ["ekf", "smoother", "smoother_graph", "ekf_same_info"]
    assert rows["ekf"] == ("ekf", base) and rows["smoother"] == ("smoother", base)
    graph = config_mod.load("paper_known_depth_graph")
    assert rows["smoother_graph"] == ("smoother", graph)
    backend, same = rows["ekf_same_info"]
    # the graph preset's vision (sigmas, revisits) and image time, for a filter; no gates
    assert backend == "ekf" and same.vision == graph.vision
    assert same.estimator.vision_time_before_frame_end_s == 0.020
    assert same.estimator.rechain_at_revisits and same.estimator.ekf.correct_time_offsets
    ekf = same.estimator.ekf
    gates = ("gyro", "encoder", "vision_velocity", "vision_pose")
    assert all(getattr(ekf, f"{g}_rejection_threshold") == 0.0 for g in gates)
