"""User-facing errors: the CLI prints their one-line message and exits 2."""

import tomllib
from pathlib import Path
from typing import Any

__all__ = ["EstimatorError", "UserError", "read_toml"]


class UserError(Exception):
    """Bad input from the user (missing file, bad option, unreadable run log)."""


class EstimatorError(RuntimeError):
    """A back-end could not continue on valid input (e.g. the smoother's GTSAM solve
    failed even after re-initialising its window). The CLI prints the one-line
    message and exits 1 (not a user error)."""


def read_toml(path: str | Path, kind: str) -> dict[str, Any]:
    """The TOML table of the ``kind`` file ``path`` (e.g. "map", "sweep"); a missing or
    invalid file is a UserError naming it."""
    p = Path(path)
    try:
        return tomllib.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise UserError(f"{p}: no such {kind} file") from None
    except tomllib.TOMLDecodeError as exc:
        raise UserError(f"{p}: not valid TOML: {exc}") from None
