"""The code style rules, on every Python file of the packages and of experiments/: no
docstring (module, class or function) over 25 lines, no comment block over 10 lines,
no issue citation (an issue number), no date, no citation of notes files outside the
repository, no ``from x import _name`` of a private name."""

from __future__ import annotations

import ast
import io
import re
import tokenize
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
ROOTS = ("graphnav", "ekf_reference", "vision", "control", "experiments")
MAX_DOCSTRING_LINES = 25
MAX_COMMENT_BLOCK = 10
ISSUE = re.compile(r"\bissues?\s*#?\d+", re.IGNORECASE)
DATE = re.compile(r"\b20\d\d-\d\d-\d\d\b")
NOTES = re.compile(r"\b(VISION-NOTES|HELPERS|NOTES)\b")


def violations(path: Path) -> list[str]:
    """Every rule broken in one file, as "line: what"."""
    src = path.read_text()
    out = []
    for node in ast.walk(ast.parse(src)):
        if isinstance(node, ast.Module | ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
            doc = ast.get_docstring(node, clean=False)
            if doc and doc.count("\n") + 1 > MAX_DOCSTRING_LINES:
                line = getattr(node, "lineno", 1)
                out.append(f"{line}: docstring of {doc.count(chr(10)) + 1} lines")
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            for alias in node.names:
                if alias.name.startswith("_") and not alias.name.startswith("__"):
                    out.append(f"{node.lineno}: private import {node.module}.{alias.name}")
    run, start, last = 0, 0, -2
    for tok in tokenize.generate_tokens(io.StringIO(src).readline):
        if tok.type != tokenize.COMMENT:
            continue
        line = tok.start[0]
        if line == last + 1:
            run += 1
        else:
            if run > MAX_COMMENT_BLOCK:
                out.append(f"{start}: comment block of {run} lines")
            run, start = 1, line
        last = line
    if run > MAX_COMMENT_BLOCK:
        out.append(f"{start}: comment block of {run} lines")
    for i, line in enumerate(src.splitlines(), 1):
        for rule, pattern in (("issue cited", ISSUE), ("date", DATE), ("notes file", NOTES)):
            if pattern.search(line):
                out.append(f"{i}: {rule}: {line.strip()[:70]}")
    return out


def test_the_rules_catch_what_they_name(tmp_path: Path) -> None:
    bad = tmp_path / "bad.py"
    doc = "\n".join(["x"] * 26)
    comments = "\n".join(["# c"] * 11)
    cite = " ".join(["issue", "13"])  # assembled, so that this file cites no issue itself
    date = "-".join(["2026", "12", "18"])
    bad.write_text(
        f'"""{doc}"""\nfrom os import _exit\n{comments}\nx = 1\n\n\n'
        f'def f():\n    """As {cite} asked on {date} (NOTES)."""\n'
    )
    found = " | ".join(violations(bad))
    for what in ("docstring of 26", "private import os._exit", "comment block of 11",
                 "issue cited", "date", "notes file"):  # fmt: skip
        assert what in found, (what, found)
    good = tmp_path / "good.py"
    good.write_text('"""Short."""\nfrom os import path\n# one comment\n')
    assert violations(good) == []


@pytest.mark.parametrize("root", ROOTS)
def test_the_code_follows_the_style_rules(root: str) -> None:
    files = sorted((REPO / root).rglob("*.py"))
    assert files, f"{root}/: no Python file found"
    bad = [f"{p.relative_to(REPO)}:{v}" for p in files for v in violations(p)]
    assert not bad, f"{len(bad)} violations:\n" + "\n".join(bad)
