"""The import contracts of pyproject.toml ([tool.importlinter], docs/design/layering.md)
hold on this tree, and they are not hollow: one wrong import in a copy breaks them."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ("graphnav", "ekf_reference", "vision", "control")
LINT = (
    "import sys; from importlinter.cli import lint_imports; "
    "sys.exit(lint_imports(config_filename='pyproject.toml', no_cache=True, no_logo=True))"
)


def lint_imports(root: Path) -> subprocess.CompletedProcess:
    """``lint-imports`` on the tree at ``root`` (its pyproject.toml, its packages first
    on the path)."""
    env = {**os.environ, "PYTHONPATH": str(root), "COLUMNS": "200"}
    return subprocess.run(
        [sys.executable, "-c", LINT], cwd=root, env=env, capture_output=True, text=True,
        timeout=300,
    )  # fmt: skip


def test_the_import_contracts_hold() -> None:
    proc = lint_imports(REPO)
    assert proc.returncode == 0, proc.stdout[-6000:] + proc.stderr[-2000:]


def test_a_wrong_import_breaks_them(tmp_path: Path) -> None:
    """``import gtsam`` in graphnav/runtime/feed.py (a copy): the gtsam contract fails."""
    for pkg in PACKAGES:
        shutil.copytree(REPO / pkg, tmp_path / pkg, ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(REPO / "pyproject.toml", tmp_path / "pyproject.toml")
    feed = tmp_path / "graphnav" / "runtime" / "feed.py"
    feed.write_text(feed.read_text() + "\nimport gtsam  # noqa: E402,F401\n")
    proc = lint_imports(tmp_path)
    assert proc.returncode == 1, proc.stdout[-4000:] + proc.stderr[-2000:]
    assert "graphnav.runtime.feed -> gtsam" in proc.stdout
