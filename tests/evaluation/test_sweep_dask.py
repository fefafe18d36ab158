"""`graphnav sweep` on a real Dask LocalCluster (2 worker processes) and locally.

2 grid points x 2 back-ends x 2 seeds, ideal vision, 2 s of closed loop per run.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from graphnav.evaluation.executor import REPORT_FILES
from graphnav.evaluation.reuse import RECEIPT_FILE
from graphnav.evaluation.sweep_results import is_timing_column, read_journal, read_results
from tests.conftest import CONFIGS, REPO
from tests.evaluation.faulty_task import failing

distributed = pytest.importorskip("distributed")

SWEEP = f"""
config = "{CONFIGS / "paper_known_depth.toml"}"
backends = ["ekf", "smoother"]
seeds = [3, 4]

[set]
"vision.mode" = "ideal"
"run.closed_loop_max_s" = {{max_s}}

[grid]
"sensors.gyro.noise_density_radps_sqrthz" = [0.0035, 0.007]
"""


def sweep_file(tmp_path: Path, max_s: float = 2.0) -> Path:
    path = tmp_path / "small.toml"
    path.write_text(SWEEP.replace("{max_s}", str(max_s)))
    return path


def cli(*args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(REPO), "RERUN_TELEMETRY_ENABLED": "false"}
    return subprocess.run(
        [sys.executable, "-m", "graphnav.cli", "sweep", *args],
        capture_output=True,
        text=True,
        env=env,
        timeout=timeout,
    )


def comparable(rows: list[dict]) -> list[dict]:
    return [{k: v for k, v in r.items() if not is_timing_column(k)} for r in rows]


@pytest.fixture(scope="module")
def cluster():
    from distributed import LocalCluster

    with LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0"
    ) as c:
        yield c


@pytest.fixture(scope="module")
def local_rows(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("sweep_local")
    proc = cli(str(sweep_file(tmp)), "--out", str(tmp / "out"), "--jobs", "2", "--quiet")
    assert proc.returncode == 0, proc.stderr[-3000:]
    return read_results(tmp / "out" / "results.parquet")


def test_dask_sweep_equals_the_local_sweep(cluster, local_rows, tmp_path):
    out = tmp_path / "out"
    proc = cli(
        str(sweep_file(tmp_path)), "--out", str(out), "--scheduler", cluster.scheduler_address
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "dashboard" in proc.stderr
    rows = read_results(out / "results.parquet")
    assert len(rows) == 8 and all(r["status"] == "ok" for r in rows)
    assert {(r["point"], r["backend"], r["seed"]) for r in rows} == {
        (p, b, s) for p in (1, 2) for b in ("ekf", "smoother") for s in (3, 4)
    }
    assert {r["sensors.gyro.noise_density_radps_sqrthz"] for r in rows} == {0.0035, 0.007}
    assert all(r["worker"] and "pid" in r["worker"] for r in rows)
    assert isinstance(rows[0]["latency_us.median"], float)  # nested metrics flattened
    assert comparable(rows) == comparable(local_rows)
    # The two noise levels give different results (the grid reached the runs).
    by_point = {r["point"]: r["rms_theta_deg"] for r in rows if r["backend"] == "ekf"}
    assert by_point[1] != by_point[2]
    report = (out / "sweep.md").read_text()
    assert "Paired difference smoother − ekf" in report
    for name in ("vs_", "paired_vs_"):
        png = out / "figures" / f"{name}sensors.gyro.noise_density_radps_sqrthz.png"
        assert png.stat().st_size > 10_000


def test_dask_without_shared_filesystem_returns_the_report_files(cluster, local_rows, tmp_path):
    out = tmp_path / "out"
    proc = cli(
        str(sweep_file(tmp_path)),
        "--out",
        str(out),
        "--scheduler",
        cluster.scheduler_address,
        "--no-shared-fs",
        "--quiet",
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    rows = read_results(out / "results.parquet")
    assert comparable(rows) == comparable(local_rows)
    for r in rows:
        files = {p.name for p in (out / r["run_dir"]).iterdir()}
        assert {"metrics.json", "estimate.npz", "latency.npz"} <= files
        # the run log streams stayed on the worker; the client adds the task's receipt
        assert RECEIPT_FILE in files
        assert files <= {*REPORT_FILES, RECEIPT_FILE}


# slow: with these the default run exceeds its 10-minute budget on 2 cores; the two Dask
# equivalence tests above stay in it, the fault-tolerance ones run with `pytest -m slow`.
@pytest.mark.slow
def test_resume_after_a_killed_sweep_runs_only_the_missing_tasks(cluster, local_rows, tmp_path):
    out = tmp_path / "out"
    env = {**os.environ, "PYTHONPATH": str(REPO), "RERUN_TELEMETRY_ENABLED": "false"}
    args = [sys.executable, "-m", "graphnav.cli", "sweep", str(sweep_file(tmp_path))]
    args += ["--out", str(out), "--scheduler", cluster.scheduler_address, "--quiet"]
    proc = subprocess.Popen(
        args, env=env, start_new_session=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE
    )
    journal = out / "tasks.jsonl"
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline and proc.poll() is None:
        if journal.exists() and len(read_journal(journal)) >= 3:
            break
        time.sleep(0.02)
    assert proc.poll() is None, "the sweep finished before it could be killed"
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    done_before = read_journal(journal)
    assert 3 <= len(done_before) < 8
    # Without --resume an existing sweep folder is refused.
    again = cli(str(sweep_file(tmp_path)), "--out", str(out), "--quiet")
    assert again.returncode == 2 and "--resume" in again.stderr
    resumed = cli(
        str(sweep_file(tmp_path)),
        "--out",
        str(out),
        "--scheduler",
        cluster.scheduler_address,
        "--resume",
        "--quiet",
    )
    assert resumed.returncode == 0, resumed.stderr[-3000:]
    assert f"{len(done_before)} finished before, {8 - len(done_before)} to run" in resumed.stdout
    after = read_journal(journal)
    assert len(after) == 8
    for key, entry in done_before.items():
        assert after[key]["session"] == entry["session"]  # not run again
    sessions = {e["session"] for e in after.values()}
    assert len(sessions) == 2
    rows = read_results(out / "results.parquet")
    assert comparable(rows) == comparable(local_rows)


@pytest.mark.slow  # see test_resume_after_a_killed_sweep_runs_only_the_missing_tasks
def test_compare_on_the_cluster_without_shared_fs_builds_its_report(cluster, tmp_path):
    out = tmp_path / "cmp"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "graphnav.cli",
            "compare",
            str(CONFIGS / "paper_known_depth.toml"),
            "--runs",
            "1",
            "--out",
            str(out),
            "--scheduler",
            cluster.scheduler_address,
            "--no-shared-fs",
            "--quiet",
            "--set",
            'vision.mode="ideal"',
            "--set",
            "run.closed_loop_max_s=2.0",
        ],
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHONPATH": str(REPO), "RERUN_TELEMETRY_ENABLED": "false"},
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["backends"]["ekf"]["runs_ok"] == 1
    assert summary["backends"]["smoother"]["runs_ok"] == 1
    assert summary["experiment"]["scheduler"] == cluster.scheduler_address
    assert (out / "figures" / "path_xy.png").stat().st_size > 10_000
    assert not (out / "runs" / "ekf" / "0" / "groundtruth.npz").exists()


@pytest.mark.slow  # see test_resume_after_a_killed_sweep_runs_only_the_missing_tasks
def test_a_task_whose_worker_is_killed_is_retried_and_the_sweep_completes(cluster, tmp_path):
    # Runs last in this module: the nanny restarts the killed worker process.
    from graphnav.evaluation.sweep import run_sweep

    out = tmp_path / "out"
    killed: list[tuple[Path, int]] = []

    def kill_first_worker() -> None:
        deadline = time.monotonic() + 240
        while time.monotonic() < deadline and not killed:
            for attempts in (out / "runs").glob("*/attempts.jsonl"):
                text = attempts.read_text()
                if not text.endswith("\n"):
                    continue  # being written
                first = json.loads(text.splitlines()[0])
                pid = int(first["worker"].rsplit(" ", 1)[-1])
                os.kill(pid, signal.SIGKILL)
                killed.append((attempts, pid))
                return
            time.sleep(0.01)

    killer = threading.Thread(target=kill_first_worker)
    killer.start()
    run_sweep(
        sweep_file(tmp_path, max_s=4.0),
        out_dir=out,
        scheduler=cluster.scheduler_address,
        progress=False,
    )
    killer.join()
    assert killed, "no task started"
    attempts_file, pid = killed[0]
    attempts = [json.loads(x) for x in attempts_file.read_text().splitlines()]
    assert len(attempts) == 2 and attempts[1]["worker"] != attempts[0]["worker"]
    rows = read_results(out / "results.parquet")
    assert len(rows) == 8 and all(r["status"] == "ok" for r in rows), [r["error"] for r in rows]
    retried = [r for r in rows if (out / r["run_dir"]) == attempts_file.parent]
    assert retried and retried[0]["worker"] == attempts[1]["worker"]


@pytest.mark.slow  # see test_resume_after_a_killed_sweep_runs_only_the_missing_tasks
def test_a_failed_task_is_recorded_and_run_again_on_resume(tmp_path, capsys):
    from graphnav.evaluation.sweep import run_sweep

    path = tmp_path / "fail.toml"
    path.write_text(
        f'config = "{CONFIGS / "paper_known_depth.toml"}"\nbackends = ["ekf"]\nseeds = [0, 1]\n'
        '[set]\n"vision.mode" = "ideal"\n"run.closed_loop_max_s" = 1.0\n'
    )
    out = tmp_path / "out"
    run_sweep(path, out_dir=out, jobs=2, progress=False, task=failing(("ekf", 1)))
    rows = {r["seed"]: r for r in read_results(out / "results.parquet")}
    assert rows[0]["status"] == "ok" and rows[1]["status"] == "failed"
    assert "injected failure" in rows[1]["error"] and rows[1]["rms_l2_m"] is None
    assert "## Failed runs" in (out / "sweep.md").read_text()
    capsys.readouterr()
    run_sweep(path, out_dir=out, jobs=2, progress=False, resume=True)
    assert "1 finished before, 1 to run" in capsys.readouterr().out
    rows = {r["seed"]: r for r in read_results(out / "results.parquet")}
    assert rows[1]["status"] == "ok" and rows[1]["error"] == ""
