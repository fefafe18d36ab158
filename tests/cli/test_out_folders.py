"""Never mix results: each command that writes --out refuses a non-empty folder (or an
existing file) unless --force, which empties (replaces) it; --resume continues its own.

The runs are tiny (2 s closed loops, one seed) so that every command is run for real.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from graphnav.cli.commands import main
from graphnav.config.packaged import CONFIG_DIR

DEFAULT = str(CONFIG_DIR / "default.toml")
TINY = ["--set", "run.closed_loop_max_s=2", "--quiet"]


def _stale(folder: Path) -> Path:
    """A folder holding an older result's file; returns that file."""
    folder.mkdir(parents=True, exist_ok=True)
    stale = folder / "run.rrd"
    stale.write_text("an older run's recording")
    return stale


def _refused(code: int, capsys, what: str = "not empty") -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and what in err[0], err
    return err[0]


@pytest.fixture(scope="module")
def run_log(tmp_path_factory) -> Path:
    """A 2 s closed-loop EKF run (a run log with ground truth)."""
    out = tmp_path_factory.mktemp("log") / "run"
    assert main(["run", DEFAULT, "--out", str(out), "--backend", "ekf", *TINY]) == 0
    return out


def test_run_refuses_a_non_empty_out_and_force_empties_it(tmp_path, capsys):
    out = tmp_path / "run"
    stale = _stale(out)
    msg = _refused(main(["run", DEFAULT, "--out", str(out), "--backend", "ekf", *TINY]), capsys)
    assert "--force" in msg and "--resume" not in msg and stale.exists()
    assert main(["run", DEFAULT, "--out", str(out), "--backend", "ekf", "--force", *TINY]) == 0
    assert not stale.exists() and (out / "metrics.json").is_file()
    printed = capsys.readouterr().out.splitlines()
    assert printed[0] == f"wrote {out}" and "RMS L2" in printed[1] and "None" not in printed[1]
    assert printed[2].startswith("latency per update [µs]: vision median")


def test_replay_refuses_a_non_empty_out_and_force_empties_it(run_log, tmp_path, capsys):
    out = tmp_path / "replay"
    stale = _stale(out)
    args = ["replay", str(run_log), "--backend", "ekf", "--out", str(out), "--quiet"]
    _refused(main(args), capsys)
    assert stale.exists()
    assert main([*args, "--force"]) == 0
    assert not stale.exists() and (out / "metrics.json").is_file()
    assert capsys.readouterr().out.startswith(f"wrote {out}\n")


def test_replay_with_a_bad_set_keeps_the_out_folder_despite_force(run_log, tmp_path, capsys):
    out = tmp_path / "replay"
    stale = _stale(out)
    args = ["replay", str(run_log), "--backend", "ekf", "--out", str(out), "--force", "--quiet"]
    code = main([*args, "--set", "estimator.no_such_key=1"])
    err = capsys.readouterr().err
    assert code == 2 and "no_such_key" in err and stale.exists()


def test_simulate_refuses_a_non_empty_out_and_force_empties_it(tmp_path, capsys):
    out = tmp_path / "sim"
    stale = _stale(out)
    args = ["simulate", DEFAULT, "--out", str(out), "--set", "run.duration_s=1", "--quiet"]
    _refused(main(args), capsys)
    assert main([*args, "--force"]) == 0
    assert not stale.exists() and (out / "meta.json").is_file()


def test_export_refuses_an_existing_file_and_infers_ros1_from_bag(run_log, tmp_path, capsys):
    out = tmp_path / "run.bag"
    assert main(["export", str(run_log), "--out", str(out)]) == 0
    assert capsys.readouterr().out.startswith(f"wrote {out} (ros1 bag)")
    before = out.stat().st_size
    _refused(main(["export", str(run_log), "--out", str(out)]), capsys, "exists already")
    out.write_text("stale")
    assert main(["export", str(run_log), "--out", str(out), "--force"]) == 0
    assert out.stat().st_size == before


def test_identify_refuses_an_existing_overlay_unless_force(run_log, tmp_path, capsys):
    out = tmp_path / "noise.toml"
    out.write_text("# an older overlay")
    _refused(main(["identify", str(run_log), "--out", str(out)]), capsys, "exists already")
    assert out.read_text() == "# an older overlay"
    code = main(["identify", str(run_log), "--out", str(out), "--force"])
    assert code == 0 and "older" not in out.read_text()


def test_compare_refuses_force_empties_and_resume_continues(tmp_path, capsys):
    out = tmp_path / "cmp"
    args = ["compare", DEFAULT, "--out", str(out), "--runs", "1", "--backend", "ekf", *TINY]
    stale = _stale(out)
    msg = _refused(main(args), capsys)
    assert "--resume" in msg and "--force" in msg
    assert main([*args, "--force"]) == 0 and not stale.exists()
    printed = capsys.readouterr().out
    assert f"report: {out / 'report.md'}" in printed and "## Side by side" in printed
    assert "## Latency per estimator update" not in printed  # the rest stays in report.md
    assert main([*args, "--resume"]) == 0
    assert "1 run reused" in (out / "report.md").read_text()


def test_budget_faults_and_sweep_refuse_a_non_empty_out(tmp_path, capsys):
    out = tmp_path / "exp"
    stale = _stale(out)
    sweep = tmp_path / "s.toml"
    sweep.write_text(f'config = "{DEFAULT}"\n')
    for argv in (
        ["budget", DEFAULT, "--out", str(out)],
        ["faults", DEFAULT, "--out", str(out)],
        ["sweep", str(sweep), "--out", str(out)],
    ):
        assert "--resume" in _refused(main(argv), capsys), argv
    assert stale.exists()
    # --force empties the folder before the command starts (here it then stops at its
    # unknown --kinds, before any run).
    code = main(["budget", DEFAULT, "--out", str(out), "--force", "--kinds", "nonsense"])
    assert code == 2 and not stale.exists()


def test_force_never_empties_the_working_directory(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    stale = _stale(tmp_path)
    code = main(["run", DEFAULT, "--out", ".", "--force", *TINY])
    _refused(code, capsys, "refuses to empty")
    assert stale.exists()


def test_bench_refuses_an_existing_out_file_before_measuring(tmp_path, capsys):
    out = tmp_path / "bench.md"
    out.write_text("an older table")
    code = main(["bench", DEFAULT, "--duration", "1", "--out", str(out)])
    _refused(code, capsys, "exists already")
    assert out.read_text() == "an older table"
