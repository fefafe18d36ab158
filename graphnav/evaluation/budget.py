"""``graphnav budget``: which error source costs what.

For a config (a protocol, e.g. the Table I one) and a registry of error sources
(:mod:`graphnav.evaluation.budget_registry`), the budget runs the protocol with every
source on (``all``), every source off (``none``), each source alone (``alone:X``) and
all but each one (``allbut:X``), for ``runs`` seeds and each back-end. Every run is one
task of :func:`graphnav.evaluation.executor.run_tasks`, all variants in ONE task list
(so ``jobs`` processes stay busy to the end). The same seeds serve every variant: the
noise streams are seeded by (seed, stream name), so variants differ only by the
switched sources and their differences are paired.

Outputs in ``OUT``: ``runs/<variant>/<backend>/<seed>/`` (what ``graphnav run``
writes), ``budget.json``, ``budget.md`` and ``budget.png``.

Share of a source X (per back-end, per error measure E = mean RMS L2 or RMS theta over
the seeds): its marginal contribution to the full lab,

    share(X) = (E[all] - E[allbut:X]) / E[all],

the fraction of the error that disappears when only X is switched off. Shares need
not add up to 100 %: sources interact (errors add in quadrature, not linearly), and
``none`` keeps what no registered source explains. The ``alone`` figures, E[alone:X]
against E[none], show what X does on an otherwise ideal lab.
"""

from __future__ import annotations

import json
import math
import os
import time
from pathlib import Path

import numpy as np

from graphnav.config import Config
from graphnav.core.errors import UserError
from graphnav.core.provenance import code_version
from graphnav.evaluation.budget_registry import (
    DEFAULT_REGISTRY,
    Source,
    Variant,
    build_variants,
    load_registry,
)
from graphnav.evaluation.executor import RunOutcome, RunTask, run_tasks

__all__ = [
    "MEASURES",
    "render_markdown",
    "run_budget",
    "summarise",
    "write_budget",
]

MEASURES = (("rms_l2_m", 1000.0, "RMS L2 [mm]"), ("rms_theta_deg", 1.0, "RMS theta [deg]"))


def run_budget(
    cfg: Config,
    *,
    config_path: Path,
    out_dir: Path,
    registry: Path | None = None,
    backends: list[str],
    runs: int = 4,
    jobs: int | None = None,
    first_seed: int | None = None,
    progress: bool = True,
    overrides: list[str] | None = None,
    kinds: tuple[str, ...] = ("alone", "allbut"),
    scheduler: str | None = None,
    shared_fs: bool = True,
    resume: bool = False,
) -> str:
    """The whole budget; returns budget.md's text. Registry errors stop it before any run.
    ``kinds`` limits the per-source variants (``all`` and ``none`` always run);
    ``scheduler``/``shared_fs`` pick the executor (:func:`run_tasks`); ``resume`` reads
    the finished runs of ``out_dir`` instead of running them again
    (:mod:`graphnav.evaluation.reuse`)."""
    from graphnav.estimators.registry import BACKENDS
    from graphnav.runtime.setup import prepare_out_dir

    unknown = [b for b in backends if b not in BACKENDS]
    if unknown or not backends:
        raise UserError(
            f"--backend: unknown back-end(s) {', '.join(unknown) or '(none given)'}; "
            f"choose from {', '.join(sorted(BACKENDS))}"
        )
    if runs < 1:
        raise UserError(f"--runs must be >= 1, got {runs}")
    registry = Path(registry) if registry is not None else DEFAULT_REGISTRY
    sources = load_registry(registry)
    variants = build_variants(cfg, sources, registry, tuple(kinds))
    out_dir = prepare_out_dir(Path(out_dir))
    start = cfg.run.seed if first_seed is None else first_seed
    seeds = list(range(start, start + runs))
    jobs = jobs or os.cpu_count() or 1
    tasks = [
        RunTask(v.cfg, b, s, out_dir / "runs" / v.dir_name / b / str(s), tag=v.name)
        for s in seeds
        for v in variants
        for b in backends
    ]
    t0 = time.perf_counter()
    outcomes = run_tasks(
        tasks,
        jobs=jobs,
        progress=progress,
        desc="budget",
        line=_line,
        scheduler=scheduler,
        shared_fs=shared_fs,
        reuse=resume,
    )
    wall_s = time.perf_counter() - t0
    n_reused = sum(o.reused for o in outcomes)
    cpu = [o.metrics.get("cpu_time_s") for o in outcomes if o.ok and o.metrics]
    cpu = [c for c in cpu if c is not None]
    experiment = {
        "config": str(config_path),
        "overrides": overrides or [],
        "registry": str(registry),
        "backends": backends,
        "seeds": seeds,
        "jobs": jobs,
        "kinds": list(kinds),
        "runs_total": len(tasks),
        "reused_runs": n_reused,
        "wall_time_s": wall_s,
        "wall_time_per_run_s": wall_s * jobs / max(len(tasks) - n_reused, 1),
        "cpu_time_per_run_s_mean": float(np.mean(cpu)) if cpu else float("nan"),
        "date": time.strftime("%Y-%m-%d"),
        "code_version": code_version(),
    }
    return write_budget(out_dir, sources, variants, backends, outcomes, experiment)


def _line(out: RunOutcome, i: int, n: int) -> str:
    head = f"[{i}/{n}] {out.tag:<32} {out.backend:<9} seed {out.seed:<4}"
    if not out.ok:
        return f"{head} FAILED: {out.error}"
    m = out.metrics or {}
    l2, th = m.get("rms_l2_m"), m.get("rms_theta_deg")
    l2s = "n/a" if l2 is None else f"{1000 * l2:.2f}"
    ths = "n/a" if th is None else f"{th:.3f}"
    return f"{head} rms_l2 {l2s} mm  theta {ths} deg  ({out.wall_s:.0f} s)"


# --------------------------------------------------------------------------- summary


def _per_seed(outcomes: list[RunOutcome]) -> dict[tuple[str, str], dict[int, dict]]:
    table: dict[tuple[str, str], dict[int, dict]] = {}
    for o in outcomes:
        if o.ok and o.metrics is not None:
            table.setdefault((o.tag, o.backend), {})[o.seed] = o.metrics
    return table


def _mean(values: list[float]) -> float:
    v = [x for x in values if x is not None and math.isfinite(x)]
    return float(np.mean(v)) if v else float("nan")


def _paired_se(a: dict[int, float], b: dict[int, float]) -> float:
    """Standard error of mean(a - b) over the seeds both have (NaN below 2 seeds)."""
    common = sorted(set(a) & set(b))
    d = np.array([a[s] - b[s] for s in common], dtype=float)
    d = d[np.isfinite(d)]
    return float(np.std(d, ddof=1) / math.sqrt(d.size)) if d.size >= 2 else float("nan")


def summarise(
    sources: list[Source],
    variants: list[Variant],
    backends: list[str],
    outcomes: list[RunOutcome],
) -> dict:
    """budget.json's content (without the experiment block)."""
    per = _per_seed(outcomes)
    by_variant: dict[str, dict] = {}
    for v in variants:
        by_variant[v.name] = {}
        for b in backends:
            runs = per.get((v.name, b), {})
            entry = {"n_ok": len(runs), "seeds": sorted(runs)}
            for key, scale, _ in MEASURES:
                vals = {s: m.get(key) for s, m in runs.items() if m.get(key) is not None}
                entry[f"{key}_per_seed"] = {str(s): scale * x for s, x in sorted(vals.items())}
                entry[f"{key}_mean"] = scale * _mean(list(vals.values()))
            by_variant[v.name][b] = entry
    budget: dict[str, dict] = {}
    for b in backends:
        rows = {}
        e_all = by_variant["all"][b]
        e_none = by_variant["none"][b]
        missing = {"n_ok": 0, "seeds": []}
        for key, _, _ in MEASURES:
            missing |= {f"{key}_per_seed": {}, f"{key}_mean": float("nan")}
        for src in sources:
            alone = by_variant.get(f"alone:{src.name}", {}).get(b, missing)
            allbut = by_variant.get(f"allbut:{src.name}", {}).get(b, missing)
            row = {"description": src.description}
            for key, _, _ in MEASURES:
                tot = e_all[f"{key}_mean"]
                row[f"alone_{key}"] = alone[f"{key}_mean"]
                row[f"allbut_{key}"] = allbut[f"{key}_mean"]
                row[f"alone_minus_none_{key}"] = alone[f"{key}_mean"] - e_none[f"{key}_mean"]
                ok = math.isfinite(tot) and tot > 0
                row[f"share_{key}"] = (tot - allbut[f"{key}_mean"]) / tot if ok else float("nan")
                se = _paired_se(
                    {int(s): x for s, x in e_all[f"{key}_per_seed"].items()},
                    {int(s): x for s, x in allbut[f"{key}_per_seed"].items()},
                )
                row[f"share_se_{key}"] = se / tot if ok else float("nan")
            rows[src.name] = row
        budget[b] = {
            "all": {key: e_all[f"{key}_mean"] for key, _, _ in MEASURES},
            "none": {key: e_none[f"{key}_mean"] for key, _, _ in MEASURES},
            "sources": rows,
        }
    failures = [
        {"variant": o.tag, "backend": o.backend, "seed": o.seed, "error": o.error}
        for o in outcomes
        if not o.ok
    ]
    return {
        "units": {"rms_l2_m": "mm", "rms_theta_deg": "deg", "share": "fraction of all"},
        "share_definition": "share(X) = (E[all] - E[allbut:X]) / E[all], E = mean over seeds",
        "sources": {s.name: {"description": s.description, "off": list(s.off)} for s in sources},
        "variants": by_variant,
        "budget": budget,
        "failures": failures,
    }


def write_budget(
    out_dir: Path,
    sources: list[Source],
    variants: list[Variant],
    backends: list[str],
    outcomes: list[RunOutcome],
    experiment: dict,
) -> str:
    """budget.json, budget.png and budget.md; returns budget.md's text."""
    from graphnav.runtime.output import json_safe

    summary = summarise(sources, variants, backends, outcomes)
    summary["experiment"] = experiment
    figure = None
    try:
        from graphnav.evaluation.budget_figure import fig_budget

        fig = fig_budget(summary, [s.name for s in sources], backends)
        figure = out_dir / "budget.png"
        fig.savefig(figure)
        fig.clear()
    except Exception as exc:  # noqa: BLE001 - the chart must not lose the tables
        summary.setdefault("warnings", []).append(f"chart failed: {exc!r}")
    (out_dir / "budget.json").write_text(json.dumps(json_safe(summary), indent=2, sort_keys=True))
    text = render_markdown(summary, [s.name for s in sources], backends, figure)
    (out_dir / "budget.md").write_text(text)
    return text


def _f(x: float | None, digits: int) -> str:
    return "n/a" if x is None or not math.isfinite(x) else f"{x:.{digits}f}"


def _pct(x: float | None, se: float | None) -> str:
    if x is None or not math.isfinite(x):
        return "n/a"
    return f"{100 * x:.0f} %" + (
        f" +- {100 * se:.0f}" if se is not None and math.isfinite(se) else ""
    )


def render_markdown(summary: dict, names: list[str], backends: list[str], figure) -> str:
    exp = summary["experiment"]
    lines = [
        "# Error budget",
        "",
        f"Config `{exp['config']}`"
        + (f" with `{' '.join(exp['overrides'])}`" if exp["overrides"] else "")
        + f"; sources from `{exp['registry']}`; seeds {exp['seeds'][0]}..{exp['seeds'][-1]}"
        f" ({len(exp['seeds'])} per variant and back-end, the same seeds for every variant);"
        f" {exp['runs_total']} runs on {exp['jobs']} processes in {exp['wall_time_s']:.0f} s"
        + (
            f" ({exp['reused_runs']} of them reused from earlier, --resume)"
            if exp.get("reused_runs")
            else ""
        )
        + f" ({exp['wall_time_per_run_s']:.1f} s per run per process; CPU time per run"
        f" {_f(exp.get('cpu_time_per_run_s_mean'), 1)} s).",
        "",
        "Columns: mean over the seeds of each run's RMS L2 position error [mm] and RMS theta"
        " error [deg], with that source alone (every other source off) and with all sources"
        " but that one. **Share** = (E[all] - E[all but X]) / E[all]: the fraction of the full"
        " lab's error that goes away when only X is switched off (its marginal contribution),"
        " +- the standard error of that paired difference over the seeds. Shares need not add"
        " up to 100 %: sources interact, and `none` (every source off) keeps what no"
        " registered source explains. Compare `alone` with the `none` row for what X does on"
        " an otherwise ideal lab.",
        "",
    ]
    for b in backends:
        bud = summary["budget"][b]
        lines += [
            f"## {b}",
            "",
            f"All sources on: {_f(bud['all']['rms_l2_m'], 2)} mm, "
            f"{_f(bud['all']['rms_theta_deg'], 3)} deg. Every source off (`none`): "
            f"{_f(bud['none']['rms_l2_m'], 2)} mm, {_f(bud['none']['rms_theta_deg'], 3)} deg.",
            "",
            "| source | alone L2 [mm] | alone theta [deg] | all but L2 [mm] "
            "| all but theta [deg] | share L2 | share theta |",
            "|---|---:|---:|---:|---:|---:|---:|",
        ]
        tot_l2 = tot_th = 0.0
        for name in names:
            r = bud["sources"][name]
            tot_l2 += r["share_rms_l2_m"] if math.isfinite(r["share_rms_l2_m"]) else 0.0
            tot_th += r["share_rms_theta_deg"] if math.isfinite(r["share_rms_theta_deg"]) else 0.0
            lines.append(
                f"| {name} | {_f(r['alone_rms_l2_m'], 2)} | {_f(r['alone_rms_theta_deg'], 3)}"
                f" | {_f(r['allbut_rms_l2_m'], 2)} | {_f(r['allbut_rms_theta_deg'], 3)}"
                f" | {_pct(r['share_rms_l2_m'], r['share_se_rms_l2_m'])}"
                f" | {_pct(r['share_rms_theta_deg'], r['share_se_rms_theta_deg'])} |"
            )
        lines += [
            "",
            f"Sum of the shares: L2 {100 * tot_l2:.0f} %, theta {100 * tot_th:.0f} %.",
            "",
        ]
    lines += ["## Sources", "", "| source | switched off by | description |", "|---|---|---|"]
    for name in names:
        s = summary["sources"][name]
        lines.append(f"| {name} | `{'`, `'.join(s['off'])}` | {s['description']} |")
    lines.append("")
    if figure is not None:
        lines += [f"![error budget]({Path(figure).name})", ""]
    if summary["failures"]:
        lines += ["## Failed runs", ""]
        lines += [
            f"- {f['variant']} {f['backend']} seed {f['seed']}: {f['error']}"
            for f in summary["failures"]
        ]
        lines.append("")
    for w in summary.get("warnings", []):
        lines.append(f"Warning: {w}")
    return "\n".join(lines)
