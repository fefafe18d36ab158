"""sweep.md and its figures: each metric against each swept parameter, per back-end.

For every swept key K, ``figures/vs_<K>.png`` has one panel per reported metric:
the metric's mean +- std over seeds at each point, one line per back-end (and, in
a grid over several keys, per combination of the other keys' values: the line
style tells them apart). ``figures/paired_vs_<K>.png`` shows the paired difference
``back-end - reference`` (the first back-end of the sweep file) at each point, mean
+- standard error over the seeds both finished. The same numbers are the tables of
sweep.md. Figures are built on :class:`~matplotlib.figure.Figure` with an Agg
canvas, never through pyplot (as :mod:`graphnav.evaluation.figures`).
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from graphnav.evaluation.sweep_spec import SweepSpec
from graphnav.evaluation.sweep_stats import paired_by_point, point_stats, report_metrics

__all__ = [
    "DPI",
    "Row",
    "fig_metrics_vs_param",
    "fig_paired_vs_param",
    "line_groups",
    "make_sweep_figures",
    "sweep_markdown",
    "write_sweep_report",
    "x_positions",
]

DPI = 110
_COLOURS = ("tab:red", "tab:blue", "tab:green", "tab:purple", "tab:orange", "tab:brown")
_STYLES = (("-", "o"), ("--", "s"), (":", "^"), ("-.", "D"), ((0, (1, 3)), "v"))

Row = Mapping[str, Any]


def _g(x: float) -> str:
    return "n/a" if x is None or not math.isfinite(x) else f"{x:.4g}"


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name)


def x_positions(spec: SweepSpec, key: str) -> tuple[dict[int, float], list[str] | None]:
    """point -> x of the swept ``key``; numbers as they are, anything else (text,
    booleans, lists) as categories 0, 1, ... with their labels."""
    values = {p.index: spec.value(p, key) for p in spec.points}
    if all(isinstance(v, int | float) and not isinstance(v, bool) for v in values.values()):
        return {i: float(v) for i, v in values.items()}, None
    labels: list[str] = []
    for v in values.values():
        if json.dumps(v) not in labels:
            labels.append(json.dumps(v))
    return {i: float(labels.index(json.dumps(v))) for i, v in values.items()}, labels


def line_groups(spec: SweepSpec, key: str) -> dict[str, list[int]]:
    """Points grouped by the values of the OTHER swept keys (label -> point indices)."""
    others = [k for k in spec.swept_keys if k != key]
    groups: dict[str, list[int]] = {}
    for p in spec.points:
        label = ", ".join(f"{k.rsplit('.', 1)[-1]}={json.dumps(spec.value(p, k))}" for k in others)
        groups.setdefault(label, []).append(p.index)
    return groups


def _new_figure(n_panels: int) -> tuple[Figure, list]:
    ncols = min(3, n_panels)
    nrows = math.ceil(n_panels / ncols)
    fig = Figure(figsize=(4.2 * ncols, 3.2 * nrows), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(nrows, ncols, squeeze=False).ravel().tolist()
    for ax in axes[n_panels:]:
        ax.set_visible(False)
    return fig, axes[:n_panels]


def _style_x(ax, key: str, labels: list[str] | None) -> None:
    ax.set_xlabel(key)
    if labels is not None:
        ax.set_xticks(range(len(labels)), labels, rotation=30, ha="right", fontsize=7)
    ax.grid(True, alpha=0.3)


def _no_data(ax) -> None:
    ax.text(0.5, 0.5, "no finite values", transform=ax.transAxes, ha="center", color="0.4")


def fig_metrics_vs_param(
    spec: SweepSpec, rows: Sequence[Row], key: str, metrics: Sequence[str]
) -> Figure:
    """Each metric against ``key``: mean +- std over seeds, per back-end."""
    xs, labels = x_positions(spec, key)
    groups = line_groups(spec, key)
    points = [p.index for p in spec.points]
    fig, axes = _new_figure(len(metrics))
    for ax, metric in zip(axes, metrics):
        stats = point_stats(rows, points, spec.backends, metric)
        for bi, backend in enumerate(spec.backends):
            for gi, (glabel, members) in enumerate(groups.items()):
                pts = sorted((p for p in members if stats[(p, backend)][2]), key=xs.get)
                if not pts:
                    continue
                ls, marker = _STYLES[gi % len(_STYLES)]
                ax.errorbar(
                    [xs[p] for p in pts],
                    [stats[(p, backend)][0] for p in pts],
                    yerr=[stats[(p, backend)][1] for p in pts],
                    color=_COLOURS[bi % len(_COLOURS)],
                    linestyle=ls,
                    marker=marker,
                    markersize=4,
                    capsize=3,
                    label=backend + (f" ({glabel})" if glabel else ""),
                )
        ax.set_ylabel(metric)
        _style_x(ax, key, labels)
        if not ax.has_data():
            _no_data(ax)
    if axes:
        axes[0].legend(fontsize=7)
    fig.suptitle(f"{spec.path.name}: mean +- std over seeds against {key}")
    return fig


def fig_paired_vs_param(
    spec: SweepSpec, rows: Sequence[Row], key: str, metrics: Sequence[str]
) -> Figure:
    """Paired difference (back-end - reference) against ``key``: mean +- s.e."""
    xs, labels = x_positions(spec, key)
    groups = line_groups(spec, key)
    points = [p.index for p in spec.points]
    ref, others = spec.backends[0], spec.backends[1:]
    fig, axes = _new_figure(len(metrics))
    for ax, metric in zip(axes, metrics):
        for bi, backend in enumerate(others, 1):
            paired = paired_by_point(rows, points, ref, backend, metric)
            for gi, (glabel, members) in enumerate(groups.items()):
                pts = sorted((p for p in members if paired[p] is not None), key=xs.get)
                if not pts:
                    continue
                ls, marker = _STYLES[gi % len(_STYLES)]
                sem = [paired[p]["sem"] for p in pts]
                ax.errorbar(
                    [xs[p] for p in pts],
                    [paired[p]["mean"] for p in pts],
                    yerr=[s if math.isfinite(s) else 0.0 for s in sem],
                    color=_COLOURS[bi % len(_COLOURS)],
                    linestyle=ls,
                    marker=marker,
                    markersize=4,
                    capsize=3,
                    label=f"{backend} - {ref}" + (f" ({glabel})" if glabel else ""),
                )
        ax.axhline(0.0, color="0.5", linewidth=0.8)
        ax.set_ylabel(f"diff. {metric}")
        _style_x(ax, key, labels)
        if len(ax.lines) <= 1:  # the zero line only
            _no_data(ax)
    if axes:
        axes[0].legend(fontsize=7)
    fig.suptitle(f"{spec.path.name}: paired difference per seed (mean +- s.e.) against {key}")
    return fig


def make_sweep_figures(
    out_dir: Path, spec: SweepSpec, rows: Sequence[Row], metrics: Sequence[str]
) -> list[Path]:
    written: list[Path] = []
    if not metrics or not any(r.get("status") == "ok" for r in rows):
        return written
    fig_dir = out_dir / "figures"
    fig_dir.mkdir(exist_ok=True)
    for key in spec.swept_keys:
        builders = [("vs", fig_metrics_vs_param)]
        if len(spec.backends) > 1:
            builders.append(("paired_vs", fig_paired_vs_param))
        for prefix, build in builders:
            fig = build(spec, rows, key, metrics)
            path = fig_dir / f"{prefix}_{_safe(key)}.png"
            fig.savefig(path, dpi=DPI)
            fig.clear()
            written.append(path)
    return written


def _point_cells(spec: SweepSpec, index: int) -> list[str]:
    point = spec.points[index - 1]
    return [f"`{json.dumps(spec.value(point, k))}`" for k in spec.swept_keys]


def _tables(spec: SweepSpec, rows: Sequence[Row], metrics: Sequence[str]) -> list[str]:
    points = [p.index for p in spec.points]
    stats = {m: point_stats(rows, points, spec.backends, m) for m in metrics}
    head = ["point", *spec.swept_keys, "back-end", "n"]
    lines = [
        "## Per point: mean ± std over seeds",
        "",
        "| " + " | ".join(head + list(metrics)) + " |",
        "|" + "---|" * (len(head) + len(metrics)),
    ]
    for p in points:
        for b in spec.backends:
            n = max((stats[m][(p, b)][2] for m in metrics), default=0)
            cells = [
                f"{_g(stats[m][(p, b)][0])} ± {_g(stats[m][(p, b)][1])}"
                if stats[m][(p, b)][2]
                else "n/a"
                for m in metrics
            ]
            row = [str(p), *_point_cells(spec, p), b, str(n), *cells]
            lines.append("| " + " | ".join(row) + " |")
    ref = spec.backends[0]
    for other in spec.backends[1:]:
        lines += [
            "",
            f"## Paired difference {other} − {ref} at each point",
            "",
            f"Per-seed difference over the seeds both finished: mean ± standard error "
            f"(n; {other} lower on k of n seeds).",
            "",
            "| " + " | ".join(["point", *spec.swept_keys, *metrics]) + " |",
            "|" + "---|" * (1 + len(spec.swept_keys) + len(metrics)),
        ]
        paired = {m: paired_by_point(rows, points, ref, other, m) for m in metrics}
        for p in points:
            cells = []
            for m in metrics:
                d = paired[m][p]
                cells.append(
                    "n/a"
                    if d is None
                    else f"{_g(d['mean'])} ± {_g(d['sem'])} ({d['n']}; {d['a_lower']}/{d['n']})"
                )
            lines.append("| " + " | ".join([str(p), *_point_cells(spec, p), *cells]) + " |")
    return lines


def sweep_markdown(
    spec: SweepSpec,
    rows: Sequence[Row],
    manifest: Mapping[str, Any],
    metrics: Sequence[str],
    figures: Sequence[Path],
    out_dir: Path,
) -> str:
    ok = sum(r.get("status") == "ok" for r in rows)
    failed = [r for r in rows if r.get("status") != "ok"]
    n_tasks = int(manifest["tasks"])
    executor = manifest["scheduler"]
    if executor == "local":
        executor = f"local pool, {manifest['jobs']} processes"
    fixed = ", ".join(f"`{k}={json.dumps(v)}`" for k, v in spec.fixed) or "none"
    lines = [
        f"# Sweep {spec.path.name}",
        "",
        f"Base config `{spec.config_path}`; back-ends {', '.join(spec.backends)}; "
        f"{len(spec.seeds)} seeds ({', '.join(map(str, spec.seeds))}); {len(spec.points)} points; "
        f"{n_tasks} tasks: {ok} ok, {len(failed)} failed, {n_tasks - len(rows)} not run. "
        f"Executor: {executor}; this session ran {manifest['ran_now']} tasks in "
        f"{manifest['wall_time_s']:.1f} s ({manifest['date']}).",
        "",
        f"Overrides of every point: {fixed}. Swept: "
        + (", ".join(f"`{k}`" for k in spec.swept_keys) or "nothing (seeds only)")
        + ". One row per run in `results.parquet`.",
        "",
        *_tables(spec, rows, metrics),
    ]
    if figures:
        lines += ["", "## Figures", ""]
        lines += [f"![{f.stem}]({f.relative_to(out_dir).as_posix()})" for f in figures]
    if failed:
        lines += ["", "## Failed runs", ""]
        for r in failed:
            lines.append(
                f"- point {r['point']} {r['backend']} seed {r['seed']}: {r.get('error')} "
                f"(`{r.get('run_dir')}`)"
            )
    return "\n".join(lines) + "\n"


def write_sweep_report(
    out_dir: Path, spec: SweepSpec, rows: Sequence[Row], manifest: Mapping[str, Any]
) -> str:
    """figures/*.png and sweep.md; returns the markdown."""
    metrics = report_metrics(rows, spec.swept_keys, spec.metrics)
    figures = make_sweep_figures(out_dir, spec, rows, metrics)
    text = sweep_markdown(spec, rows, manifest, metrics, figures, out_dir)
    (out_dir / "sweep.md").write_text(text)
    return text
