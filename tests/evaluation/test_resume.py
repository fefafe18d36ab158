"""--resume: finished runs are read back only when their receipt matches the task."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from graphnav import config
from graphnav.cli import main
from graphnav.evaluation import reuse
from graphnav.evaluation.executor import RunTask, run_tasks
from tests.conftest import CONFIGS
from tests.evaluation.faulty_task import failing, killing


def _cfg(seconds: float = 0.5) -> config.Config:
    cfg = config.load(CONFIGS / "default.toml")
    return config.apply_overrides(cfg, [f"run.closed_loop_max_s={seconds}"])


def test_the_fingerprint_names_config_backend_seed_recording_and_code() -> None:
    cfg = _cfg()
    noisier = config.apply_overrides(cfg, ["sensors.gyro.noise_density_radps_sqrthz=0.0036"])
    fp = reuse.task_fingerprint(cfg, "ekf", 0, False)
    assert fp == reuse.task_fingerprint(_cfg(), "ekf", 0, False)  # same task, same print
    assert len(fp) == 64 and int(fp, 16) >= 0
    others = {
        reuse.task_fingerprint(cfg, "smoother", 0, False),
        reuse.task_fingerprint(cfg, "ekf", 1, False),
        reuse.task_fingerprint(cfg, "ekf", 0, True),
        reuse.task_fingerprint(_cfg(0.6), "ekf", 0, False),
        reuse.task_fingerprint(noisier, "ekf", 0, False),
    }
    assert fp not in others and len(others) == 5


def test_the_code_fingerprint_covers_every_source_file(tmp_path: Path) -> None:
    """A copy of the packages with one byte changed in one module has another print."""
    import shutil

    dirs = reuse.package_dirs()
    assert [d.name for d in dirs] == list(reuse.CODE_PACKAGES)
    assert all(any(d.rglob("*.py")) for d in dirs)
    copies = []
    for d in dirs:
        shutil.copytree(d, tmp_path / d.name, ignore=shutil.ignore_patterns("__pycache__"))
        copies.append(tmp_path / d.name)
    before = reuse.sources_fingerprint(copies)
    assert before == reuse.code_fingerprint()  # the same files, wherever they are
    module = tmp_path / "vision" / "homography.py"
    module.write_text(module.read_text() + "#\n")
    assert reuse.sources_fingerprint(copies) != before


def test_a_texture_image_is_part_of_the_task(tmp_path: Path) -> None:
    import cv2

    img = (np.arange(64 * 64).reshape(64, 64) % 251).astype(np.uint8)
    cv2.imwrite(str(tmp_path / "ceiling.png"), img)
    cfg = config.apply_overrides(_cfg(), ['world.texture="image"'])
    cfg = config.apply_overrides(cfg, [f'world.texture_image="{tmp_path / "ceiling.png"}"'])
    fp = reuse.task_fingerprint(cfg, "ekf", 0, False)
    img[0, 0] ^= 1
    cv2.imwrite(str(tmp_path / "ceiling.png"), img)
    assert reuse.task_fingerprint(cfg, "ekf", 0, False) != fp


def test_a_receipt_matches_only_a_finished_run_of_the_same_task(tmp_path: Path) -> None:
    d = tmp_path / "run"
    d.mkdir()
    reuse.write_receipt(d, "a" * 64, "ekf", 0)
    assert not reuse.is_reusable(d, "a" * 64)  # no metrics.json: never finished
    (d / "metrics.json").write_text("{}")
    assert reuse.is_reusable(d, "a" * 64)
    assert not reuse.is_reusable(d, "b" * 64)
    (d / reuse.RECEIPT_FILE).write_text("not json")
    assert not reuse.is_reusable(d, "a" * 64)
    reuse.clear_receipt(d)
    assert not reuse.is_reusable(d, "a" * 64)


def test_resume_reads_finished_runs_and_runs_the_rest(tmp_path: Path) -> None:
    """Real runs on the local pool: the second pass reuses the two finished tasks (their
    folders untouched), runs the new seed and the one whose receipt no longer matches."""
    cfg = _cfg()
    tasks = [RunTask(cfg, "ekf", s, tmp_path / f"s{s}") for s in (0, 1)]
    first = run_tasks(tasks, jobs=2, progress=False)
    assert all(o.ok and not o.reused for o in first)
    for t in tasks:
        assert reuse.is_reusable(t.run_dir, reuse.task_fingerprint(cfg, "ekf", t.seed, False))
    stamp = {t.seed: (t.run_dir / "estimate.npz").stat().st_mtime_ns for t in tasks}

    again = run_tasks(tasks, jobs=2, progress=False, reuse=True)
    assert sorted(o.seed for o in again if o.reused) == [0, 1]
    by_seed = {o.seed: o for o in first}
    for o in again:
        assert o.metrics == by_seed[o.seed].metrics
        assert (tmp_path / f"s{o.seed}" / "estimate.npz").stat().st_mtime_ns == stamp[o.seed]

    # seed 2 is new; seed 1 was run with another config (its receipt no longer matches)
    cfg_other = config.apply_overrides(cfg, ["run.closed_loop_max_s=0.6"])
    more = [
        tasks[0],
        RunTask(cfg_other, "ekf", 1, tmp_path / "s1"),
        RunTask(cfg, "ekf", 2, tmp_path / "s2"),
    ]
    third = {o.seed: o for o in run_tasks(more, jobs=2, progress=False, reuse=True)}
    assert third[0].reused and not third[1].reused and not third[2].reused
    assert third[1].ok and third[2].ok
    assert third[1].metrics["duration_s"] > by_seed[1].metrics["duration_s"]
    # without --resume every task runs
    assert not any(o.reused for o in run_tasks(tasks[:1], jobs=1, progress=False))


def test_a_failed_or_interrupted_run_is_not_reused(tmp_path: Path) -> None:
    cfg = _cfg()
    task = RunTask(cfg, "ekf", 3, tmp_path / "s3")
    (out,) = run_tasks([task], jobs=1, progress=False, task=failing(("ekf", 3)))
    assert not out.ok and not (task.run_dir / reuse.RECEIPT_FILE).exists()
    (out,) = run_tasks([task], jobs=1, progress=False, reuse=True)
    assert out.ok and not out.reused
    # a run that starts again loses its receipt first: killed now, it is not "finished"
    stale_cfg = config.apply_overrides(cfg, ["run.closed_loop_max_s=0.7"])
    stale = RunTask(stale_cfg, "ekf", 3, task.run_dir)
    (out,) = run_tasks([stale], jobs=1, progress=False, task=killing(("ekf", 3)))
    assert not out.ok and not (task.run_dir / reuse.RECEIPT_FILE).exists()
    assert not reuse.is_reusable(task.run_dir, reuse.task_fingerprint(cfg, "ekf", 3, False))


def test_compare_resume_from_the_command_line(tmp_path: Path, capsys) -> None:
    out = tmp_path / "cmp"
    args = [
        "compare", str(CONFIGS / "default.toml"), "--out", str(out), "--runs", "1",
        "--backend", "ekf", "--jobs", "1", "--set", "run.closed_loop_max_s=0.5",
    ]  # fmt: skip
    assert main(args) == 0
    first = json.loads((out / "summary.json").read_text())
    capsys.readouterr()
    assert main([*args[:5], "2", *args[6:], "--resume"]) == 0
    printed = capsys.readouterr().out
    assert "1 of 2 runs reused" in printed
    assert "(1 run reused from earlier, --resume)" in (out / "report.md").read_text()
    second = json.loads((out / "summary.json").read_text())
    assert second["experiment"]["reused_runs"] == 1
    assert first["experiment"].get("reused_runs") == 0
