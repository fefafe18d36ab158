"""run --overlay and replay --overlay take a file through one function
(graphnav/runtime/overlays.py apply_layers): the same keys set, the same record in
metrics.json's config_layers, the same one-line errors naming the file."""

from __future__ import annotations

import json

import pytest

from graphnav.cli.commands import main

BASE = ["--backend", "deadreckoning", "--quiet"]
SHORT = ["--set", "run.closed_loop_max_s=2", "--set", 'vision.mode="ideal"']


def _layers(out) -> dict:
    return json.loads((out / "metrics.json").read_text())["config_layers"]


def test_run_and_replay_record_the_same_layers(tmp_path) -> None:
    overlay = tmp_path / "noise.toml"
    overlay.write_text("[estimator.noise.gyro]\nnoise_density_radps_sqrthz = 0.004\n[x]\ny = 1\n")
    ov = ["--overlay", str(overlay)]
    run = tmp_path / "run"
    assert main(["run", "default", *BASE, *SHORT, *ov, "--out", str(run)]) == 0
    rp = tmp_path / "rp"
    assert main(["replay", str(run), *BASE, *ov, "--out", str(rp)]) == 0
    a, b = _layers(run), _layers(rp)
    key = "estimator.noise.gyro.noise_density_radps_sqrthz"
    assert a["applied"][str(overlay)] == b["applied"][str(overlay)] == [key]
    assert a["not_in_config"] == b["not_in_config"] == {str(overlay): ["x.y"]}
    assert a["applied"]["--set"] == ["run.closed_loop_max_s", "vision.mode"]
    meta = json.loads((run / "meta.json").read_text())
    assert meta["config"]["estimator"]["noise"]["gyro"]["noise_density_radps_sqrthz"] == 0.004


@pytest.mark.parametrize(
    ("text", "message"), [(None, "no such overlay file"), ("[a\n", "not valid TOML")]
)
def test_run_and_replay_name_the_bad_file_alike(tmp_path, capsys, text, message) -> None:
    bad = tmp_path / "bad.toml"
    if text is not None:
        bad.write_text(text)
    log = tmp_path / "log"
    assert main(["run", "default", *BASE, *SHORT, "--out", str(log)]) == 0
    capsys.readouterr()
    assert main(["run", "default", *BASE, "--overlay", str(bad), "--out", str(tmp_path / "r")]) == 2
    run_err = capsys.readouterr().err.strip()
    rp = ["replay", str(log), *BASE, "--overlay", str(bad), "--out", str(tmp_path / "p")]
    assert main(rp) == 2
    replay_err = capsys.readouterr().err.strip()
    assert run_err == replay_err and f"{bad}: {message}" in run_err and "\n" not in run_err
