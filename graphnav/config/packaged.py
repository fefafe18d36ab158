"""The configs shipped inside the package (``graphnav/configs/*.toml``, maps and the
error-budget registry beside them), found without reference to a checkout."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

__all__ = ["CONFIG_DIR", "packaged_config", "packaged_names"]

CONFIG_DIR: Path = Path(str(resources.files("graphnav.configs")))


def packaged_names() -> list[str]:
    """The names of the packaged configs (file stems), sorted."""
    return sorted(p.stem for p in CONFIG_DIR.glob("*.toml") if not p.stem.startswith("budget_"))


def packaged_config(name: str) -> Path | None:
    """The packaged config called ``name`` (``paper_known_depth`` or
    ``paper_known_depth.toml``), or None when there is none by that name."""
    if "/" in name or "\\" in name:
        return None
    path = CONFIG_DIR / (name if name.endswith(".toml") else f"{name}.toml")
    return path if path.is_file() else None
