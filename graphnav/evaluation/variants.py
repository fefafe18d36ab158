"""Named variants of a comparison: a back-end plus config overrides, under a label.

``graphnav compare CONFIG --variants FILE`` (or ``--variants NAME``, a file packaged in
``graphnav/configs/variants/``, e.g. ``main_job``) runs each variant for every seed, in
``runs/<label>/<seed>/``; the report's ablation table
(:func:`graphnav.evaluation.report.ablation_table`) gives each variant's paired
difference against the reference variant on the same seeds.

```toml
reference = "ekf"                   # the variant the others are compared with
[[variants]]                        # name: a folder name (letters, digits, _ - + .)
name = "ekf_gated"
backend = "ekf"                     # note (optional, printed in the report)
config = "paper_known_depth_graph"  # optional: this config instead of CONFIG (a packaged
                                    # name or a path relative to this file), with CONFIG's --set
[variants.set]                      # overrides of this variant ("--set" keys)
"estimator.ekf.vision_rejection_threshold" = 3.0
```

A variant's ``config`` may differ from CONFIG only in ``[estimator]`` and ``[vision]``, so
that every variant of a seed drives through the same world and noise draws. Everything
is validated when the file is loaded, before any run: an unknown key, a bad value, a
duplicate name or an unknown back-end is one :class:`UserError` line naming the file,
the variant and the key.
"""

from __future__ import annotations

import dataclasses
import re
import tomllib
from pathlib import Path
from typing import Any

from graphnav import config as config_mod
from graphnav.config import Config, ConfigError
from graphnav.config.packaged import CONFIG_DIR
from graphnav.core.errors import UserError

__all__ = [
    "VARIANTS_DIR",
    "Variant",
    "load_variants",
    "packaged_variants",
    "plain",
    "variants_path",
]

_NAME = re.compile(r"^[A-Za-z0-9_+.-]+$")
_VARIANT_KEYS = ("name", "backend", "note", "set", "config")
#: The variants files shipped with graphnav, found by name (``--variants main_job``).
VARIANTS_DIR: Path = CONFIG_DIR / "variants"
# The config sections a variant's own config may change: the estimators and the
# front-end. Every other section (world, robot, sensors, path, ...) makes the drive.
_FREE_SECTIONS = ("estimator", "vision", "base_dir")


@dataclasses.dataclass(frozen=True)
class Variant:
    """``label``: the variant's name (its run folder); ``overrides``: dotted keys;
    ``config_name``/``own``: the variant's own config as written in its file and as
    loaded (with the comparison's --set keys), or "" / None for the comparison's."""

    label: str
    backend: str
    overrides: tuple[tuple[str, Any], ...] = ()
    note: str = ""
    config_name: str = ""
    own: Config | None = dataclasses.field(default=None, compare=False, repr=False)

    def config(self, base: Config) -> Config:
        """Its own config, else ``base``, with this variant's overrides applied."""
        return config_mod.override_many(self.own or base, list(self.overrides))

    def as_dict(self) -> dict:
        out = {
            "label": self.label,
            "backend": self.backend,
            "set": {k: v for k, v in self.overrides},
            "note": self.note,
        }
        return {**out, "config": self.config_name} if self.config_name else out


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


def packaged_variants() -> list[str]:
    """The names of the packaged variants files (stems in :data:`VARIANTS_DIR`), sorted."""
    return sorted(p.stem for p in VARIANTS_DIR.glob("*.toml"))


def variants_path(value: str) -> Path:
    """The variants file of ``--variants VALUE``: an existing file, else the packaged
    variants file of that name (``main_job``); a :class:`UserError` naming the packaged
    ones otherwise."""
    path = Path(value)
    if path.is_file():
        return path
    packaged = VARIANTS_DIR / (value if value.endswith(".toml") else f"{value}.toml")
    if "/" not in value and packaged.is_file():
        return packaged
    raise UserError(
        f"--variants {value}: no such file and no packaged variants file of that name "
        f"(packaged: {', '.join(packaged_variants()) or 'none'})"
    )


def _own_config(path: Path, name: object, base: Config, overrides: list[str]) -> Config:
    """The config a variant names (relative to its file, else a packaged name), with the
    comparison's --set ``overrides``; ValueError when it changes the drive."""
    if not isinstance(name, str) or not name:
        raise ValueError(f"config must be a config file or a packaged config name, got {name!r}")
    beside = path.parent / name
    own = config_mod.load(beside if beside.is_file() else name)
    own = config_mod.apply_overrides(own, overrides)
    mine, theirs = config_mod.to_dict(own), config_mod.to_dict(base)
    moved = sorted(k for k in mine if k not in _FREE_SECTIONS and mine[k] != theirs.get(k))
    if moved:
        raise ValueError(
            f"config {name}: differs from the comparison's config in [{'], ['.join(moved)}]; "
            "a variant may change only [estimator] and [vision] (the same drive for all)"
        )
    return own


def load_variants(
    path: Path, base: Config, overrides: list[str] | None = None
) -> tuple[list[Variant], str]:
    """The variants of ``path`` and the reference label, validated against ``base``
    (the comparison's config after its --set ``overrides``, which a variant's own
    ``config`` gets too)."""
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
        try:
            own = None
            if "config" in v:
                own = _own_config(path, v["config"], base, list(overrides or []))
            variant = Variant(
                name,
                backend,
                tuple(_flatten(sets)),
                str(v.get("note", "")),
                str(v.get("config", "")),
                own,
            )
            variant.config(base)
        except (ConfigError, ValueError, TypeError) as exc:
            raise UserError(f"{where}: {exc}") from None
        variants.append(variant)
    reference = table.get("reference", variants[0].label)
    if reference not in {x.label for x in variants}:
        raise UserError(f"{path}: reference {reference!r} is not one of the variants")
    return variants, reference
