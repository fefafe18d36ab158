"""Every relative link of README.md and of every Markdown file under docs/ (subfolders
included) names a file that exists and, with a ``#fragment``, a heading of that file
(GitHub's anchor rule)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
UNDER_DOCS = sorted((REPO / "docs").rglob("*.md"))
DOCS = [REPO / "README.md", *UNDER_DOCS]
LINK = re.compile(r"\]\(([^)\s]+)\)")


def anchor(heading: str) -> str:
    """GitHub's anchor of a heading line: lower case, punctuation dropped, spaces -> -."""
    title = heading.lstrip("#").strip().lower()
    return re.sub(r"[^\w\- ]", "", title).replace(" ", "-")


def anchors(path: Path) -> set[str]:
    """The heading anchors of a Markdown file (headings outside code fences)."""
    out, fence = set(), False
    for line in path.read_text().splitlines():
        if line.startswith("```"):
            fence = not fence
        elif not fence and re.match(r"#{1,6} ", line):
            out.add(anchor(line))
    return out


def links(path: Path) -> list[str]:
    body, fence, out = path.read_text().splitlines(), False, []
    for line in body:
        if line.startswith("```"):
            fence = not fence
        elif not fence:
            out += LINK.findall(line)
    return [x for x in out if not x.startswith(("http://", "https://", "mailto:"))]


def test_the_docs_are_found() -> None:
    """Not hollow: the Markdown files under docs/, those of its subfolders too."""
    assert UNDER_DOCS, "no Markdown file under docs/"
    assert any(p.parent != REPO / "docs" for p in UNDER_DOCS), "no docs/*/ Markdown file"


def test_the_anchor_rule_matches_githubs() -> None:
    heading = "### Table I after the fixes of 2026-12-18: issue 13's 0.5x"
    assert anchor(heading) == "table-i-after-the-fixes-of-2026-12-18-issue-13s-05x"


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: str(p.relative_to(REPO)))
def test_every_relative_link_resolves(doc: Path) -> None:
    bad = []
    for target in links(doc):
        file_part, _, frag = target.partition("#")
        dest = doc if not file_part else (doc.parent / file_part).resolve()
        if not dest.exists():
            bad.append(f"{target}: no such file")
        elif frag and dest.suffix == ".md" and frag not in anchors(dest):
            bad.append(f"{target}: no heading #{frag} in {dest.name}")
    assert not bad, f"{doc.name}: " + "; ".join(bad)
