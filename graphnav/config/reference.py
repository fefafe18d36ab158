"""The config reference, generated from the sections' own field metadata.

:func:`config_keys` walks :class:`~graphnav.config.schema.Config` and returns one
:class:`KeyDoc` per TOML key (dotted as in TOML; ``[]`` marks an array of tables, as
``run.script[].v_mps``); :func:`missing_metadata` names the fields without a ``unit`` or
a ``doc`` entry; :func:`config_reference_markdown` is ``docs/reference/config.md`` (one
table per section). ``python -m graphnav.config.reference`` prints it; the file is
written with the other references by ``python docs/reference/generate.py``.
"""

from __future__ import annotations

import dataclasses
import inspect
import math
import sys
import types
import typing
from collections.abc import Iterator
from typing import Any, Literal

from graphnav.config.fieldmeta import BOUND_KEYS
from graphnav.config.schema import Config

__all__ = ["KeyDoc", "config_keys", "config_reference_markdown", "missing_metadata"]

# Config fields that are no TOML key: the loader sets base_dir from the file's folder.
_NOT_KEYS = {(Config, "base_dir")}


@dataclasses.dataclass(frozen=True)
class KeyDoc:
    """One config key: ``key`` dotted as in TOML, ``section`` the table holding it."""

    section: str
    key: str
    type: str
    unit: str
    default: str
    range: str
    doc: str


def _table_element(tp: Any) -> type | None:
    """The dataclass of an array of tables (``tuple[Cls, ...]``), else None."""
    args = typing.get_args(tp)
    is_array = typing.get_origin(tp) is tuple and len(args) == 2 and args[1] is Ellipsis
    return args[0] if is_array and dataclasses.is_dataclass(args[0]) else None


def _walk(cls: type, prefix: str) -> Iterator[tuple[str, type, dataclasses.Field, Any]]:
    """(section, owning class, field, annotation) of every leaf field, in field order;
    a nested section follows the leaves of its parent."""
    hints = typing.get_type_hints(cls)
    nested = []
    for f in dataclasses.fields(cls):
        if not f.init or (cls, f.name) in _NOT_KEYS:
            continue
        tp = hints[f.name]
        key = f"{prefix}.{f.name}" if prefix else f.name
        if dataclasses.is_dataclass(tp):
            nested.append((tp, key))
            continue
        yield prefix, cls, f, tp
        if (element := _table_element(tp)) is not None:
            nested.append((element, f"{key}[]"))
    for tp, key in nested:
        yield from _walk(tp, key)


def _type_name(tp: Any) -> str:
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin is Literal:
        return "string" if all(isinstance(a, str) for a in args) else "choice"
    if origin in (types.UnionType, typing.Union):
        names = [_type_name(a) for a in args if a is not type(None)]
        return " or ".join(names) + (" (optional)" if type(None) in args else "")
    if origin is tuple:
        if _table_element(tp) is not None:
            return "array of tables"
        if len(args) == 2 and args[1] is Ellipsis:
            return f"array of {_type_name(args[0])}"
        return f"array of {len(args)} {_type_name(args[0])}"
    return {bool: "bool", int: "int", float: "float", str: "string"}.get(tp, str(tp))


def _choices(tp: Any) -> tuple[Any, ...]:
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin is Literal:
        return args
    if origin in (types.UnionType, typing.Union, tuple):
        return tuple(c for a in args if a is not Ellipsis for c in _choices(a))
    return ()


def _toml(value: Any) -> str:
    """A value as it would be written in TOML (None: "unset")."""
    if value is None:
        return "unset"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, float) and math.isfinite(value):
        return repr(value)
    if isinstance(value, tuple | list):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    if dataclasses.is_dataclass(value):
        items = (f"{f.name} = {_toml(getattr(value, f.name))}" for f in dataclasses.fields(value))
        return "{ " + ", ".join(items) + " }"
    return str(value)


def _default(f: dataclasses.Field) -> Any:
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    return None


def _range(f: dataclasses.Field, tp: Any) -> str:
    bounds = [f"{BOUND_KEYS[k]} {f.metadata[k]:g}" for k in BOUND_KEYS if k in f.metadata]
    if choices := _choices(tp):
        bounds.append(" | ".join(_toml(c) for c in choices))
    return ", ".join(bounds)


def config_keys(root: type = Config) -> list[KeyDoc]:
    """Every key of ``root`` (a config dataclass) with its type, unit, default, range and
    doc from the field metadata (empty strings where an entry is missing)."""
    out = []
    for section, _, f, tp in _walk(root, ""):
        out.append(
            KeyDoc(
                section=section,
                key=f"{section}.{f.name}" if section else f.name,
                type=_type_name(tp),
                unit=f.metadata.get("unit", ""),
                default=_toml(_default(f)),
                range=_range(f, tp),
                doc=f.metadata.get("doc", ""),
            )
        )
    return out


def missing_metadata(root: type = Config) -> list[str]:
    """``"KEY (Class.field): no unit"`` / ``no doc`` for each field that lacks one."""
    out = []
    for section, cls, f, _ in _walk(root, ""):
        key = f"{section}.{f.name}" if section else f.name
        for entry in ("unit", "doc"):
            if not str(f.metadata.get(entry, "")).strip():
                out.append(f"{key} ({cls.__module__}.{cls.__qualname__}.{f.name}): no {entry}")
    return out


def _cell(text: str) -> str:
    return text.replace("|", "\\|") if text else "-"


def _section_summary(cls: type) -> str:
    doc = inspect.getdoc(cls) or ""
    if doc.startswith(f"{cls.__name__}("):  # the dataclass's generated signature
        return ""
    return " ".join(doc.split("\n\n")[0].split())


def config_reference_markdown(root: type = Config) -> str:
    """``docs/reference/config.md``: per section a table of key, type, unit, default,
    range and description, sections in the order of the config's fields."""
    keys = config_keys(root)
    owners = {section: cls for section, cls, _, _ in _walk(root, "")}
    lines = [
        "# Config reference",
        "",
        "Generated from the config dataclasses' field metadata by "
        "`python docs/reference/generate.py`; do not edit by hand. Every key, its type, "
        "unit, default, range (bounds the loader checks; the choices of a string) and "
        "meaning. `[]` marks an array of tables (`[[faults]]`, `run.script`). Override any "
        "key on the command line with `--set KEY=VALUE` (TOML syntax).",
        "",
    ]
    for section in dict.fromkeys(k.section for k in keys):
        lines += [f"## {section or '(top level)'}", ""]
        if summary := _section_summary(owners[section]):
            lines += [summary, ""]
        lines += [
            "| key | type | unit | default | range | description |",
            "|---|---|---|---|---|---|",
        ]
        for k in (k for k in keys if k.section == section):
            cells = (f"`{k.key}`", k.type, k.unit, f"`{k.default}`", k.range, k.doc)
            lines.append("| " + " | ".join(_cell(c) for c in cells) + " |")
        lines.append("")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.stdout.write(config_reference_markdown())
