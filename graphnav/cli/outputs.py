"""The one rule for what a command may write over: never mix old and new results.

A command that writes an ``--out`` folder refuses a non-empty folder unless it is asked
to continue its own earlier output (``--resume``, which the command then checks itself)
or to start afresh (``--force``, which empties the folder first). A command that writes
an ``--out`` file refuses an existing file unless ``--force`` (the file is then removed
before the command writes its new one).
"""

from __future__ import annotations

import shutil
from pathlib import Path

from graphnav.core.errors import UserError

__all__ = ["claim_out_dir", "claim_out_file", "force_option"]


def force_option(sp, what: str = "folder") -> None:
    """--force of every command that writes an --out ``what`` ("folder" or "file")."""
    effect = "empty it first" if what == "folder" else "replace it"
    sp.add_argument(
        "--force",
        action="store_true",
        help=f"--out may be an existing {what}: {effect} (without --force a non-empty "
        f"--out {what} is refused, so old and new results never mix)",
    )


def _protected(path: Path) -> bool:
    """True for a folder that --force must never empty: the file system's root, the
    home folder, or a folder holding the current working directory."""
    resolved = path.resolve()
    cwd = Path.cwd().resolve()
    return resolved in (Path(resolved.anchor), Path.home().resolve()) or (
        cwd == resolved or resolved in cwd.parents
    )


def claim_out_dir(out: Path, *, force: bool = False, resume: bool | None = None) -> Path:
    """Check ``out`` before a command writes its output folder there.

    Missing or empty: fine. Non-empty: with ``resume`` fine (the command reuses its own
    finished work and refuses what is not its own); with ``force`` emptied now; else a
    :class:`UserError` naming the folder and both ways out. A file at ``out`` is refused.
    """
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise UserError(f"--out {out}: exists and is not a folder")
    if not out.is_dir() or not any(out.iterdir()) or resume:
        return out
    if not force:
        raise UserError(
            f"--out {out}: the folder is not empty; choose a new folder, pass --force to "
            "empty it first" + (", or --resume to continue its runs" if resume is not None else "")
        )
    if _protected(out):
        raise UserError(f"--out {out}: --force refuses to empty this folder; choose another")
    for child in out.iterdir():
        if child.is_dir() and not child.is_symlink():
            shutil.rmtree(child)
        else:
            child.unlink()
    return out


def claim_out_file(out: Path, *, force: bool = False) -> Path:
    """Check ``out`` before a command writes its output file there: an existing file is
    refused unless ``force`` (then removed now); a folder at ``out`` is always refused."""
    out = Path(out)
    if out.is_dir():
        raise UserError(f"--out {out}: is a folder; give a file name")
    if out.exists() or out.is_symlink():
        if not force:
            raise UserError(f"--out {out}: exists already; choose a new name or pass --force")
        out.unlink()
    return out
