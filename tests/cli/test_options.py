"""The command line's shared rules: help on every option, working --set examples,
--version, --jobs, the --backend/--backends naming, --rerun/--spawn, export's format."""

from __future__ import annotations

import argparse
import os
import re
from pathlib import Path

import pytest

from graphnav import config as config_mod
from graphnav.cli.commands import build_parser, main
from graphnav.cli.console import compare_headline, fmt, run_summary
from graphnav.cli.options import SET_EXAMPLE
from graphnav.config.packaged import CONFIG_DIR
from graphnav.core.errors import UserError
from graphnav.io.export import export_format

DEFAULT = str(CONFIG_DIR / "default.toml")


def _parsers() -> list[tuple[str, argparse.ArgumentParser]]:
    """The top-level parser and every sub-command's, with their names."""
    top = build_parser()
    out = [("graphnav", top)]
    for action in top._actions:
        if isinstance(action, argparse._SubParsersAction):
            out += [(f"graphnav {name}", sp) for name, sp in action.choices.items()]
    return out


def test_every_option_and_argument_has_help():
    missing = [
        f"{name} {'/'.join(a.option_strings) or a.dest}"
        for name, parser in _parsers()
        for a in parser._actions
        if not isinstance(a, argparse._SubParsersAction) and not (a.help and a.help.strip())
    ]
    assert missing == []


def test_the_set_examples_of_the_help_change_a_key_the_closed_loop_reads():
    """Every `--set KEY=VALUE` example in the help texts applies to default.toml and
    changes its value; the shared example is a key of the closed loop."""
    base = config_mod.load(DEFAULT)
    examples = {
        m
        for _, parser in _parsers()
        for a in parser._actions
        for m in re.findall(r"--set (\S+=\S+)", a.help or "")
    }
    assert SET_EXAMPLE in examples
    for example in examples:
        key, _ = example.split("=", 1)
        changed = config_mod.apply_overrides(base, [example])
        section, name = key.rsplit(".", 1)
        old, new = base, changed
        for part in section.split("."):
            old, new = getattr(old, part), getattr(new, part)
        assert getattr(old, name) != getattr(new, name), example
    assert SET_EXAMPLE.startswith("run.closed_loop_max_s=")


def test_version_prints_the_package_version(capsys):
    with pytest.raises(SystemExit) as stop:
        main(["--version"])
    assert stop.value.code == 0
    assert re.match(r"graphnav \d+\.\d+", capsys.readouterr().out)


@pytest.mark.parametrize("command", ["compare", "budget", "faults"])
def test_negative_jobs_are_refused_in_one_line(command, tmp_path, capsys):
    code = main([command, DEFAULT, "--out", str(tmp_path / "o"), "--jobs", "-1"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "--jobs -1" in err[0] and "0 for all cores" in err[0]
    assert not (tmp_path / "o").exists()


def test_jobs_zero_means_all_cores():
    from graphnav.cli.options import jobs_count

    assert jobs_count(0) == (os.cpu_count() or 1) and jobs_count(3) == 3


def test_backends_is_a_deprecated_alias_of_backend(capsys):
    args = build_parser().parse_args(["compare", DEFAULT, "--out", "x", "--backends", "ekf"])
    assert args.backend == "ekf"
    assert "--backends is deprecated; use --backend" in capsys.readouterr().err
    args = build_parser().parse_args(["bench", DEFAULT])
    assert args.backend == "ekf,smoother"


def test_run_takes_one_backend(tmp_path, capsys):
    code = main(["run", DEFAULT, "--out", str(tmp_path / "o"), "--backend", "ekf,smoother"])
    assert code == 2 and "run takes one back-end" in capsys.readouterr().err


def test_compare_refuses_arecording_path(tmp_path, capsys):
    code = main(["compare", DEFAULT, "--out", str(tmp_path / "o"), "--rerun", "x.rrd"])
    assert code == 2 and "give --rerun without a path" in capsys.readouterr().err


def test_spawn_implies_a_recording_in_the_out_folder(tmp_path):
    from graphnav.cli.commands import recording_path

    out = tmp_path / "o"
    spawn = argparse.Namespace(rerun=None, spawn=True, force=False)
    bare = argparse.Namespace(rerun="", spawn=False, force=False)
    none = argparse.Namespace(rerun=None, spawn=False, force=False)
    assert recording_path(spawn, out) == recording_path(bare, out) == out / "run.rrd"
    assert recording_path(none, out) is None
    (tmp_path / "old.rrd").write_text("x")
    given = argparse.Namespace(rerun=str(tmp_path / "old.rrd"), spawn=False, force=False)
    with pytest.raises(UserError, match="--force"):
        recording_path(given, out)


def test_export_infers_the_format_from_the_suffix():
    assert export_format(Path("a.bag")) == "ros1"
    assert export_format(Path("a.mcap")) == "ros2"
    assert export_format(Path("a.mcap"), "ros1") == "ros1"  # export_run then names the clash
    with pytest.raises(UserError, match=r"\.mcap \(ROS 2\) or \.bag \(ROS 1\)"):
        export_format(Path("a.db3"))


def test_console_figures_read_as_numbers():
    assert fmt(None) == fmt(float("nan")) == "n/a"
    assert fmt(3600.0) == "3600" and fmt(60) == "60" and fmt(0.000395, scale=1000) == "0.395"
    assert fmt(1234.56) == "1235" and fmt(12.345) == "12.3"


def test_run_summary_without_truth_gives_the_final_pose():
    result = {"backend": "ekf", "seed": 1, "ground_truth": False, "duration_s": 20.0,
              "estimated_distance_m": 3.21, "final_x_m": 1.0, "final_y_m": -0.5,
              "final_theta_rad": 0.0, "depth_final_m": float("nan")}  # fmt: skip
    lines = run_summary(result, Path("out"))
    assert lines[0] == "wrote out"
    assert "final pose x 1 m, y -0.5 m, theta 0 deg" in lines[1] and "d* n/a" in lines[1]
    assert "None" not in "".join(lines)


def test_compare_headline_stops_after_the_side_by_side_table():
    text = "# Comparison\n\nratio\n\n## Side by side\n\n| a |\n|---|\n\n"
    text += "### ekf\n| b |\n\nWarning: w\n"
    lines = compare_headline(text, Path("o/report.md"))
    assert lines[-1] == "report: o/report.md" and "### ekf" not in lines
    assert "| a |" in lines and "Warning: w" in lines


def test_latency_by_kind_is_read_from_the_run_folder_without_truth(tmp_path):
    """A log without ground truth has no latency_us_by_kind metric: the line is built
    from latency.npz, the smoother's vision updates apart from its buffered samples."""
    import numpy as np

    from graphnav.logs.runlog import write_npz

    kinds = np.array(["GyroSample"] * 9 + ["VisionSample"], dtype="<U13")
    lat = np.array([3e-6] * 9 + [1e-3])
    write_npz(tmp_path / "latency.npz", {"latency_s": lat, "kind": kinds})
    lines = run_summary({"backend": "smoother", "ground_truth": False}, tmp_path)
    assert lines[-1] == (
        "latency per update [µs]: vision median 1000 p95 1000 (n 1); gyro median 3 p95 3 (n 9)"
    )
