"""The evo commands of docs/guide/compare_with_evo.md on graphnav's TUM outputs: evo_traj,
evo_ape (its RMSE equals the run's rms_l2_m) and evo_res across two back-ends."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from graphnav import config
from graphnav.runtime.closed_loop import run_closed_loop

BIN = Path(sys.executable).parent


def _evo(tool: str, *args: str, cwd: Path) -> str:
    exe = BIN / tool
    if not exe.exists():
        pytest.fail(f"{exe}: evo's command-line tools are not installed beside python")
    env = dict(os.environ, MPLBACKEND="Agg")
    done = subprocess.run(
        [str(exe), *args, "--no_warnings"], cwd=cwd, env=env, capture_output=True, text=True
    )
    assert done.returncode == 0, f"{tool}: {done.stderr[-2000:]}"
    return done.stdout


def test_evo_reads_the_runs_and_agrees_with_the_metrics(tmp_path) -> None:
    runs = {}
    for backend in ("ekf", "smoother"):
        cfg = config.override_many(
            config.load("default"),
            [("estimator.backend", backend), ("run.closed_loop_max_s", 4.0)],
        )
        runs[backend] = tmp_path / backend
        run_closed_loop(cfg, runs[backend], seed=0, progress=False)
    e, s = runs["ekf"], runs["smoother"]
    ests = (str(e / "estimate.tum"), str(s / "estimate.tum"))
    ref = str(e / "truth_at_control.tum")
    _evo("evo_traj", "tum", *ests, "--ref", ref, "--save_plot", "traj.png", cwd=tmp_path)
    assert (tmp_path / "traj_trajectories.png").stat().st_size > 0
    for backend, run in runs.items():
        pair = (str(run / "truth_at_control.tum"), str(run / "estimate.tum"))
        _evo("evo_ape", "tum", *pair, "--save_results", f"{backend}.zip", cwd=tmp_path)
        with zipfile.ZipFile(tmp_path / f"{backend}.zip") as z:  # full precision
            rmse = json.loads(z.read("stats.json"))["rmse"]
        want = json.loads((run / "metrics.json").read_text())["rms_l2_m"]
        assert rmse == pytest.approx(want, rel=1e-5, abs=1e-9), backend
    table = _evo("evo_res", "ekf.zip", "smoother.zip", "--use_filenames", cwd=tmp_path)
    assert "ekf.zip" in table and "smoother.zip" in table
