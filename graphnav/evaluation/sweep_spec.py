"""The sweep file: a base config, back-ends, seeds and a grid of ``--set`` overrides.

```toml
config = "paper_known_depth"   # base config: a file relative to this one, or a packaged name
backends = ["ekf", "smoother"]
seeds = [0, 1, 2, 3]               # or: seeds = { first = 0, count = 4 }

[set]                              # overrides of every point ("--set" keys and values)
"vision.mode" = "ideal"

[grid]                             # the cartesian product (or [[points]]: a list)
"estimator.smoother.lag_s" = [0.5, 1.0, 2.0, 4.0]

[report]                           # optional: the metrics of sweep.md and its figures
metrics = ["rms_l2_m", "latency_us.median"]   # or "all"; default DEFAULT_METRICS
```

Keys may also be nested TOML tables (``[grid.estimator.smoother]``); they are flattened
to dotted keys. Everything is validated when the file is loaded, before any task runs:
each point's overrides ([set], the point's own, then ``--set``) are applied together
(:func:`graphnav.config.override_many`); an unknown key or a bad value is one
:class:`UserError` line naming the file, the point and the key. Each (point, back-end,
seed) is one task, keyed by :func:`task_key` (a hash of the resolved config with the
back-end set, the seed and the back-end).
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
from pathlib import Path
from typing import Any

from graphnav import config as config_mod
from graphnav.config import Config, ConfigError
from graphnav.config.packaged import packaged_config
from graphnav.core.errors import UserError, read_toml

__all__ = [
    "DEFAULT_METRICS",
    "SweepPoint",
    "SweepSpec",
    "SweepTask",
    "get_value",
    "load_sweep",
    "task_key",
]

# The metrics of sweep.md and its figures unless [report] metrics says otherwise.
DEFAULT_METRICS = (
    "rms_l2_m",
    "rms_theta_deg",
    "path_rms_lateral_m",
    "smoothed_rms_l2_m",
    "nees_pose_mean",
    "depth_final_m",
    "latency_us.median",
    "latency_us.p95",
)

_TOP_KEYS = ("config", "backends", "seeds", "set", "grid", "points", "report")


@dataclasses.dataclass(frozen=True)
class SweepPoint:
    """One grid point: its overrides and the config they resolve to."""

    index: int
    overrides: tuple[tuple[str, Any], ...]  # the point's own (key, value) pairs
    cfg: Config


@dataclasses.dataclass(frozen=True)
class SweepTask:
    point: SweepPoint
    backend: str
    seed: int
    key: str  # task_key(...)

    @property
    def run_dir_name(self) -> str:
        return self.key[:16]


@dataclasses.dataclass(frozen=True)
class SweepSpec:
    path: Path
    config_path: Path
    backends: tuple[str, ...]
    seeds: tuple[int, ...]
    fixed: tuple[tuple[str, Any], ...]  # [set] then the command line's --set
    swept_keys: tuple[str, ...]  # every key some point overrides, in file order
    points: tuple[SweepPoint, ...]
    metrics: tuple[str, ...] | None  # None: "all"

    def tasks(self) -> list[SweepTask]:
        """Every (point, back-end, seed), seeds outermost so early results cover
        every point."""
        out = []
        for seed in self.seeds:
            for point in self.points:
                for backend in self.backends:
                    out.append(SweepTask(point, backend, seed, task_key(point.cfg, backend, seed)))
        return out

    def value(self, point: SweepPoint, key: str) -> Any:
        """The resolved value of a swept key at a point (tuples as lists)."""
        return _plain(get_value(point.cfg, key))


def get_value(cfg: Config, dotted_key: str) -> Any:
    obj: Any = cfg
    for name in dotted_key.split("."):
        obj = getattr(obj, name)
    return obj


def _plain(value: Any) -> Any:
    if isinstance(value, tuple | list):
        return [_plain(v) for v in value]
    if dataclasses.is_dataclass(value):
        return config_mod.to_dict(value)
    return value


def task_key(cfg: Config, backend: str, seed: int) -> str:
    """sha256 of the resolved config (back-end set; ``base_dir`` left out so that a
    moved checkout resumes), the seed and the back-end."""
    table = config_mod.to_dict(config_mod.override(cfg, "estimator.backend", backend))
    table.pop("base_dir", None)
    blob = json.dumps(
        {"config": table, "backend": backend, "seed": int(seed)},
        sort_keys=True,
        separators=(",", ":"),
    )
    return hashlib.sha256(blob.encode()).hexdigest()


def _flatten(table: Any, where: str, prefix: str = "") -> dict[str, Any]:
    """{"a": {"b": 1}} -> {"a.b": 1}; a TOML value that is a list stays a leaf."""
    if not isinstance(table, dict):
        raise UserError(f"{where}: expected a table of KEY = VALUE, got {table!r}")
    flat: dict[str, Any] = {}
    for k, v in table.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            flat.update(_flatten(v, where, key + "."))
        else:
            flat[key] = v
    return flat


def _describe(items: tuple[tuple[str, Any], ...]) -> str:
    return ", ".join(f"{k}={json.dumps(v)}" for k, v in items) or "no overrides"


def _seeds(raw: Any, where: str) -> tuple[int, ...]:
    if isinstance(raw, dict):
        extra = set(raw) - {"first", "count"}
        first, count = raw.get("first", 0), raw.get("count")
        if extra or not all(isinstance(x, int) and not isinstance(x, bool) for x in (first, count)):
            raise UserError(f"{where}: seeds: expected {{ first = INT, count = INT }}, got {raw!r}")
        if count < 1:
            raise UserError(f"{where}: seeds.count: must be >= 1, got {count}")
        return tuple(range(first, first + count))
    if not isinstance(raw, list) or not raw:
        raise UserError(f"{where}: seeds: expected a non-empty list of integers, got {raw!r}")
    bad = [s for s in raw if not isinstance(s, int) or isinstance(s, bool) or s < 0]
    if bad:
        raise UserError(f"{where}: seeds: expected integers >= 0, got {bad[0]!r}")
    if len(set(raw)) != len(raw):
        twice = sorted({s for s in raw if raw.count(s) > 1})
        raise UserError(f"{where}: seeds: listed twice: {twice}")
    return tuple(raw)


def _backends(raw: Any, where: str) -> tuple[str, ...]:
    from graphnav.estimators.registry import BACKENDS

    if not isinstance(raw, list) or not raw or not all(isinstance(b, str) for b in raw):
        raise UserError(f"{where}: backends: expected a non-empty list of names, got {raw!r}")
    unknown = [b for b in raw if b not in BACKENDS]
    if unknown:
        raise UserError(
            f"{where}: backends: unknown back-end {unknown[0]!r}; "
            f"choose from {', '.join(sorted(BACKENDS))}"
        )
    if len(set(raw)) != len(raw):
        raise UserError(f"{where}: backends: a back-end is listed twice: {raw}")
    return tuple(raw)


def _point_overrides(table: dict[str, Any], where: str) -> list[tuple[tuple[str, Any], ...]]:
    """The points' own overrides, from [grid] (cartesian product) or [[points]]."""
    if "grid" in table and "points" in table:
        raise UserError(f"{where}: give either [grid] or [[points]], not both")
    if "grid" in table:
        grid = _flatten(table["grid"], f"{where}: grid")
        for key, values in grid.items():
            if not isinstance(values, list) or not values:
                raise UserError(
                    f"{where}: grid.{key}: expected a non-empty list of values, got {values!r}"
                )
        keys = list(grid)
        return [tuple(zip(keys, combo)) for combo in itertools.product(*grid.values())]
    if "points" in table:
        points = table["points"]
        if not isinstance(points, list) or not points:
            raise UserError(f"{where}: points: expected a non-empty array of tables [[points]]")
        return [
            tuple(_flatten(p, f"{where}: points[{i}]").items()) for i, p in enumerate(points, 1)
        ]
    return [()]  # a Monte-Carlo sweep over seeds only


def load_sweep(path: str | Path, cli_overrides: list[str] | None = None) -> SweepSpec:
    """Parse and validate a sweep file; every point's config is resolved here."""
    path = Path(path)
    where = str(path)
    table = read_toml(path, "sweep")
    unknown = [k for k in table if k not in _TOP_KEYS]
    if unknown:
        raise UserError(f"{where}: {unknown[0]}: unknown key (known: {', '.join(_TOP_KEYS)})")
    if not isinstance(table.get("config"), str):
        raise UserError(f"{where}: config: expected the base config's file name")
    config_path = path.parent / table["config"]
    if not config_path.exists():
        config_path = packaged_config(table["config"]) or config_path
    try:
        base = config_mod.load(config_path)
    except ConfigError as exc:
        raise UserError(f"{where}: config: {exc}") from None
    backends = _backends(table.get("backends"), where)
    seeds = _seeds(table.get("seeds"), where)
    fixed = tuple(_flatten(table.get("set", {}), f"{where}: set").items())
    try:
        cli = tuple(config_mod.parse_overrides(cli_overrides or []))
    except ConfigError as exc:
        raise UserError(str(exc)) from None
    if "estimator.backend" in {k for k, _ in fixed + cli}:
        raise UserError(f"{where}: estimator.backend: list the back-ends in `backends` instead")
    points: list[SweepPoint] = []
    seen: dict[str, int] = {}
    swept: dict[str, None] = {}
    for i, own in enumerate(_point_overrides(table, where), 1):
        if "estimator.backend" in {k for k, _ in own}:
            raise UserError(f"{where}: point {i}: estimator.backend: list it in `backends`")
        try:
            cfg = config_mod.override_many(base, [*fixed, *own, *cli])
        except ConfigError as exc:
            raise UserError(f"{where}: point {i} ({_describe(own)}): {exc}") from None
        digest = task_key(cfg, backends[0], 0)
        if digest in seen:
            raise UserError(
                f"{where}: points {seen[digest]} and {i} ({_describe(own)}) resolve to the "
                "same config"
            )
        seen[digest] = i
        swept.update(dict.fromkeys(k for k, _ in own))
        points.append(SweepPoint(i, own, cfg))
    return SweepSpec(
        path=path,
        config_path=config_path,
        backends=backends,
        seeds=seeds,
        fixed=(*fixed, *cli),
        swept_keys=tuple(swept),
        points=tuple(points),
        metrics=_report_metrics(table.get("report", {}), where),
    )


def _report_metrics(report: Any, where: str) -> tuple[str, ...] | None:
    if not isinstance(report, dict) or set(report) - {"metrics"}:
        raise UserError(f"{where}: report: expected a table with one key, metrics")
    metrics = report.get("metrics", list(DEFAULT_METRICS))
    if metrics == "all":
        return None
    if not isinstance(metrics, list) or not metrics or not all(isinstance(m, str) for m in metrics):
        raise UserError(f'{where}: report.metrics: expected a list of metric names or "all"')
    return tuple(metrics)
