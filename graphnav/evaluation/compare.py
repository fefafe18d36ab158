"""``graphnav compare``: N seeded closed-loop runs per back-end (or per variant), in
parallel worker processes or on a Dask cluster (:mod:`graphnav.evaluation.executor`).

Each run writes its own folder ``OUT/runs/<backend>/<seed>/`` exactly as ``graphnav
run`` does; the parent shows a progress bar and one line per finished run. A run that
raises (``error.txt``, its traceback) or is killed (no metrics, non-zero exit code) is
reported with its seed; the other runs' results are never lost: the summary, report.md
and the figures are built from whatever ``metrics.json`` files exist.
"""

from __future__ import annotations

import dataclasses
import json
import os
import time
from pathlib import Path

from graphnav import config as config_mod
from graphnav.config import Config
from graphnav.core.errors import UserError
from graphnav.core.provenance import code_version
from graphnav.evaluation.executor import (
    RunOutcome,
    RunTask,
    TaskFn,
    closed_loop_task,
    collect_outcome,
    run_tasks,
)
from graphnav.evaluation.variants import Variant, plain

__all__ = [
    "execute_runs",
    "rebuild_report",
    "run_compare",
    "run_line",
    "summarise",
]


def execute_runs(
    cfg: Config,
    out_dir: Path,
    variants: list[Variant],
    seeds: list[int],
    *,
    jobs: int,
    rerun: bool,
    progress: bool,
    scheduler: str | None = None,
    shared_fs: bool = True,
    resume: bool = False,
    task: TaskFn = closed_loop_task,
) -> list[RunOutcome]:
    """Every (variant, seed) of one config as a task of :func:`run_tasks`; each outcome's
    ``backend`` is its variant's label (a plain back-end's label is its name).
    ``resume``: reuse the finished runs of ``out_dir`` (:mod:`graphnav.evaluation.reuse`);
    ``task``: what a worker runs per task (:mod:`graphnav.evaluation.executor`)."""
    cfgs = {v.label: v.config(cfg) for v in variants}
    tasks = [
        RunTask(
            cfgs[v.label],
            v.backend,
            s,
            out_dir / "runs" / v.label / str(s),
            rerun=rerun,
            tag=v.label,
        )
        for s in seeds
        for v in variants
    ]
    outcomes = run_tasks(
        tasks,
        jobs=jobs,
        progress=progress,
        desc="compare",
        line=run_line,
        scheduler=scheduler,
        shared_fs=shared_fs,
        reuse=resume,
        task=task,
    )
    return [dataclasses.replace(o, backend=o.tag or o.backend) for o in outcomes]


def run_line(out: RunOutcome, i: int, n: int) -> str:
    # the variant's label (its tag), so two variants of one back-end are told apart
    head = f"[{i}/{n}] {out.tag or out.backend:<14} seed {out.seed:<4}"
    if not out.ok:
        return f"{head} FAILED: {out.error}"
    m = out.metrics or {}

    def num(key: str, scale: float = 1.0, digits: int = 1) -> str:
        v = m.get(key)
        return "   n/a" if v is None else f"{scale * v:6.{digits}f}"

    return (
        f"{head} rms_l2 {num('rms_l2_m', 1000, 2)} mm  theta {num('rms_theta_deg', 1.0, 3)} deg  "
        f"path {num('path_rms_lateral_m', 1000)} mm  d* {num('depth_final_m', 1.0, 3)} m  "
        f"({out.wall_s:.0f} s)"
    )


def run_compare(
    cfg: Config,
    *,
    config_path: Path,
    out_dir: Path,
    backends: list[str],
    runs: int = 8,
    jobs: int | None = None,
    first_seed: int | None = None,
    rerun: bool = False,
    progress: bool = True,
    overrides: list[str] | None = None,
    scheduler: str | None = None,
    shared_fs: bool = True,
    variants: list[Variant] | None = None,
    reference: str | None = None,
    resume: bool = False,
    task: TaskFn = closed_loop_task,
) -> str:
    """The whole experiment; returns the report's text (also written to report.md).

    ``scheduler``: None for the local process pool, or a Dask scheduler address
    (``shared_fs``: see :func:`graphnav.evaluation.executor.run_tasks`).
    ``variants`` (:mod:`graphnav.evaluation.variants`) replace ``backends`` when given;
    the report then has an ablation against ``reference``. ``resume``: the finished
    runs of ``out_dir`` whose receipt matches are read, not run again
    (:mod:`graphnav.evaluation.reuse`). ``task``: what a worker runs per task
    (:mod:`graphnav.evaluation.executor`)."""
    from graphnav.estimators.registry import BACKENDS

    unknown = [] if variants else [b for b in backends if b not in BACKENDS]
    if unknown:
        raise UserError(
            f"--backend: unknown back-end(s) {', '.join(unknown)}; "
            f"choose from {', '.join(sorted(BACKENDS))}"
        )
    if runs < 1:
        raise UserError(f"--runs must be >= 1, got {runs}")
    from graphnav.runtime.setup import prepare_out_dir

    out_dir = prepare_out_dir(Path(out_dir))
    start = cfg.run.seed if first_seed is None else first_seed
    seeds = list(range(start, start + runs))
    jobs = jobs or os.cpu_count() or 1
    t0 = time.perf_counter()
    explicit = variants is not None
    variants = variants if variants is not None else plain(backends)
    experiment = {
        "config": str(config_path),
        "overrides": overrides or [],
        "backends": [v.label for v in variants],
        "seeds": seeds,
        "jobs": jobs,
        "scheduler": scheduler or "local",
        "date": time.strftime("%Y-%m-%d"),
        "code_version": code_version(),
    }
    if explicit:
        experiment.update(
            variants=[v.as_dict() for v in variants], reference=reference or variants[0].label
        )
    try:
        outcomes = execute_runs(
            cfg,
            out_dir,
            variants,
            seeds,
            jobs=jobs,
            rerun=rerun,
            progress=progress,
            scheduler=scheduler,
            shared_fs=shared_fs,
            resume=resume,
            task=task,
        )
    except KeyboardInterrupt:
        # Ctrl-C: the executor has stopped its processes; report what finished, then
        # let the CLI exit 130.
        experiment.update(wall_time_s=time.perf_counter() - t0, interrupted=True)
        _partial_report(cfg, out_dir, experiment)
        raise
    experiment["wall_time_s"] = time.perf_counter() - t0
    experiment["reused_runs"] = sum(o.reused for o in outcomes)
    return summarise(cfg, out_dir, outcomes, experiment)


def _partial_report(cfg: Config, out_dir: Path, experiment: dict) -> None:
    """summary.json / report.md from the runs that finished before an interrupt."""
    import sys

    outcomes = []
    for b in experiment["backends"]:
        for s in experiment["seeds"]:
            run_dir = out_dir / "runs" / b / str(s)
            if (run_dir / "metrics.json").exists():
                outcomes.append(collect_outcome(b, s, run_dir, 0, 0.0))
    experiment["seeds_planned"] = experiment["seeds"]
    experiment["seeds"] = sorted({o.seed for o in outcomes})
    if not outcomes:
        print("compare interrupted: no run had finished, no report", file=sys.stderr)
        return
    summarise(cfg, out_dir, outcomes, experiment)
    print(
        f"compare interrupted: partial report of {len(outcomes)} run(s) in {out_dir / 'report.md'}",
        file=sys.stderr,
    )


def summarise(cfg: Config, out_dir: Path, outcomes: list[RunOutcome], experiment: dict) -> str:
    """summary.json, figures/*.png and report.md from the runs' outcomes."""
    from graphnav.evaluation.report import ablation_summary, build_summary, write_report
    from graphnav.runtime.output import json_safe

    backends, seeds = experiment["backends"], experiment["seeds"]
    summary = build_summary(cfg, outcomes, backends, seeds)
    if experiment.get("variants"):
        summary["ablation"] = ablation_summary(
            outcomes, experiment["variants"], experiment["reference"]
        )
    summary["experiment"] = experiment
    summary = json_safe(summary)
    figures: list[Path] = []
    try:
        from graphnav.evaluation.figures import make_figures

        walls, regions = _map_geometry(cfg)
        ok_seeds = sorted({o.seed for o in outcomes if o.ok})
        figures = make_figures(
            out_dir,
            backends,
            [s for s in seeds if s in ok_seeds],
            walls=walls,
            regions=regions,
            true_depth_m=cfg.world.d_star_m,
        )
    except Exception as exc:  # noqa: BLE001 - figures must not lose the tables
        summary.setdefault("warnings", []).append(f"figures failed: {exc!r}")
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=2, sort_keys=True))
    return write_report(out_dir, summary, figures)


def rebuild_report(out_dir: Path) -> str:
    """``graphnav report DIR``: rebuild summary, figures and report of a finished
    comparison from its run folders (e.g. after a change to the report code)."""
    out_dir = Path(out_dir)
    try:
        old = json.loads((out_dir / "summary.json").read_text())
        experiment = old["experiment"]
    except (OSError, ValueError, KeyError):
        raise UserError(f"{out_dir}: no summary.json of a `graphnav compare` run") from None
    cfg = config_mod.apply_overrides(
        config_mod.load(experiment["config"]), experiment.get("overrides", [])
    )
    outcomes = []
    for b in experiment["backends"]:
        for s in experiment["seeds"]:
            run_dir = out_dir / "runs" / b / str(s)
            code = 0 if (run_dir / "metrics.json").exists() else None
            outcomes.append(collect_outcome(b, s, run_dir, code, 0.0))
    return summarise(cfg, out_dir, outcomes, experiment)


def _map_geometry(cfg: Config):
    """The map's walls as ((x0, y0), (x1, y1)) and forbidden regions as (K, 2) arrays,
    world frame [m]; (None, None) for a path without a map."""
    if cfg.path.kind != "map":
        return None, None
    import numpy as np

    from control.factory import make_path

    _, scene = make_path(cfg.path, cfg.base_dir)
    map_data = getattr(scene, "map", None)
    if map_data is None:
        return [], []
    walls = [(tuple(w.p0), tuple(w.p1)) for w in map_data.walls]
    return walls, [np.asarray(r.polygon_xy_m, dtype=float) for r in map_data.regions]
