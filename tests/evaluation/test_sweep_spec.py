"""Sweep files, task keys, results table and statistics (no runs)."""

from __future__ import annotations

import math
import subprocess
import sys

import pytest

from graphnav import config
from graphnav.core.errors import UserError
from graphnav.evaluation.report import paired_stats
from graphnav.evaluation.sweep_results import (
    append_journal,
    flatten_metrics,
    is_timing_column,
    read_journal,
    read_results,
    write_results,
)
from graphnav.evaluation.sweep_spec import load_sweep, task_key
from graphnav.evaluation.sweep_stats import mean_std, paired_by_point, point_stats
from tests.conftest import CONFIGS, REPO

BASE = CONFIGS / "paper_known_depth.toml"


def write_sweep(tmp_path, body: str, name: str = "s.toml"):
    path = tmp_path / name
    path.write_text(f'config = "{BASE}"\nbackends = ["ekf", "smoother"]\nseeds = [0, 1]\n{body}')
    return path


def test_grid_is_the_cartesian_product_resolved_with_fixed_overrides(tmp_path):
    path = write_sweep(
        tmp_path,
        '[set]\n"vision.mode" = "ideal"\n'
        '[grid]\n"estimator.smoother.lag_s" = [1.0, 2.0, 4.0]\n'
        "[grid.sensors.gyro]\nnoise_density_radps_sqrthz = [0.001, 0.002]\n",
    )
    spec = load_sweep(path, ["run.closed_loop_max_s=3"])
    assert spec.swept_keys == (
        "estimator.smoother.lag_s",
        "sensors.gyro.noise_density_radps_sqrthz",
    )
    assert len(spec.points) == 6
    combos = {
        (p.cfg.estimator.smoother.lag_s, p.cfg.sensors.gyro.noise_density_radps_sqrthz)
        for p in spec.points
    }
    assert combos == {(a, b) for a in (1.0, 2.0, 4.0) for b in (0.001, 0.002)}
    assert all(
        p.cfg.vision.mode == "ideal" and p.cfg.run.closed_loop_max_s == 3.0 for p in spec.points
    )
    tasks = spec.tasks()
    assert len(tasks) == 6 * 2 * 2 and len({t.key for t in tasks}) == 24
    # Everything else is the base config.
    base = config.load(BASE)
    assert spec.points[0].cfg.world == base.world and spec.points[0].cfg.path == base.path


def test_point_overrides_are_validated_together(tmp_path):
    # kind = "waypoints" alone is invalid (no points); with its waypoints it is valid.
    path = write_sweep(
        tmp_path,
        '[[points]]\n"path.kind" = "waypoints"\n"path.waypoints" = [[0.0, 0.0], [1.0, 0.0]]\n'
        '[[points]]\n"path.waypoints" = [[0.0, 0.0], [2.0, 0.0]]\n"path.kind" = "waypoints"\n',
    )
    spec = load_sweep(path)
    assert [p.cfg.path.waypoints[-1] for p in spec.points] == [(1.0, 0.0), (2.0, 0.0)]


def test_seeds_as_first_and_count(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(f'config = "{BASE}"\nbackends = ["ekf"]\nseeds = {{ first = 5, count = 3 }}\n')
    spec = load_sweep(path)
    assert spec.seeds == (5, 6, 7) and len(spec.points) == 1 and spec.swept_keys == ()


@pytest.mark.parametrize(
    ("body", "needle"),
    [
        ('[grid]\n"estimator.smoother.lag_sx" = [1.0]\n', "estimator.smoother.lag_sx: unknown key"),
        ('[grid]\n"estimator.smoother.lag_s" = [1.0, "long"]\n', "lag_s: expected a number"),
        ('[grid]\n"estimator.smoother.lag_s" = [1.0, -2.0]\n', "lag_s: must be > 0.0, got -2.0"),
        ('[grid]\n"estimator.smoother.lag_s" = 1.0\n', "expected a non-empty list of values"),
        ('[grid]\n"world.d_star_m" = [2.0, 2.0]\n', "resolve to the same config"),
        ('[set]\n"path.kind" = "waypoints"\n', "needs at least 2 points"),
        ('[grid]\n"estimator.backend" = ["ekf"]\n', "list it in `backends`"),
        ("[grid]\na = [1]\n[[points]]\nb = 1\n", "either [grid] or [[points]]"),
        ("runs = 3\n", "runs: unknown key"),
    ],
)
def test_bad_sweep_files_name_the_problem(tmp_path, body, needle):
    with pytest.raises(UserError) as info:
        load_sweep(write_sweep(tmp_path, body))
    assert needle in str(info.value) and "\n" not in str(info.value)
    assert str(info.value).startswith(str(tmp_path / "s.toml"))


def test_bad_backends_and_seeds(tmp_path):
    for text, needle in [
        (f'config = "{BASE}"\nbackends = ["ukf"]\nseeds = [0]\n', "unknown back-end 'ukf'"),
        (f'config = "{BASE}"\nbackends = ["ekf"]\nseeds = [0, 0]\n', "listed twice"),
        (f'config = "{BASE}"\nbackends = ["ekf"]\nseeds = [1.5]\n', "expected integers"),
        ('config = "nope.toml"\nbackends = ["ekf"]\nseeds = [0]\n', "no such config file"),
    ]:
        path = tmp_path / "s.toml"
        path.write_text(text)
        with pytest.raises(UserError) as info:
            load_sweep(path)
        assert needle in str(info.value)


@pytest.mark.parametrize(
    ("body", "needle"),
    [
        ('[grid]\n"sensors.camera.nope_s" = [0.0, 0.1]\n', "sensors.camera.nope_s: unknown key"),
        ('[grid]\n"sensors.camera.jitter_std_s" = [0.0, "x"]\n', "jitter_std_s: expected a number"),
    ],
)
def test_cli_exits_2_naming_the_key_before_any_task(tmp_path, body, needle):
    out = tmp_path / "out"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "graphnav.cli",
            "sweep",
            str(write_sweep(tmp_path, body)),
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
        env={**__import__("os").environ, "PYTHONPATH": str(REPO)},
        timeout=120,
    )
    assert proc.returncode == 2, proc.stderr
    assert needle in proc.stderr and "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
    assert not out.exists()  # nothing ran, nothing was written


def test_task_key_depends_on_config_seed_and_backend_only():
    cfg = config.load(BASE)
    k = task_key(cfg, "ekf", 0)
    assert k == task_key(cfg, "ekf", 0)
    assert k != task_key(cfg, "ekf", 1)
    assert k != task_key(cfg, "smoother", 0)
    assert k != task_key(config.override(cfg, "world.d_star_m", 3.0), "ekf", 0)
    # The back-end in the config is the task's; where the config lives is not hashed.
    assert k == task_key(config.override(cfg, "estimator.backend", "smoother"), "ekf", 0)
    import dataclasses

    assert k == task_key(dataclasses.replace(cfg, base_dir="/elsewhere"), "ekf", 0)


def test_flatten_and_timing_columns():
    flat = flatten_metrics({"a": 1, "latency_us": {"median": 2.0, "n": 3}, "k": {"x": {"p95": 4}}})
    assert flat == {"a": 1, "latency_us.median": 2.0, "latency_us.n": 3, "k.x.p95": 4}
    assert is_timing_column("latency_us.median") and is_timing_column("latency_us_by_kind.G.p95")
    assert is_timing_column("wall_time_s") and not is_timing_column("rms_l2_m")


def test_results_round_trip_with_nulls_and_mixed_columns(tmp_path):
    rows = [
        {"point": 1, "backend": "ekf", "seed": 0, "rms_l2_m": 0.5, "odd": 1, "v": [1.0, 2.0]},
        {"point": 2, "backend": "ekf", "seed": 0, "rms_l2_m": None, "odd": "text", "new": True},
    ]
    assert write_results(tmp_path / "r.parquet", rows) == 2
    back = read_results(tmp_path / "r.parquet")
    assert back[0]["rms_l2_m"] == 0.5 and back[1]["rms_l2_m"] is None
    assert back[0]["v"] == [1.0, 2.0] and back[0]["new"] is None and back[1]["new"] is True
    assert back[0]["odd"] == "1" and back[1]["odd"] == '"text"'  # mixed types kept as JSON


def test_journal_keeps_last_entry_and_skips_a_cut_line(tmp_path):
    j = tmp_path / "tasks.jsonl"
    append_journal(j, {"task_key": "a", "status": "failed"})
    append_journal(j, {"task_key": "b", "status": "ok"})
    append_journal(j, {"task_key": "a", "status": "ok"})
    with j.open("a") as fh:
        fh.write('{"task_key": "c", "sta')  # a kill mid-write
    entries = read_journal(j)
    assert set(entries) == {"a", "b"} and entries["a"]["status"] == "ok"


def _row(point, backend, seed, value, status="ok"):
    return {"point": point, "backend": backend, "seed": seed, "status": status, "m": value}


def test_point_stats_and_paired_difference_against_hand_values():
    rows = [
        _row(1, "ekf", 0, 1.0),
        _row(1, "ekf", 1, 3.0),
        _row(1, "smoother", 0, 0.5),
        _row(1, "smoother", 1, 2.0),
        _row(1, "smoother", 2, 9.0),  # no ekf partner: left out of the pairing
        _row(2, "ekf", 0, 4.0),
        _row(2, "smoother", 0, None),
        _row(2, "smoother", 1, 7.0, status="failed"),
    ]
    stats = point_stats(rows, [1, 2], ["ekf", "smoother"], "m")
    assert stats[(1, "ekf")] == (2.0, pytest.approx(math.sqrt(2.0)), 2)
    assert stats[(1, "smoother")][2] == 3 and stats[(1, "smoother")][0] == pytest.approx(11.5 / 3)
    assert stats[(2, "ekf")] == (4.0, 0.0, 1)
    assert stats[(2, "smoother")][2] == 0 and math.isnan(stats[(2, "smoother")][0])
    paired = paired_by_point(rows, [1, 2], "ekf", "smoother", "m")
    # differences smoother - ekf on seeds 0, 1: -0.5, -1.0
    assert paired[1]["n"] == 2 and paired[1]["mean"] == pytest.approx(-0.75)
    assert paired[1]["sem"] == pytest.approx(0.25) and paired[1]["a_lower"] == 2
    assert paired[1] == paired_stats({0: 0.5, 1: 2.0, 2: 9.0}, {0: 1.0, 1: 3.0})
    assert paired[2] is None
    assert mean_std([])[2] == 0
