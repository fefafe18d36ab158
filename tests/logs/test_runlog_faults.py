"""Run-level faults: a killed run, a corrupted log, an unwritable or full disk."""

from __future__ import annotations

import errno
import json
import os
import signal
import subprocess
import sys
import time
import zipfile

import numpy as np
import pytest

from graphnav.cli import commands as cli
from graphnav.config.packaged import CONFIG_DIR
from graphnav.core.measurements import GyroSample
from graphnav.logs import runlog
from graphnav.logs.runlog import RunLogWriter, is_complete, read_runlog
from tests.conftest import CONFIGS, REPO

DEFAULT = str(CONFIGS / "default.toml")


def _graphnav(*args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(REPO), RERUN_TELEMETRY_ENABLED="false")
    return subprocess.run(
        [sys.executable, "-m", "graphnav.cli", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        env=env,
        cwd=REPO,
    )


def test_incremental_writer_partial_then_complete(tmp_path):
    w = RunLogWriter(chunk_rows=4)
    w.open(tmp_path, cfg={"run": {"seed": 1}}, seed=1)
    for k in range(10):
        w.add(GyroSample(k * 0.01, 0.1 * k))
    assert not is_complete(tmp_path)
    part = read_runlog(tmp_path)["gyro"]  # two whole chunks of 4
    assert part["t_s"].tolist() == pytest.approx([k * 0.01 for k in range(8)])
    w.write(tmp_path)
    assert is_complete(tmp_path)
    assert not (tmp_path / runlog.PARTIAL_DIR).exists()
    assert read_runlog(tmp_path)["gyro"]["omega_radps"].shape == (10,)


def test_partial_streams_are_cut_at_a_common_time(tmp_path):
    w = RunLogWriter(chunk_rows=5)
    w.open(tmp_path)
    for k in range(1, 21):
        w.add(GyroSample(k * 0.01, 0.0))  # 100 Hz: chunks end at 0.05, 0.10, 0.15, 0.20
        if k % 2 == 0:
            from graphnav.core.measurements import ControlCommand

            w.add(ControlCommand(k * 0.01, 0.1, 0.0))  # 50 Hz: chunks end at 0.10, 0.20
    w.add(GyroSample(0.21, 0.0))
    w.flush()
    data = read_runlog(tmp_path)
    assert float(np.max(data["gyro"]["t_s"])) == pytest.approx(0.20)
    assert float(np.max(data["command"]["t_s"])) == pytest.approx(0.20)


KILL_CONFIG = str(CONFIG_DIR / "paper_known_depth.toml")


def test_a_run_killed_at_a_random_time_leaves_a_log_info_and_replay_accept(tmp_path):
    seed = int(time.time()) % 10_000  # the random kill time, reported on failure
    rng = np.random.default_rng(seed)
    run_dir = tmp_path / "run"
    env = dict(os.environ, PYTHONPATH=str(REPO), RERUN_TELEMETRY_ENABLED="false")
    proc = subprocess.Popen(
        # Real vision on the realistic lab's Table I path (~130 s simulated, about a
        # minute of wall time or more): long enough that the kill, 0-3 s after the first
        # command chunk (~8.5 s simulated), always lands mid-run on a fast machine too.
        [sys.executable, "-m", "graphnav.cli", "run", KILL_CONFIG, "--out", str(run_dir),
         "--quiet"],
        env=env, cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 240
        while not list((run_dir / runlog.PARTIAL_DIR).glob("command.*.npz")):
            assert proc.poll() is None, "the run ended before it could be killed"
            assert time.monotonic() < deadline, "no command chunk written in 240 s"
            time.sleep(0.1)
        time.sleep(float(rng.uniform(0.0, 3.0)))
        assert proc.poll() is None, "the run ended before it could be killed"
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == -signal.SIGKILL
    assert not is_complete(run_dir), f"kill seed {seed}"
    info = _graphnav("info", str(run_dir))
    assert info.returncode == 0, f"kill seed {seed}: {info.stderr}"
    assert "INCOMPLETE" in info.stdout
    rep = _graphnav("replay", str(run_dir), "--backend", "ekf", "--out", str(tmp_path / "r"),
                    "--quiet")  # fmt: skip
    assert rep.returncode == 0, f"kill seed {seed}: {rep.stderr}"
    metrics = json.loads((tmp_path / "r" / "metrics.json").read_text())
    end = min(s["end_s"] for s in runlog.info(run_dir).values() if s["count"])
    assert metrics["duration_s"] == pytest.approx(end, abs=0.05)
    assert metrics["rms_l2_m"] is not None


@pytest.fixture(scope="module")
def small_log(tmp_path_factory):
    d = tmp_path_factory.mktemp("log")
    r = _graphnav("simulate", DEFAULT, "--out", str(d), "--quiet",
                  "--set", 'vision.mode="ideal"', "--set", "run.duration_s=2")  # fmt: skip
    assert r.returncode == 0, r.stderr
    return d


def _one_error_line(result, name: str) -> None:
    assert result.returncode == 2
    lines = [ln for ln in result.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and name in lines[0], result.stderr
    assert "Traceback" not in result.stderr


def test_truncated_npz_gives_one_line_naming_the_file(small_log, tmp_path):
    import shutil

    d = tmp_path / "log"
    shutil.copytree(small_log, d)
    data = (d / "gyro.npz").read_bytes()
    (d / "gyro.npz").write_bytes(data[: len(data) // 2])
    with pytest.raises(zipfile.BadZipFile):
        zipfile.ZipFile(d / "gyro.npz")
    _one_error_line(_graphnav("info", str(d)), "gyro.npz")
    _one_error_line(_graphnav("replay", str(d), "--backend", "ekf", "--out", str(tmp_path / "r")),
                    "gyro.npz")  # fmt: skip


def test_bad_json_gives_one_line_naming_the_file(small_log, tmp_path):
    import shutil

    d = tmp_path / "log"
    shutil.copytree(small_log, d)
    (d / "meta.json").write_text('{"schema": "graphnav-runlog", "seed": ')
    _one_error_line(_graphnav("info", str(d)), "meta.json")


def test_full_disk_gives_one_line_naming_the_file(tmp_path, monkeypatch, capsys):
    def full(path, columns):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))

    monkeypatch.setattr(runlog, "_write_npz_to", full)
    code = cli.main(["simulate", DEFAULT, "--out", str(tmp_path / "out"), "--quiet",
                     "--set", 'vision.mode="ideal"', "--set", "run.duration_s=1"])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and ".npz" in lines[0] and "No space left" in lines[0], err


def test_unwritable_output_gives_one_line_naming_the_folder():
    result = _graphnav("simulate", DEFAULT, "--out", "/proc/graphnav-no/out", "--quiet",
                       "--set", 'vision.mode="ideal"', "--set", "run.duration_s=1")  # fmt: skip
    _one_error_line(result, "/proc/graphnav-no")
