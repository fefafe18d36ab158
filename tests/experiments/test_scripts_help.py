"""Every script under experiments/ answers --help (argparse builds its parser and
formats every help string; a bare "%" in one crashed bench_smoother.py's --help)."""

from __future__ import annotations

import contextlib
import io
import runpy
import sys
from pathlib import Path

import pytest

SCRIPTS = sorted(
    p for p in (Path(__file__).resolve().parents[2] / "experiments").glob("*.py")
    if p.name != "__init__.py"
)  # fmt: skip


@pytest.mark.parametrize("script", SCRIPTS, ids=lambda p: p.name)
def test_script_help(script: Path, monkeypatch) -> None:
    monkeypatch.setattr(sys, "argv", [str(script), "--help"])
    # the script's own sys.path inserts stay in this test (a copy, restored after)
    monkeypatch.setattr(sys, "path", [str(script.parent), *sys.path])  # as when run
    out = io.StringIO()
    with contextlib.redirect_stdout(out), pytest.raises(SystemExit) as done:
        runpy.run_path(str(script), run_name="__main__")
    assert done.value.code == 0, script.name
    assert "usage:" in out.getvalue()
