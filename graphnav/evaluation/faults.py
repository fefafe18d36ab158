"""``graphnav faults``: the closed loop under each fault of a catalogue, per back-end.

The catalogue is the ``[[faults]]`` list of the config (e.g.
graphnav/configs/faults.toml). For each back-end, one run without faults (the
reference) and one run per fault (that fault alone) go to
:func:`graphnav.evaluation.executor.run_tasks` as one task list. Every run has the same
seed, so the runs share their noise processes. Per (fault, back-end) row:

* ``crashed``: the run raised or died (its error line);
* ``nan_estimates``: control ticks whose estimate (x, y, theta) is not finite;
* ``max_error_m``: the largest position error |p_est - p_true| inside the fault window
  [onset_s, onset_s + duration_s];
* ``recover_s``: time after the window's end until the error is back within
  ``ratio`` (2) x the reference run's error at the same control tick AND stays there
  until the end of the run; None (never) when it does not recover;
* ``ratio_2s``: error / reference error at the first control tick >= end + 2 s
  (recovered within 2 s means ratio_2s <= 2; otherwise, by how much it misses);
* ``final_error_m`` and ``final_ratio``: the error at the last control tick, and its
  ratio to the reference's;
* ``safe_stop``: the ``safe_stop`` record of the run's metrics.json (None = not fired).

Writes OUT/faults.json (rows + experiment) and OUT/faults.md (the table).
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import re
import time
from pathlib import Path

import numpy as np

from graphnav.config import Config
from graphnav.core.errors import UserError
from graphnav.core.provenance import code_version
from graphnav.evaluation.executor import RunOutcome, RunTask, collect_outcome, run_tasks

__all__ = [
    "REFERENCE",
    "fault_row",
    "fault_tasks",
    "position_error",
    "recovery_time_s",
    "render_table",
    "run_faults",
]

REFERENCE = "fault-free"


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "-", text).strip("-") or "fault"


def fault_tasks(cfg: Config, out_dir: Path, backends: list[str]) -> list[RunTask]:
    """The fault-free run and one run per fault, per back-end (tag = fault label)."""
    base = dataclasses.replace(cfg, faults=())
    tasks = []
    for b in backends:
        tasks.append(
            RunTask(base, b, cfg.run.seed, out_dir / "runs" / b / REFERENCE, tag=REFERENCE)
        )
        for i, f in enumerate(cfg.faults):
            run_dir = out_dir / "runs" / b / f"{i:02d}-{_slug(f.label)}"
            tasks.append(
                RunTask(
                    dataclasses.replace(cfg, faults=(f,)), b, cfg.run.seed, run_dir, tag=f.label
                )
            )
    return tasks


def position_error(run_dir: Path) -> tuple[np.ndarray, np.ndarray, int]:
    """(t_s, |p_est - p_true| [m], number of non-finite estimates) at the control ticks."""
    from graphnav.logs.runlog import read_npz

    est = read_npz(run_dir / "estimate.npz")
    truth = read_npz(run_dir / "truth_at_control.npz")
    n = min(len(est["t_s"]), len(truth["t_s"]))
    ex, ey, eth = est["x_m"][:n], est["y_m"][:n], est["theta_rad"][:n]
    bad = ~(np.isfinite(ex) & np.isfinite(ey) & np.isfinite(eth))
    err = np.hypot(ex - truth["x_m"][:n], ey - truth["y_m"][:n])
    return np.asarray(truth["t_s"][:n], dtype=float), err, int(np.count_nonzero(bad))


def recovery_time_s(
    t_s: np.ndarray, err_m: np.ndarray, ref_m: np.ndarray, end_s: float, ratio: float = 2.0
) -> float | None:
    """Seconds after ``end_s`` until ``err <= ratio * ref`` holds for the rest of the run
    (0 when it holds from ``end_s`` on; None when it does not hold at the last tick).
    A non-finite error counts as not recovered."""
    ok = np.isfinite(err_m) & (err_m <= ratio * ref_m)
    after = t_s >= end_s - 1e-9
    if not np.any(after) or not ok[-1]:
        return None
    bad = np.nonzero(after & ~ok)[0]
    if bad.size == 0:
        return 0.0
    i = bad[-1] + 1  # first tick of the final run of good ticks
    return float(t_s[i] - end_s)


def fault_row(fault, outcome: RunOutcome, ref: tuple[np.ndarray, np.ndarray] | None) -> dict:
    """One table row (see the module docstring)."""
    row = {
        "fault": fault.label,
        "kind": fault.kind,
        "backend": outcome.backend,
        "onset_s": fault.onset_s,
        "duration_s": fault.duration_s,
        "crashed": not outcome.ok,
        "error": outcome.error,
        "nan_estimates": None,
        "max_error_m": None,
        "recover_s": None,
        "ratio_2s": None,
        "final_error_m": None,
        "final_ratio": None,
        "safe_stop": None,
        "rejected_samples": None,
    }
    if not outcome.ok:
        if outcome.error.startswith("not run"):
            row["crashed"] = None  # unknown: the run never started
        return row
    t, err, n_bad = position_error(Path(outcome.run_dir))
    m = outcome.metrics or {}
    row.update(
        nan_estimates=n_bad,
        safe_stop=m.get("safe_stop"),
        rejected_samples=m.get("rejected_samples"),
    )
    window = (t >= fault.onset_s - 1e-9) & (t <= fault.end_s + 1e-9)
    if np.any(window):
        w = err[window]
        row["max_error_m"] = float(np.max(np.where(np.isfinite(w), w, np.inf)))
    if err.size:
        row["final_error_m"] = float(err[-1])
    if ref is not None and err.size:
        t_ref, e_ref = ref
        n = min(len(t), len(t_ref))
        if n and np.allclose(t[:n], t_ref[:n], atol=1e-6):
            row["recover_s"] = recovery_time_s(t[:n], err[:n], e_ref[:n], fault.end_s)
            row["final_ratio"] = float(err[n - 1] / e_ref[n - 1]) if e_ref[n - 1] > 0 else None
            i2 = np.nonzero(t[:n] >= fault.end_s + 2.0 - 1e-9)[0]
            if i2.size and e_ref[i2[0]] > 0:
                row["ratio_2s"] = float(err[i2[0]] / e_ref[i2[0]])
            row["reference_final_error_m"] = float(e_ref[n - 1])
    return row


def _fmt(v, spec: str, scale: float = 1.0, none: str = "never") -> str:
    if v is None:
        return none
    return format(v * scale, spec)


def render_table(rows: list[dict]) -> str:
    """The markdown table of faults.md."""
    head = (
        "| fault | back-end | window [s] | crashed | NaN est. | max err in fault [mm] | "
        "recovered after end [s] | err / fault-free at end + 2 s | final err [mm] | "
        "final / fault-free | rejected | safe stop |\n"
        "|---|---|---|---|---|---|---|---|---|---|---|---|\n"
    )
    lines = []
    for r in rows:
        stop = r["safe_stop"]
        stop_txt = f"{stop['t_s']:.2f} s: {stop['reason']}" if stop else "no"
        window = f"{r['onset_s']:g}-{r['onset_s'] + r['duration_s']:g}"
        head_cells = f"| {r['fault']} | {r['backend']} | {window}"
        if r["crashed"] is None:
            lines.append(f"{head_cells} | {r['error']} | | | | | | | | |")
            continue
        if r["crashed"]:
            lines.append(f"{head_cells} | **yes**: {r['error']} | | | | | | | | |")
            continue
        if r.get("reference"):
            err = _fmt(r["final_error_m"], ".1f", 1e3, "n/a")
            n_rej = str(r["rejected_samples"])
            cells = ("no", str(r["nan_estimates"]), "-", "-", "-", err, "1", n_rej, stop_txt)
            lines.append(f"| {r['fault']} | {r['backend']} | - | " + " | ".join(cells) + " |")
            continue
        cells = (
            "no",
            str(r["nan_estimates"]),
            _fmt(r["max_error_m"], ".1f", 1e3, "n/a"),
            _fmt(r["recover_s"], ".2f"),
            _fmt(r.get("ratio_2s"), ".2f", 1.0, "n/a"),
            _fmt(r["final_error_m"], ".1f", 1e3, "n/a"),
            _fmt(r["final_ratio"], ".2f", 1.0, "n/a"),
            str(r["rejected_samples"]),
            stop_txt,
        )
        lines.append(f"{head_cells} | " + " | ".join(cells) + " |")
    return head + "\n".join(lines) + "\n"


def run_faults(
    cfg: Config,
    *,
    config_path: Path,
    out_dir: Path,
    backends: list[str],
    jobs: int | None = None,
    progress: bool = True,
    overrides: list[str] | None = None,
    report_only: bool = False,
    only: list[str] | None = None,
    scheduler: str | None = None,
    shared_fs: bool = True,
    resume: bool = False,
) -> str:
    """The whole catalogue; returns faults.md's text (also written with faults.json).

    ``report_only``: run nothing, rebuild the report from the run folders in ``out_dir``
    (runs without metrics.json are reported as not run). ``only``: run just these fault
    labels (and the fault-free run where it has no metrics.json yet); the report takes
    the other rows from the run folders. ``resume``: the finished runs of ``out_dir``
    whose receipt matches are read, not run again (:mod:`graphnav.evaluation.reuse`)."""
    from graphnav.estimators.registry import BACKENDS
    from graphnav.runtime.output import json_safe
    from graphnav.runtime.setup import prepare_out_dir

    unknown = [b for b in backends if b not in BACKENDS]
    if unknown:
        raise UserError(
            f"--backend: unknown back-end(s) {', '.join(unknown)}; "
            f"choose from {', '.join(sorted(BACKENDS))}"
        )
    if not cfg.faults:
        raise UserError(
            f"{config_path}: no [[faults]] tables (the catalogue); see graphnav/configs/faults.toml"
        )
    out_dir = prepare_out_dir(Path(out_dir))
    jobs = jobs or os.cpu_count() or 1
    tasks = fault_tasks(cfg, out_dir, backends)
    to_run = tasks
    if only:
        unknown = sorted(set(only) - {f.label for f in cfg.faults})
        if unknown:
            raise UserError(f"--only: no fault labelled {', '.join(unknown)} in {config_path}")
        to_run = [
            t
            for t in tasks
            if t.tag in only
            or (t.tag == REFERENCE and not (Path(t.run_dir) / "metrics.json").exists())
        ]
    t0 = time.perf_counter()
    interrupted = False
    try:
        outcomes = (
            []
            if report_only
            else run_tasks(
                to_run,
                jobs=jobs,
                progress=progress,
                scheduler=scheduler,
                shared_fs=shared_fs,
                desc="faults",
                line=_line if progress else None,
                reuse=resume,
            )
        )
    except KeyboardInterrupt:
        # Ctrl-C: report the runs that finished (the others are marked not run).
        interrupted = True
        outcomes = []
    wall_s = time.perf_counter() - t0
    by_key = {(o.backend, Path(o.run_dir)): o for o in outcomes}
    for t in tasks:
        if (t.backend, Path(t.run_dir)) not in by_key:
            done = (Path(t.run_dir) / "metrics.json").exists()
            out = collect_outcome(t.backend, t.seed, Path(t.run_dir), 0 if done else None, 0.0)
            if not done and not (Path(t.run_dir) / "error.txt").exists():
                out.error = "not run" if report_only else "not run (interrupted)"
            by_key[(t.backend, Path(t.run_dir))] = out
    rows = []
    for b in backends:
        ref_task, *fault_tasks_b = [t for t in tasks if t.backend == b]
        ref_out = by_key[(b, Path(ref_task.run_dir))]
        ref = None
        if ref_out.ok:
            t_ref, e_ref, _ = position_error(Path(ref_out.run_dir))
            ref = (t_ref, e_ref)
        ref_row = fault_row(
            dataclasses.replace(cfg.faults[0], name=REFERENCE, onset_s=0.0, duration_s=0.0),
            ref_out,
            None,
        )
        ref_row["kind"] = REFERENCE
        ref_row["reference"] = ref_out.ok
        rows.append(ref_row)
        for task, fault in zip(fault_tasks_b, cfg.faults):
            rows.append(fault_row(fault, by_key[(b, Path(task.run_dir))], ref))
    experiment = {
        "config": str(config_path),
        "overrides": overrides or [],
        "backends": backends,
        "seed": cfg.run.seed,
        "duration_s": cfg.run.closed_loop_max_s,
        "jobs": jobs,
        "wall_time_s": wall_s,
        "date": time.strftime("%Y-%m-%d"),
        "code_version": code_version(),
        "interrupted": interrupted,
        "report_only": report_only,
    }
    (out_dir / "faults.json").write_text(
        json.dumps(json_safe({"experiment": experiment, "rows": rows}), indent=2, sort_keys=True)
    )
    text = (
        f"# Fault catalogue: {config_path}\n\n"
        f"{len(tasks)} runs ({', '.join(backends)}; seed {cfg.run.seed}; "
        f"{_duration_text(cfg)}), {jobs} jobs, {wall_s:.0f} s wall.\n"
        "Errors are position errors |p_est - p_true| at the control ticks; 'recovered' = "
        "back within 2x the fault-free run's error at the same tick and staying there.\n\n"
        + render_table(rows)
    )
    if interrupted:
        text = (
            "**Interrupted**: rows marked crashed 'not run (interrupted)' did not run.\n\n" + text
        )
    (out_dir / "faults.md").write_text(text)
    if interrupted:
        print(text)
        raise KeyboardInterrupt
    return text


def _duration_text(cfg: Config) -> str:
    d = cfg.run.closed_loop_max_s
    return f"{d:g} s runs" if d > 0 else "runs to the end of the path"


def _line(out: RunOutcome, i: int, n: int) -> str:
    head = f"[{i}/{n}] {out.backend:<9} {out.tag:<26}"
    if not out.ok:
        return f"{head} FAILED: {out.error}"
    m = out.metrics or {}
    rms = m.get("rms_l2_m")
    rms_txt = "n/a" if rms is None or not math.isfinite(rms) else f"{rms * 1e3:.2f} mm"
    return f"{head} rms_l2 {rms_txt}  ({out.wall_s:.0f} s)"
