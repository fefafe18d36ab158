"""Which code produced a result: the package version and the git commit it ran from.

Recorded in every run's metrics.json (``code_version``) and in every experiment's
summary, so that a table can be traced to the code that measured it. The checkout is
the git work tree whose top level is the folder holding the imported ``graphnav``
package (an editable install or PYTHONPATH); an installed copy, or one inside some other
repository, is not a checkout, and the record says so.
"""

from __future__ import annotations

import functools
import shutil
import subprocess
from importlib import metadata, resources
from pathlib import Path

__all__ = ["NOT_A_CHECKOUT", "code_version", "describe", "source_root", "version_of"]

NOT_A_CHECKOUT = "none (not a git checkout)"


def source_root() -> Path:
    """The folder holding the imported ``graphnav`` package."""
    return Path(str(resources.files("graphnav"))).resolve().parent


def _git(root: Path, *args: str) -> str | None:
    try:
        out = subprocess.run(
            ["git", "-C", str(root), *args],
            capture_output=True, text=True, timeout=2.0, check=True,
        )  # fmt: skip
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip()


def version_of(root: Path, package: str | None) -> dict[str, str | bool | None]:
    """{"package", "git_commit", "git_dirty", "checkout"} of the sources at ``root``.

    ``checkout``: the work tree's path; :data:`NOT_A_CHECKOUT`; or "unknown (...)" when
    git cannot be asked. ``git_dirty``: tracked files differ from the commit (untracked
    files are ignored). Commit and dirty are None outside a checkout.
    """
    record: dict[str, str | bool | None] = {
        "package": package, "git_commit": None, "git_dirty": None, "checkout": NOT_A_CHECKOUT,
    }  # fmt: skip
    if shutil.which("git") is None:
        record["checkout"] = "unknown (git is not installed)"
        return record
    top = _git(root, "rev-parse", "--show-toplevel")
    if top is None or Path(top).resolve() != Path(root).resolve():
        return record
    commit = _git(root, "rev-parse", "HEAD")
    if not commit:
        record["checkout"] = f"unknown (git rev-parse HEAD failed in {root})"
        return record
    status = _git(root, "status", "--porcelain", "--untracked-files=no")
    record.update(
        git_commit=commit, git_dirty=None if status is None else bool(status), checkout=top
    )
    return record


@functools.cache
def code_version() -> dict[str, str | bool | None]:
    """:func:`version_of` this process's graphnav (git is asked once per process)."""
    try:
        package = metadata.version("graphnav")
    except metadata.PackageNotFoundError:
        package = None
    return version_of(source_root(), package)


def describe(version: dict | None) -> str:
    """One line for report headers: "graphnav 0.1.0, commit 1a2b3c4d (with uncommitted
    changes)", or "graphnav 0.1.0, none (not a git checkout)"."""
    if not version:
        return "code version not recorded"
    text = f"graphnav {version.get('package') or '?'}"
    if version.get("git_commit"):
        text += f", commit {str(version['git_commit'])[:8]}"
        if version.get("git_dirty"):
            text += " (with uncommitted changes)"
    elif version.get("checkout"):
        text += f", {version['checkout']}"
    return text
