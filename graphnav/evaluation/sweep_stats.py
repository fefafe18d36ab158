"""Statistics of a sweep's result rows (pure functions over the rows of results.parquet).

Per point and back-end: mean and standard deviation (ddof = 1; 0 for one seed) of a
metric over the seeds whose task finished ok with a finite value. Per point and
back-end pair: the paired difference ``other - reference`` over the seeds both
finished (:func:`graphnav.evaluation.report.paired_stats`: mean, standard error,
n, and on how many seeds ``other`` was lower). Both back-ends of a seed see the same
noise draws (seeded by time), so the paired difference removes the seed-to-seed
spread that the two means share.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from graphnav.evaluation.report import paired_stats
from graphnav.evaluation.sweep_results import SWEEP_ID_COLUMNS, is_timing_column

__all__ = [
    "ID_COLUMNS",
    "Row",
    "mean_std",
    "metric_columns",
    "number",
    "paired_by_point",
    "point_stats",
    "report_metrics",
]

# Columns of results.parquet that are not metrics.
ID_COLUMNS = (*SWEEP_ID_COLUMNS, "task_key")

Row = Mapping[str, Any]


def number(value: Any) -> float:
    """A finite float, or NaN (None, text, bool, non-finite, lists)."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        return math.nan
    return float(value) if math.isfinite(value) else math.nan


def metric_columns(rows: Sequence[Row], swept_keys: Sequence[str]) -> list[str]:
    """Every column holding a number in some ok row, other than ids and swept keys."""
    skip = set(ID_COLUMNS) | set(swept_keys)
    names: dict[str, None] = {}
    for row in rows:
        if row.get("status") != "ok":
            continue
        for k, v in row.items():
            if k not in skip and math.isfinite(number(v)):
                names[k] = None
    return list(names)


def mean_std(values: Sequence[float]) -> tuple[float, float, int]:
    a = np.asarray([v for v in values if math.isfinite(v)], dtype=float)
    if a.size == 0:
        return math.nan, math.nan, 0
    std = float(np.std(a, ddof=1)) if a.size > 1 else 0.0
    return float(np.mean(a)), std, int(a.size)


def _by_seed(rows: Sequence[Row], point: int, backend: str, metric: str) -> dict[int, float]:
    out = {}
    for r in rows:
        if r["point"] == point and r["backend"] == backend and r.get("status") == "ok":
            v = number(r.get(metric))
            if math.isfinite(v):
                out[int(r["seed"])] = v
    return out


def point_stats(
    rows: Sequence[Row], points: Sequence[int], backends: Sequence[str], metric: str
) -> dict[tuple[int, str], tuple[float, float, int]]:
    """(point, backend) -> (mean, std, n) of ``metric`` over seeds."""
    return {
        (p, b): mean_std(list(_by_seed(rows, p, b, metric).values()))
        for p in points
        for b in backends
    }


def paired_by_point(
    rows: Sequence[Row], points: Sequence[int], reference: str, other: str, metric: str
) -> dict[int, dict | None]:
    """point -> paired statistics of ``other - reference`` (None: no common seed)."""
    return {
        p: paired_stats(_by_seed(rows, p, other, metric), _by_seed(rows, p, reference, metric))
        for p in points
    }


def report_metrics(
    rows: Sequence[Row], swept_keys: Sequence[str], wanted: Sequence[str] | None
) -> list[str]:
    """The metrics to report: ``wanted`` (None: every metric column, timings last)."""
    if wanted is not None:
        return list(wanted)
    cols = metric_columns(rows, swept_keys)
    return [c for c in cols if not is_timing_column(c)] + [c for c in cols if is_timing_column(c)]
