"""Which code produced a result: the package version and, in a git checkout, the commit.

Recorded in every run's metrics.json (``code_version``) and in every experiment's
summary (compare, budget, faults, sweep), so that a table can be traced to the code that
measured it. ``git`` is asked once per process (2 s timeout); outside a git checkout, or
without git, only the package version is recorded.
"""

from __future__ import annotations

import functools
import subprocess
from importlib import metadata
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[1]


def _git(*args: str) -> str | None:
    try:
        out = subprocess.run(
            ["git", "-C", str(REPO_ROOT), *args],
            capture_output=True, text=True, timeout=2.0, check=True,
        )  # fmt: skip
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip()


@functools.cache
def code_version() -> dict[str, str | bool | None]:
    """{"package": version, "git_commit": sha or None, "git_dirty": bool or None}.

    ``git_dirty``: tracked files differ from the commit (untracked files are ignored).
    """
    try:
        version = metadata.version("graphnav")
    except metadata.PackageNotFoundError:
        version = None
    commit = _git("rev-parse", "HEAD") if (REPO_ROOT / ".git").exists() else None
    dirty = None
    if commit:
        status = _git("status", "--porcelain", "--untracked-files=no")
        dirty = None if status is None else bool(status)
    return {"package": version, "git_commit": commit, "git_dirty": dirty}


def describe(version: dict | None) -> str:
    """One-line form for report headers: "graphnav 0.1.0, commit 1a2b3c4d (with
    uncommitted changes)"."""
    if not version:
        return "code version not recorded"
    text = f"graphnav {version.get('package') or '?'}"
    if version.get("git_commit"):
        text += f", commit {str(version['git_commit'])[:8]}"
        if version.get("git_dirty"):
            text += " (with uncommitted changes)"
    return text
