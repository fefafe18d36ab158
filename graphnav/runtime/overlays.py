"""The config a replay runs with, in layers, and where its noise figures came from.

Layers, each above the one before (docs/design/import.md "The overlay"):

1. the log's config (``meta.json``), or the user's ``--config`` file instead;
2. the import's overlay ``RUNDIR/import_overlay.toml`` (the messages' rates and noise
   figures; with the log's config only: a ``--config`` is taken as the user gave it);
3. each ``--overlay FILE`` in order (e.g. a ``graphnav identify`` file);
4. ``--set KEY=VALUE``.

``graphnav run --overlay`` takes layers 3 and 4 over its config through the same
:func:`apply_layers` (same messages, same metrics.json ``config_layers``). An overlay
key that this graphnav's config does not have is not applied and is named in one line.
:func:`noise_sources` says, per sensor, whether the estimator's noise figures came
from the log (its messages), from the user, or from neither (then the packaged
default.toml's, which are the simulated Pioneer's), and makes the one line a replay
prints in that last case.
"""

from __future__ import annotations

import dataclasses
import typing
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from graphnav import config as config_mod
from graphnav.config import Config
from graphnav.core.errors import UserError

__all__ = [
    "ConfigLayers",
    "apply_layers",
    "build_replay_config",
    "is_config_key",
    "noise_sources",
]

_NOISE_PREFIX = "estimator.noise."
# The sensors whose noise figures an imported log's replay needs, and the stream each
# reads its per-message variances from.
_NOISE_SENSORS = {"encoder": "encoder", "gyro": "gyro", "orientation": "orientation"}


@dataclass
class ConfigLayers:
    """What each layer set: ``applied`` {layer name: [dotted keys]}, ``skipped``
    {layer name: [keys not in this config]}, and the one-line notes."""

    applied: dict[str, list[str]] = field(default_factory=dict)
    skipped: dict[str, list[str]] = field(default_factory=dict)
    user_config: bool = False
    notes: list[str] = field(default_factory=list)

    def as_dict(self) -> dict[str, Any]:
        return {"applied": self.applied, "not_in_config": self.skipped,
                "user_config": self.user_config}  # fmt: skip


def is_config_key(dotted_key: str) -> bool:
    """True if ``dotted_key`` names a field of :class:`Config` (any depth)."""
    tp: Any = Config
    for name in dotted_key.split("."):
        if not dataclasses.is_dataclass(tp):
            return False
        names = {f.name for f in dataclasses.fields(tp)}
        if name not in names or name == "base_dir":
            return False
        tp = typing.get_type_hints(tp)[name]
    return True


def _apply(
    cfg: Config, name: str, pairs: list[tuple[str, Any]], layers: ConfigLayers, who: str
) -> Config:
    known = [(k, v) for k, v in pairs if is_config_key(k)]
    unknown = [k for k, _ in pairs if not is_config_key(k)]
    try:
        cfg = config_mod.override_many(cfg, known)
    except config_mod.ConfigError as exc:
        raise UserError(f"{name}: {exc}") from None
    layers.applied[name] = [k for k, _ in known]
    if unknown:
        layers.skipped[name] = unknown
        layers.notes.append(
            f"{who}: {name}: {len(unknown)} keys not in this graphnav's config, not applied: "
            + ", ".join(unknown)
        )
    return cfg


def build_replay_config(
    run_dir: Path,
    meta: dict[str, Any],
    cfg: Config | None,
    overlays: Sequence[Path] = (),
    overrides: Sequence[str] = (),
) -> tuple[Config, ConfigLayers]:
    """The replay's config from the layers of the module docstring, and what each set."""
    from graphnav.io.import_overlay import IMPORT_OVERLAY, read_overlay

    layers = ConfigLayers(user_config=cfg is not None)
    if cfg is None:
        cfg = config_mod.from_dict(meta["config"], source=str(run_dir / "meta.json"))
        own = Path(run_dir) / IMPORT_OVERLAY
        if own.is_file():
            cfg = _apply(cfg, str(own), read_overlay(own), layers, "replay")
    return apply_layers(cfg, overlays, overrides, layers, "replay"), layers


def apply_layers(
    cfg: Config,
    overlays: Sequence[Path],
    overrides: Sequence[str],
    layers: ConfigLayers,
    who: str,
) -> Config:
    """``cfg`` with each ``--overlay`` file's keys over it in order, then ``--set``
    (layers 3 and 4), recording in ``layers`` what each set; ``who`` ("run", "replay")
    starts the one-line notes. UserError naming the file for a missing or bad file."""
    from graphnav.io.import_overlay import read_overlay

    for path in overlays:
        cfg = _apply(cfg, str(path), read_overlay(path), layers, who)
    pairs = config_mod.parse_overrides(list(overrides))
    cfg = config_mod.apply_overrides(cfg, list(overrides))
    layers.applied["--set"] = [k for k, _ in pairs]
    return cfg


def noise_sources(
    run_dir: Path, meta: dict[str, Any], layers: ConfigLayers, cfg: Config, streams: Sequence[str]
) -> dict[str, str]:
    """Sensor -> "messages" | "user" | "log" | "default.toml" for the sensors of
    ``streams``; appends the replay's one line to ``layers.notes`` when some figure
    of an imported log is default.toml's."""
    from graphnav.io.import_overlay import IMPORT_OVERLAY

    record = meta.get("extra", {}).get("import")
    own = str(Path(run_dir) / IMPORT_OVERLAY)
    map_keys = list((record or {}).get("map", {}).get("config", {}))
    user_keys = map_keys + [k for n, ks in layers.applied.items() if n != own for k in ks]
    message_mode = _noise_from(cfg) == "message"
    out = {}
    for sensor, stream in _NOISE_SENSORS.items():
        if stream not in streams:
            continue
        prefix = f"{_NOISE_PREFIX}{sensor}."
        if record is None:
            out[sensor] = "log"  # a simulated log: the figures derived from its [sensors.*]
        elif layers.user_config or any(k.startswith(prefix) for k in user_keys):
            out[sensor] = "user"
        elif any(k.startswith(prefix) for k in layers.applied.get(own, [])) or (
            message_mode and _has_variances(run_dir, stream)
        ):
            out[sensor] = "messages"
        else:
            out[sensor] = "default.toml"
    fallback = [s for s, src in out.items() if src == "default.toml"]
    if fallback:
        layers.notes.append(
            f"replay: estimator noise figures ({', '.join(fallback)}) from default.toml (the "
            "simulated Pioneer's), not from this log: pass --set "
            "estimator.noise.noise_from=message or a graphnav identify file (--overlay FILE)"
        )
    return out


def _noise_from(cfg: Config) -> str | None:
    noise = getattr(cfg.estimator, "noise", None)
    return getattr(noise, "noise_from", None)


def _has_variances(run_dir: Path, stream: str) -> bool:
    """True if the log's ``stream`` holds a per-message variance column (schema 3)."""
    import numpy as np

    from graphnav.logs.runlog import VARIANCE_COLUMNS, read_npz

    path = Path(run_dir) / f"{stream}.npz"
    if not path.is_file():
        return False
    table = read_npz(path)
    return any(c in table and bool(np.any(np.isfinite(table[c]))) for c in VARIANCE_COLUMNS)
