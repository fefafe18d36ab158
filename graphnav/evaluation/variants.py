"""Named variants of a comparison: a back-end plus config overrides, under a label.

``graphnav compare CONFIG --variants FILE`` runs each variant for every seed, in the
run folder ``runs/<label>/<seed>/``, and the report's ablation table
(:func:`graphnav.evaluation.report.ablation_table`) gives each variant's paired
difference against the reference variant on the same seeds.

```toml
reference = "ekf"                   # the variant the others are compared with

[[variants]]                        # name: a folder name (letters, digits, _ - + .)
name = "ekf"
backend = "ekf"                     # note (optional, printed in the report)

[[variants]]
name = "ekf_gated"
backend = "ekf"
[variants.set]                      # overrides of this variant ("--set" keys)
"estimator.ekf.vision_rejection_threshold" = 3.0
```

Everything is validated when the file is loaded, before any run: an unknown key, a bad
value, a duplicate name or an unknown back-end is one :class:`UserError` line naming
the file, the variant and the key.
"""

from __future__ import annotations

import dataclasses
import re
import tomllib
from pathlib import Path
from typing import Any

from graphnav import config as config_mod
from graphnav.config import Config, ConfigError
from graphnav.core.errors import UserError

__all__ = [
    "Variant",
    "load_variants",
    "plain",
]

_NAME = re.compile(r"^[A-Za-z0-9_+.-]+$")
_VARIANT_KEYS = ("name", "backend", "note", "set")


@dataclasses.dataclass(frozen=True)
class Variant:
    """``label``: the variant's name (its run folder); ``overrides``: dotted keys."""

    label: str
    backend: str
    overrides: tuple[tuple[str, Any], ...] = ()
    note: str = ""

    def config(self, base: Config) -> Config:
        """``base`` with this variant's overrides applied (validated once)."""
        return config_mod.override_many(base, list(self.overrides))

    def as_dict(self) -> dict:
        return {
            "label": self.label,
            "backend": self.backend,
            "set": {k: v for k, v in self.overrides},
            "note": self.note,
        }


def plain(backends: list[str]) -> list[Variant]:
    """One variant per back-end, without overrides (what ``--backend a,b`` means)."""
    return [Variant(b, b) for b in backends]


def _flatten(table: dict, prefix: str = "") -> list[tuple[str, Any]]:
    items: list[tuple[str, Any]] = []
    for k, v in table.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            items += _flatten(v, key + ".")
        else:
            items.append((key, v))
    return items


def load_variants(path: Path, base: Config) -> tuple[list[Variant], str]:
    """The variants of ``path`` and the reference label, validated against ``base``."""
    from graphnav.estimators.registry import BACKENDS

    path = Path(path)
    try:
        table = tomllib.loads(path.read_text())
    except OSError as exc:
        raise UserError(f"{path}: cannot read the variants file ({exc.strerror})") from None
    except tomllib.TOMLDecodeError as exc:
        raise UserError(f"{path}: not valid TOML ({exc})") from None
    extra = sorted(set(table) - {"reference", "variants"})
    if extra:
        raise UserError(f"{path}: unknown top-level key(s) {', '.join(extra)}")
    raw = table.get("variants")
    if not isinstance(raw, list) or not raw:
        raise UserError(f"{path}: needs at least one [[variants]] table")
    variants: list[Variant] = []
    for i, v in enumerate(raw):
        where = f"{path}: variants[{i}]"
        if not isinstance(v, dict):
            raise UserError(f"{where}: expected a table")
        unknown = sorted(set(v) - set(_VARIANT_KEYS))
        if unknown:
            raise UserError(f"{where}: unknown key(s) {', '.join(unknown)}")
        name, backend = v.get("name"), v.get("backend")
        if not isinstance(name, str) or not _NAME.match(name):
            raise UserError(f"{where}: name must be letters, digits, _ - + . (got {name!r})")
        where = f"{path}: variant {name!r}"
        if name in {x.label for x in variants}:
            raise UserError(f"{where}: defined twice")
        if backend not in BACKENDS:
            raise UserError(
                f"{where}: backend {backend!r} unknown; choose from {', '.join(sorted(BACKENDS))}"
            )
        sets = v.get("set", {})
        if not isinstance(sets, dict):
            raise UserError(f"{where}: set must be a table of overrides")
        variant = Variant(name, backend, tuple(_flatten(sets)), str(v.get("note", "")))
        try:
            variant.config(base)
        except (ConfigError, ValueError, TypeError) as exc:
            raise UserError(f"{where}: {exc}") from None
        variants.append(variant)
    reference = table.get("reference", variants[0].label)
    if reference not in {x.label for x in variants}:
        raise UserError(f"{path}: reference {reference!r} is not one of the variants")
    return variants, reference
