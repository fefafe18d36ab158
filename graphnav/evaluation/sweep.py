"""``graphnav sweep SWEEP.toml --out DIR``: a grid of config overrides x back-ends x seeds.

The sweep file (format in :mod:`graphnav.evaluation.sweep_spec`) is loaded and every
point validated first; then each (point, back-end, seed) runs as one task of the
shared executor (:func:`graphnav.evaluation.executor.run_tasks`: a local process
pool, or a Dask cluster with ``--scheduler``). Outputs in DIR:

- ``runs/<task key[:16]>/``: each task's run folder (as ``graphnav run`` writes it;
  without a shared filesystem, only the files a report reads);
- ``tasks.jsonl``: the journal, one line per finished task (``--resume`` reads it);
- ``results.parquet``: one row per task (:mod:`graphnav.evaluation.sweep_results`);
- ``sweep.json``: what was run (file, base config, overrides, points, executor);
- ``sweep.md`` and ``figures/``: :mod:`graphnav.evaluation.sweep_report`.

A failed task is recorded with its error (``status = "failed"``) and the sweep goes
on; ``--resume`` runs again the tasks that failed or never finished.
"""

from __future__ import annotations

import json
import os
import time
import uuid
from pathlib import Path

from graphnav.core.errors import UserError
from graphnav.core.provenance import code_version
from graphnav.evaluation.executor import RunOutcome, RunTask, TaskFn, closed_loop_task, run_tasks
from graphnav.evaluation.sweep_results import (
    JOURNAL_FILE,
    RESULTS_FILE,
    append_journal,
    read_journal,
    result_row,
    write_results,
)
from graphnav.evaluation.sweep_spec import SweepSpec, SweepTask, load_sweep

__all__ = [
    "build_rows",
    "journal_entry",
    "run_sweep",
]


def _task_line(tasks_by_key: dict[str, SweepTask], spec: SweepSpec):
    def line(out: RunOutcome, i: int, n: int) -> str:
        t = tasks_by_key[out.tag]
        params = " ".join(f"{k}={json.dumps(spec.value(t.point, k))}" for k in spec.swept_keys)
        head = f"[{i}/{n}] point {t.point.index} {params} {t.backend} seed {t.seed}".rstrip()
        if not out.ok:
            return f"{head}: FAILED: {out.error}"
        rms = (out.metrics or {}).get("rms_l2_m")
        rms_txt = "n/a" if rms is None else f"{1000 * rms:.2f} mm"
        return f"{head}: rms_l2 {rms_txt} ({out.wall_s:.1f} s)"

    return line


def journal_entry(task: SweepTask, out: RunOutcome, out_dir: Path, session: str) -> dict:
    return {
        "task_key": task.key,
        "point": task.point.index,
        "overrides": [[k, v] for k, v in task.point.overrides],
        "backend": task.backend,
        "seed": task.seed,
        "status": "ok" if out.ok else "failed",
        "error": out.error,
        "metrics": out.metrics,
        "wall_s": out.wall_s,
        "cpu_s": out.cpu_s,
        "worker": out.worker,
        "run_dir": os.path.relpath(Path(out.run_dir).resolve(), out_dir.resolve()),
        "session": session,
        "finished_unix_s": time.time(),
    }


def build_rows(spec: SweepSpec, journal: dict[str, dict]) -> list[dict]:
    """Rows of results.parquet: the current sweep's finished tasks, sorted by point,
    back-end (file order) and seed."""
    rows = []
    for task in sorted(
        spec.tasks(),
        key=lambda t: (t.point.index, spec.backends.index(t.backend), t.seed),
    ):
        entry = journal.get(task.key)
        if entry is not None:
            swept = {k: spec.value(task.point, k) for k in spec.swept_keys}
            rows.append(result_row(entry, swept))
    return rows


def run_sweep(
    sweep_path: str | Path,
    *,
    out_dir: Path,
    scheduler: str | None = None,
    jobs: int | None = None,
    resume: bool = False,
    shared_fs: bool = True,
    overrides: list[str] | None = None,
    progress: bool = True,
    task: TaskFn = closed_loop_task,
) -> str:
    """The whole sweep; returns sweep.md's text. ``task``: what a worker runs per task
    (:mod:`graphnav.evaluation.executor`)."""
    from graphnav.runtime.setup import prepare_out_dir

    spec = load_sweep(sweep_path, overrides)  # validates everything before any task
    out_dir = prepare_out_dir(Path(out_dir))
    journal_path = out_dir / JOURNAL_FILE
    if journal_path.exists() and not resume:
        raise UserError(
            f"--out {out_dir}: holds a sweep already ({JOURNAL_FILE}); pass --resume to "
            "continue it, or choose another folder"
        )
    journal = read_journal(journal_path)
    tasks = spec.tasks()
    todo = [t for t in tasks if journal.get(t.key, {}).get("status") != "ok"]
    jobs = jobs or os.cpu_count() or 1
    session = uuid.uuid4().hex[:8]
    print(
        f"sweep {spec.path.name}: {len(spec.points)} points x {len(spec.backends)} back-ends x "
        f"{len(spec.seeds)} seeds = {len(tasks)} tasks; {len(tasks) - len(todo)} finished "
        f"before, {len(todo)} to run on {scheduler or f'{jobs} local processes'}",
        flush=True,
    )
    by_key = {t.key: t for t in tasks}

    def run_dir(t: SweepTask) -> Path:
        return out_dir / "runs" / t.run_dir_name

    def record(out: RunOutcome) -> None:
        entry = journal_entry(by_key[out.tag], out, out_dir, session)
        append_journal(journal_path, entry)
        journal[entry["task_key"]] = entry

    t0 = time.perf_counter()
    try:
        run_tasks(
            [RunTask(t.point.cfg, t.backend, t.seed, run_dir(t), tag=t.key) for t in todo],
            jobs=jobs,
            progress=progress,
            desc="sweep",
            line=_task_line(by_key, spec) if progress else None,
            scheduler=scheduler,
            shared_fs=shared_fs,
            on_outcome=record,
            task=task,
        )
    finally:
        # Also after Ctrl-C: the table holds whatever finished.
        rows = build_rows(spec, journal)
        write_results(out_dir / RESULTS_FILE, rows)
    manifest = {
        "sweep_file": str(spec.path),
        "config": str(spec.config_path),
        "backends": list(spec.backends),
        "seeds": list(spec.seeds),
        "fixed_overrides": [[k, v] for k, v in spec.fixed],
        "swept_keys": list(spec.swept_keys),
        "points": [
            {"point": p.index, "overrides": [[k, v] for k, v in p.overrides]} for p in spec.points
        ],
        "tasks": len(tasks),
        "ran_now": len(todo),
        "session": session,
        "scheduler": scheduler or "local",
        "jobs": None if scheduler else jobs,
        "shared_fs": shared_fs,
        "wall_time_s": time.perf_counter() - t0,
        "date": time.strftime("%Y-%m-%d"),
        "code_version": code_version(),
    }
    (out_dir / "sweep.json").write_text(json.dumps(manifest, indent=2))
    from graphnav.evaluation.sweep_report import write_sweep_report

    return write_sweep_report(out_dir, spec, rows, manifest)
