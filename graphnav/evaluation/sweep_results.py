"""A sweep's results: a journal of finished tasks and the tidy table ``results.parquet``.

``tasks.jsonl`` gets one JSON line per finished task as it finishes (flushed and
fsynced), so a sweep killed part-way loses no finished task; ``--resume`` reads it
and skips the tasks it holds as ok (keyed by :func:`sweep_spec.task_key`). A line
cut short by a kill is ignored. The last line of a key wins.

``results.parquet`` (pyarrow) holds one row per task of the current sweep file that
has finished: ``point`` (1-based), one column per swept key (its resolved value),
``backend``, ``seed``, ``status`` ("ok" | "failed"), ``error``, ``wall_s`` (the
task's wall time), ``cpu_s`` (the run's own CPU time, thread time), ``worker``,
``run_dir`` (relative to the sweep folder), ``task_key`` and every metric of
``metrics.json``, nested ones flattened with dots (``latency_us.median``,
``latency_us_by_kind.VisionSample.p95``). Read it with pandas
(``pd.read_parquet``), Polars or DuckDB.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

__all__ = [
    "JOURNAL_FILE",
    "RESULTS_FILE",
    "SWEEP_ID_COLUMNS",
    "TIMING_PREFIXES",
    "append_journal",
    "flatten_metrics",
    "is_timing_column",
    "read_journal",
    "read_results",
    "result_row",
    "write_results",
]

JOURNAL_FILE = "tasks.jsonl"
RESULTS_FILE = "results.parquet"

# Columns whose values depend on the machine and its load, not on the config and
# seed: leave them out when comparing two executions of the same sweep.
TIMING_PREFIXES = (
    "wall_s",
    "cpu_s",
    "cpu_time_s",
    "wall_time_s",
    "setup_wall_s",
    "realtime_factor",
    "latency_us",
    "worker",
)

SWEEP_ID_COLUMNS = (
    "point",
    "backend",
    "seed",
    "status",
    "error",
    "wall_s",
    "cpu_s",
    "worker",
    "run_dir",
)


def is_timing_column(name: str) -> bool:
    return any(
        name == p or name.startswith(p + ".") or name.startswith(p + "_") for p in TIMING_PREFIXES
    )


def flatten_metrics(metrics: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """{"latency_us": {"median": 1.0}} -> {"latency_us.median": 1.0}; lists stay values."""
    flat: dict[str, Any] = {}
    for key, value in metrics.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            flat.update(flatten_metrics(value, name + "."))
        else:
            flat[name] = value
    return flat


def append_journal(path: Path, entry: Mapping[str, Any]) -> None:
    """One line per finished task, on disk before the next task is counted."""
    with path.open("a") as fh:
        fh.write(json.dumps(entry, sort_keys=True) + "\n")
        fh.flush()
        os.fsync(fh.fileno())


def read_journal(path: Path) -> dict[str, dict]:
    """task key -> its last journal entry; unreadable (cut-off) lines are skipped."""
    entries: dict[str, dict] = {}
    if not path.exists():
        return entries
    for raw in path.read_text().splitlines():
        try:
            entry = json.loads(raw)
        except ValueError:
            continue
        if isinstance(entry, dict) and isinstance(entry.get("task_key"), str):
            entries[entry["task_key"]] = entry
    return entries


def result_row(entry: Mapping[str, Any], swept_values: Mapping[str, Any]) -> dict[str, Any]:
    """One table row from a journal entry and the point's swept values."""
    row: dict[str, Any] = {"point": entry["point"], **swept_values}
    row.update({k: entry.get(k) for k in SWEEP_ID_COLUMNS if k != "point"})
    row["task_key"] = entry["task_key"]
    metrics = flatten_metrics(entry.get("metrics") or {})
    for k in ("backend", "seed"):
        metrics.pop(k, None)  # already columns
    for name, value in metrics.items():
        row.setdefault(name, value)
    return row


def _column(values: list[Any]):
    import pyarrow as pa

    try:
        return pa.array(values)
    except (pa.ArrowInvalid, pa.ArrowTypeError):
        # Mixed types (e.g. a metric that is a number in one run and text in another):
        # stored as JSON text rather than dropped.
        return pa.array([None if v is None else json.dumps(v) for v in values])


def write_results(path: Path, rows: Iterable[Mapping[str, Any]]) -> int:
    """Write ``rows`` as a Parquet file (atomically: a temporary file, then rename);
    columns in first-seen order, a missing value is null. Returns the row count."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    rows = list(rows)
    names: dict[str, None] = {}
    for row in rows:
        names.update(dict.fromkeys(row))
    table = pa.table({n: _column([row.get(n) for row in rows]) for n in names})
    tmp = path.with_name(path.name + ".tmp")
    pq.write_table(table, tmp)
    tmp.replace(path)
    return len(rows)


def read_results(path: Path) -> list[dict[str, Any]]:
    import pyarrow.parquet as pq

    return pq.read_table(path).to_pylist()
