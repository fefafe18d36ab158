"""The configuration: TOML files -> one validated, typed, frozen :class:`Config`.

:mod:`graphnav.config.loader` reads, merges (``extends``) and validates; the sections
live in :mod:`graphnav.config.schema` and the modules beside it (one per subsystem).
"""

from graphnav.config.loader import (
    ConfigError,
    apply_overrides,
    from_dict,
    load,
    load_noise_file,
    override,
    override_many,
    parse_overrides,
    parse_value,
    resolve_path,
    to_dict,
)
from graphnav.config.schema import Config

__all__ = [
    "Config",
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
