"""TOML -> validated, typed, frozen configuration.

The loader is generic over frozen dataclasses: every section is one dataclass whose
fields carry their defaults, units (in the name) and, in ``field(metadata=...)``,
optional bounds ``gt``/``ge``/``lt``/``le`` and a ``doc`` string. Adding a section
is adding one dataclass field to :class:`Config` (or to a nested section).

Errors are :class:`ConfigError` with one line naming the file, the dotted key and
what was expected, e.g. ``cfg.toml: sensors.camera.rate_hz: must be > 0, got -30``.
Cross-field checks live in a section's ``__post_init__`` and raise ``ValueError``
whose message starts with the key name relative to that section; the loader
prefixes the section path and the file.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
import types
import typing
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Literal

from graphnav.config.noise import NoiseParams
from graphnav.config.packaged import packaged_config
from graphnav.config.schema import Config

__all__ = [
    "MAX_PROBLEMS",
    "ConfigError",
    "apply_overrides",
    "from_dict",
    "load",
    "load_noise_file",
    "override",
    "override_many",
    "parse_overrides",
    "parse_value",
    "resolve_path",
    "to_dict",
]


# How many problems of one config a ConfigError lists (the rest are counted).
MAX_PROBLEMS = 20


class ConfigError(ValueError):
    """A configuration problem, with a one-line message naming file and key; or several
    (``problems``, one line each), found in one pass over the config."""

    def __init__(self, message: str, problems: list[str] | None = None) -> None:
        super().__init__(message)
        self.problems = list(problems) if problems else [message]

    @classmethod
    def of(cls, problems: list[str]) -> ConfigError:
        """One error for all ``problems``: the line itself for one, else "N problems:"
        and up to :data:`MAX_PROBLEMS` indented lines."""
        if len(problems) == 1:
            return cls(problems[0])
        shown = problems[:MAX_PROBLEMS]
        more = len(problems) - len(shown)
        text = f"{len(problems)} problems:\n  " + "\n  ".join(shown)
        return cls(text + (f"\n  ... and {more} more" if more else ""), problems)


# ----------------------------------------------------------------------------- loader


def _type_name(tp: Any) -> str:
    origin = typing.get_origin(tp)
    if origin is Literal:
        return " | ".join(repr(a) for a in typing.get_args(tp))
    if origin in (types.UnionType, typing.Union):
        return " | ".join(_type_name(a) for a in typing.get_args(tp))
    if origin is tuple:
        args = typing.get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return f"array of {_type_name(args[0])}"
        return f"array of {len(args)} ({', '.join(_type_name(a) for a in args)})"
    if tp is type(None):
        return "none"
    return getattr(tp, "__name__", str(tp))


def _convert(value: Any, tp: Any, key: str) -> Any:
    """Convert a TOML value to the annotated type, raising ConfigError(key: ...)."""
    origin = typing.get_origin(tp)
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise ConfigError(f"{key}: expected a table, got {type(value).__name__}")
        return _build(tp, value, key)
    if origin is Literal:
        allowed = typing.get_args(tp)
        if value not in allowed:
            raise ConfigError(f"{key}: expected one of {_type_name(tp)}, got {value!r}")
        return value
    if origin in (types.UnionType, typing.Union):
        errors = []
        for arg in typing.get_args(tp):
            try:
                return _convert(value, arg, key)
            except ConfigError as exc:
                errors.append(str(exc))
        raise ConfigError(f"{key}: expected {_type_name(tp)}, got {value!r}")
    if origin is tuple:
        if not isinstance(value, list | tuple):
            raise ConfigError(f"{key}: expected {_type_name(tp)}, got {value!r}")
        args = typing.get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(v, args[0], f"{key}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise ConfigError(f"{key}: expected {_type_name(tp)}, got {len(value)} items")
        return tuple(_convert(v, a, f"{key}[{i}]") for i, (v, a) in enumerate(zip(value, args)))
    if tp is type(None):
        if value is None:  # JSON null (a config stored in meta.json); TOML has none
            return None
        raise ConfigError(f"{key}: expected none, got {value!r}")
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{key}: expected true or false, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{key}: expected an integer, got {value!r}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{key}: expected a number, got {value!r}")
        if not math.isfinite(value):
            raise ConfigError(f"{key}: expected a finite number, got {value!r}")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{key}: expected a string, got {value!r}")
        return value
    raise TypeError(f"config loader cannot handle type {tp!r} for {key}")


def _check_bounds(value: Any, meta: typing.Mapping[str, Any], key: str) -> None:
    if not isinstance(value, int | float) or isinstance(value, bool):
        return
    for name, op, text in (
        ("gt", lambda a, b: a > b, ">"),
        ("ge", lambda a, b: a >= b, ">="),
        ("lt", lambda a, b: a < b, "<"),
        ("le", lambda a, b: a <= b, "<="),
    ):
        if name in meta and not op(value, meta[name]):
            raise ConfigError(f"{key}: must be {text} {meta[name]}, got {value!r}")


def _build(cls: type, table: dict[str, Any], prefix: str) -> Any:
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    kwargs: dict[str, Any] = {}
    problems: list[str] = []  # every key's problem, reported together
    for name, value in table.items():
        key = f"{prefix}.{name}" if prefix else name
        if name not in fields or name == "base_dir":
            known = ", ".join(sorted(n for n in fields if n != "base_dir"))
            problems.append(f"{key}: unknown key (known keys here: {known})")
            continue
        try:
            converted = _convert(value, hints[name], key)
            _check_bounds(converted, fields[name].metadata, key)
        except ConfigError as exc:
            problems.extend(exc.problems)
            continue
        kwargs[name] = converted
    if problems:
        raise ConfigError.of(problems)
    # Defaults are validated too (a default out of range is a programming error).
    try:
        return cls(**kwargs)
    except ConfigError:
        raise
    except (ValueError, TypeError) as exc:
        where = f"{prefix}." if prefix else ""
        raise ConfigError(f"{where}{exc}") from None


# [estimator.ekf] q_bias's old default: a stored config (meta.json) holds every key.
_OLD_Q_BIAS = 1e-6


def _migrated(table: dict[str, Any]) -> dict[str, Any]:
    """``table`` with the keys that moved replaced by their new homes: [estimator.ekf]
    ``bias_q_from_gyro`` / ``q_bias`` -> [estimator.noise.gyro]
    bias_rw_density_radps_sqrts = sqrt(q_bias) when bias_q_from_gyro was false; dropped
    when it was true (the gyro's figure, the default now) and q_bias is the old
    default. ValueError (naming the key) for a q_bias that would have changed a run."""
    ekf = (
        table.get("estimator", {}).get("ekf") if isinstance(table.get("estimator"), dict) else None
    )
    if not isinstance(ekf, dict) or not ({"q_bias", "bias_q_from_gyro"} & set(ekf)):
        return table
    ekf = dict(ekf)
    from_gyro = ekf.pop("bias_q_from_gyro", True)
    q_bias = ekf.pop("q_bias", _OLD_Q_BIAS)
    est = {**table["estimator"], "ekf": ekf}
    if from_gyro is False and isinstance(q_bias, int | float) and q_bias > 0:
        noise = dict(est.get("noise", {}))
        gyro = dict(noise.get("gyro", {}))
        if gyro.get("bias_rw_density_radps_sqrts") is None:  # unset (None in a stored one)
            gyro["bias_rw_density_radps_sqrts"] = math.sqrt(q_bias)
        est["noise"] = {**noise, "gyro": gyro}
    elif q_bias != _OLD_Q_BIAS:
        raise ConfigError(
            "estimator.ekf.q_bias: moved; set estimator.noise.gyro."
            "bias_rw_density_radps_sqrts (q_bias = its square) for both back-ends"
        )
    return {**table, "estimator": est}


def from_dict(table: dict[str, Any], *, source: str = "<dict>", base_dir: str = ".") -> Config:
    """Build a Config from a parsed TOML table (keys that moved are migrated,
    :func:`_migrated`); errors name ``source``."""
    try:
        cfg = _build(Config, _migrated({k: v for k, v in table.items()}), "")
    except ConfigError as exc:
        raise ConfigError(f"{source}: {exc}", [f"{source}: {p}" for p in exc.problems]) from None
    return dataclasses.replace(cfg, base_dir=base_dir)


def _read_table(path: Path, chain: tuple[Path, ...] = ()) -> dict[str, Any]:
    """Parse ``path``; a top-level ``extends = "base.toml"`` (relative to the file)
    is loaded first and this file's tables are merged over it, key by key."""
    try:
        with path.open("rb") as fh:
            table = tomllib.load(fh)
    except FileNotFoundError:
        where = f" (extended by {chain[-1]})" if chain else ""
        raise ConfigError(f"{path}: no such config file{where}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from None
    base_name = table.pop("extends", None)
    if base_name is None:
        return table
    if not isinstance(base_name, str):
        raise ConfigError(f"{path}: extends: expected a file name, got {base_name!r}")
    base_path = (path.parent / base_name).resolve()
    if base_path in chain or base_path == path.resolve():
        raise ConfigError(f"{path}: extends: circular chain through {base_path}")
    return _merge(_read_table(base_path, (*chain, path.resolve())), table)


def _merge(base: dict[str, Any], top: dict[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for key, value in top.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _merge(out[key], value)
        else:
            out[key] = value
    return out


def load(path: str | Path) -> Config:
    """Load and validate a TOML config file (optionally ``extends`` another).

    A name that is no file (``paper_known_depth``) is the packaged config of that name.
    """
    path = Path(path)
    if not path.exists() and (packaged := packaged_config(str(path))) is not None:
        path = packaged
    table = _read_table(path)
    return from_dict(table, source=str(path), base_dir=str(path.resolve().parent))


def load_noise_file(path: str | Path) -> NoiseParams:
    """A noise file (``[estimator.noise] noise_from = "file"``; ``graphnav identify``
    writes it): TOML whose only tables are [estimator.noise.encoder|gyro|vision] with
    the keys of those sections, validated like a config. Returns its figures as the
    subsections of a :class:`NoiseParams` (unset where the file has none)."""
    path = Path(path)
    table = _read_table(path)
    est = table.get("estimator")
    noise = est.get("noise") if isinstance(est, dict) else None
    extra = [k for k in table if k != "estimator"]
    if isinstance(est, dict):
        extra += [f"estimator.{k}" for k in est if k != "noise"]
    if isinstance(noise, dict):
        extra += [f"estimator.noise.{k}" for k in noise if k not in ("encoder", "gyro", "vision")]
    if extra or not isinstance(noise, dict):
        what = f"unexpected key {extra[0]}" if extra else "no [estimator.noise.*] table"
        raise ConfigError(
            f"{path}: {what} (a noise file holds only [estimator.noise.encoder|gyro|vision])"
        )
    try:
        return _build(NoiseParams, noise, "estimator.noise")
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None


def override(cfg: Config, dotted_key: str, value: Any) -> Config:
    """Return a copy of ``cfg`` with one dotted key replaced (validated)."""
    parts = dotted_key.split(".")

    def rec(obj: Any, i: int) -> Any:
        name = parts[i]
        if not dataclasses.is_dataclass(obj) or not hasattr(obj, name):
            raise ConfigError(f"{dotted_key}: unknown key")
        if i == len(parts) - 1:
            hints = typing.get_type_hints(type(obj))
            fld = {f.name: f for f in dataclasses.fields(obj)}[name]
            conv = _convert(value, hints[name], dotted_key)
            _check_bounds(conv, fld.metadata, dotted_key)
            new = conv
        else:
            new = rec(getattr(obj, name), i + 1)
        try:
            return dataclasses.replace(obj, **{name: new})
        except ConfigError:
            raise
        except (ValueError, TypeError) as exc:
            raise ConfigError(f"{'.'.join(parts[:i])}.{exc}" if i else str(exc)) from None

    return rec(cfg, 0)


def parse_value(raw: str) -> Any:
    """A command-line value in TOML syntax (``30``, ``true``, ``"ideal"``, ``[1, 2]``);
    anything that is not valid TOML is taken as a bare string."""
    try:
        return tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        return raw


def _set_key(table: dict[str, Any], dotted_key: str, value: Any) -> None:
    """Set ``dotted_key`` of a config table (:func:`to_dict`) to ``value``, converted
    and bounds-checked now so that an error names this key, not the whole table."""
    parts = dotted_key.split(".")
    node: Any = table
    cls: Any = Config
    for i, name in enumerate(parts):
        fields = {f.name: f for f in dataclasses.fields(cls)} if cls else {}
        if name not in fields or name == "base_dir" or not isinstance(node, dict):
            raise ConfigError(f"{dotted_key}: unknown key")
        tp = typing.get_type_hints(cls)[name]
        if i == len(parts) - 1:
            converted = _convert(value, tp, dotted_key)
            _check_bounds(converted, fields[name].metadata, dotted_key)
            node[name] = value
        else:
            cls = tp if dataclasses.is_dataclass(tp) else None
            node = node[name]


def override_many(cfg: Config, items: Sequence[tuple[str, Any]]) -> Config:
    """Return a copy of ``cfg`` with several dotted keys replaced, validated ONCE.

    The overrides are applied together to the config's table and the whole table is
    validated afterwards, so cross-field checks (a section's ``__post_init__``) see
    every new value at once: ``path.kind = "waypoints"`` with ``path.waypoints`` set
    in the same call is valid in either order. A later item for the same key wins.
    Errors name the dotted key (``estimator.smoother.lag_s: must be > 0, got -1.0``).
    """
    if not items:
        return cfg
    table = to_dict(cfg)
    base_dir = table.pop("base_dir")
    problems: list[str] = []  # every override's problem, reported together
    for dotted_key, value in items:
        try:
            _set_key(table, dotted_key, value)
        except ConfigError as exc:
            problems.extend(exc.problems)
    if problems:
        raise ConfigError.of(problems)
    try:
        rebuilt = _build(Config, table, "")
    except ConfigError as exc:
        keys = ", ".join(k for k, _ in items)
        raise ConfigError(f"{exc} (after overriding {keys})") from None
    return dataclasses.replace(rebuilt, base_dir=base_dir)


def parse_overrides(items: Sequence[str]) -> list[tuple[str, Any]]:
    """``KEY=VALUE`` strings (``--set``) -> (dotted key, TOML value) pairs."""
    pairs = []
    for item in items:
        key, sep, raw = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"--set {item!r}: expected KEY=VALUE, e.g. run.closed_loop_max_s=20")
        pairs.append((key.strip(), parse_value(raw.strip())))
    return pairs


def apply_overrides(cfg: Config, items: Sequence[str]) -> Config:
    """Apply ``KEY=VALUE`` overrides (``--set``) together, validated once
    (see :func:`override_many`)."""
    return override_many(cfg, parse_overrides(items))


def to_dict(cfg: Any) -> dict[str, Any]:
    """Config -> plain dict (for writing next to a run's outputs)."""
    return dataclasses.asdict(cfg)


def resolve_path(cfg: Config, relative: str) -> Path:
    """Resolve a path given in the config relative to the config file's folder."""
    p = Path(relative)
    return p if p.is_absolute() else Path(cfg.base_dir) / p
