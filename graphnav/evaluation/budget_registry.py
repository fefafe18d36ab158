"""The error-source registry of ``graphnav budget`` and the variants built from it.

Registry: a TOML file (default ``graphnav/evaluation/budget_sources.toml``), one table per
source, in the order the budget reports them::

    [camera_time_offset]
    description = "camera stamps late by a constant transport delay"
    off = ["sensors.camera.time_offset_s=0.0"]

``off`` lists ``KEY=VALUE`` config overrides (the ``--set`` syntax) that switch the
source OFF. Every override is applied to the experiment's config while the registry
is loaded, so a key that does not exist in the config schema (or a bad value) stops
the budget with one line naming the registry file, the source and the key, before any
run starts.

Variants of a budget (each a full config):

* ``all``: the config as given (every source as configured: ON);
* ``none``: every source OFF (the floor that is not any registered source);
* ``alone:X``: every source OFF except X;
* ``allbut:X``: every source ON except X (X's ``off`` overrides applied).
"""

from __future__ import annotations

import dataclasses
import tomllib
from importlib import resources
from pathlib import Path

from graphnav import config as config_mod
from graphnav.config import Config
from graphnav.core.errors import UserError

__all__ = [
    "DEFAULT_REGISTRY",
    "KINDS",
    "Source",
    "Variant",
    "build_variants",
    "load_registry",
    "variant_sources",
]

DEFAULT_REGISTRY = Path(str(resources.files("graphnav.evaluation"))) / "budget_sources.toml"


@dataclasses.dataclass(frozen=True)
class Source:
    name: str
    description: str
    off: tuple[str, ...]


@dataclasses.dataclass(frozen=True)
class Variant:
    name: str  # "all", "none", "alone:X", "allbut:X"
    kind: str  # "all" | "none" | "alone" | "allbut"
    source: str  # X, or "" for all / none
    cfg: Config

    @property
    def dir_name(self) -> str:
        return self.name.replace(":", "-")


def load_registry(path: str | Path) -> list[Source]:
    """Parse a registry file; one-line :class:`UserError` for anything malformed."""
    path = Path(path)
    try:
        table = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise UserError(f"{path}: no such budget source registry") from None
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise UserError(f"{path}: not a valid TOML registry: {exc}") from None
    sources = []
    for name, entry in table.items():
        if not isinstance(entry, dict):
            raise UserError(f"{path}: {name}: expected a table with description and off")
        unknown = sorted(set(entry) - {"description", "off"})
        if unknown:
            raise UserError(f"{path}: {name}: unknown field(s) {', '.join(unknown)}")
        desc, off = entry.get("description", ""), entry.get("off")
        if not isinstance(desc, str) or not desc.strip():
            raise UserError(f"{path}: {name}.description: expected a one-line description")
        if not isinstance(off, list) or not off or not all(isinstance(o, str) for o in off):
            raise UserError(f"{path}: {name}.off: expected a non-empty list of KEY=VALUE")
        sources.append(Source(name, desc.strip(), tuple(o.strip() for o in off)))
    if not sources:
        raise UserError(f"{path}: the registry lists no sources")
    return sources


def _switch_off(cfg: Config, sources: list[Source], registry: Path) -> Config:
    for src in sources:
        try:
            cfg = config_mod.apply_overrides(cfg, list(src.off))
        except config_mod.ConfigError as exc:
            raise UserError(f"{registry}: source {src.name}: {exc}") from None
    return cfg


KINDS = ("alone", "allbut")


def build_variants(
    cfg: Config, sources: list[Source], registry: str | Path, kinds: tuple[str, ...] = KINDS
) -> list[Variant]:
    """The variants' configs (module doc): ``all``, ``none`` and, per source, the
    ``kinds`` asked for (both by default); validates every override first."""
    bad = [k for k in kinds if k not in KINDS]
    if bad or not kinds:
        raise UserError(f"--kinds: expected alone and/or allbut, got {', '.join(kinds) or '()'}")
    registry = Path(registry)
    for src in sources:  # each source's overrides alone: names the bad key
        _switch_off(cfg, [src], registry)
    return [
        Variant(name, kind, source, _switch_off(cfg, off, registry))
        for name, kind, source, off in variant_sources(sources, kinds)
    ]


def variant_sources(
    sources: list[Source], kinds: tuple[str, ...] = KINDS
) -> list[tuple[str, str, str, list[Source]]]:
    """(name, kind, source, the sources switched off) of every variant, in the budget's
    order: ``all``, ``none`` and, per source, the ``kinds`` asked for."""
    out: list[tuple[str, str, str, list[Source]]] = [
        ("all", "all", "", []),
        ("none", "none", "", list(sources)),
    ]
    for src in sources:
        if "alone" in kinds:
            others = [s for s in sources if s.name != src.name]
            out.append((f"alone:{src.name}", "alone", src.name, others))
        if "allbut" in kinds:
            out.append((f"allbut:{src.name}", "allbut", src.name, [src]))
    return out
