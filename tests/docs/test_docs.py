"""The documents' own rules: README.md is a user's guide of at most 200 lines with
exactly one date (its results table's) and no commit hash or issue number; the task
guides under docs/guide/ carry no date, commit hash or issue number (those belong in
docs/results/); and every relative link of README.md and of every Markdown file under
docs/ names a file that exists and, with a ``#fragment``, a heading of that file
(GitHub's anchor rule)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
README = REPO / "README.md"
UNDER_DOCS = sorted((REPO / "docs").rglob("*.md"))
GUIDE = sorted((REPO / "docs" / "guide").rglob("*.md"))
DOCS = [README, *UNDER_DOCS]
LINK = re.compile(r"\]\(([^)\s]+)\)")
README_MAX_LINES = 200
# A commit hash: 7-40 hex digits with at least one digit and one letter, a word of its
# own; not a colour code (#1f77b4ff) and not part of a longer word or number.
COMMIT = re.compile(r"(?<![#\w])(?=[0-9a-f]*[0-9])(?=[0-9a-f]*[a-f])[0-9a-f]{7,40}(?!\w)")
DATE = re.compile(r"(?<![\w-])(?:19|20)\d\d-(?:0[1-9]|1[0-2])-(?:0[1-9]|[12]\d|3[01])(?![\w-])")
ISSUE = re.compile(r"\bissues?\s+#?\d+", re.IGNORECASE)


def commit_hashes(text: str) -> list[str]:
    """The words of ``text`` that look like a commit hash."""
    return COMMIT.findall(text)


def dates(text: str) -> list[str]:
    """The calendar dates (YYYY-MM-DD) of ``text``."""
    return DATE.findall(text)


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
    """The relative link targets of a Markdown file (outside code fences)."""
    body, fence, out = path.read_text().splitlines(), False, []
    for line in body:
        if line.startswith("```"):
            fence = not fence
        elif not fence:
            out += LINK.findall(line)
    return [x for x in out if not x.startswith(("http://", "https://", "mailto:"))]


def rel(path: Path) -> str:
    return str(path.relative_to(REPO))


def test_the_docs_are_found() -> None:
    """Not hollow: the Markdown files under docs/, those of its subfolders, the guide."""
    assert UNDER_DOCS, "no Markdown file under docs/"
    assert any(p.parent != REPO / "docs" for p in UNDER_DOCS), "no docs/*/ Markdown file"
    assert GUIDE, "no Markdown file under docs/guide/"


def test_the_checks_find_what_they_look_for() -> None:
    """The patterns catch a hash, a date and an issue number, and spare look-alikes."""
    day, cite = "-".join(("2026", "12", "18")), " ".join(("issue", "13"))
    text = f"at commit 9d53ba2 ({day}), {cite}; colour #1f77b4ff, 1e-6, deadbeef, 3.5e10"
    assert commit_hashes(text) == ["9d53ba2"]
    assert dates(text) == [day]
    assert ISSUE.findall(text) == [cite]
    assert commit_hashes("e78b1f7c0ffee12 and 1234567") == ["e78b1f7c0ffee12"]


def test_the_anchor_rule_matches_githubs() -> None:
    heading = "### Table I, known d*: the main job's 8 seeds (x0.5)"
    assert anchor(heading) == "table-i-known-d-the-main-jobs-8-seeds-x05"


def test_the_readme_is_at_most_200_lines() -> None:
    n = len(README.read_text().splitlines())
    assert n <= README_MAX_LINES, f"README.md has {n} lines, at most {README_MAX_LINES}"


def test_the_readme_has_exactly_one_date() -> None:
    found = dates(README.read_text())
    assert len(found) == 1, f"README.md: {len(found)} dates, expected one (its results'): {found}"


def test_the_readme_gives_exactly_what_ci_runs() -> None:
    """The test command of "The two commands of a fresh machine" is .ci/run's last line."""
    ci = (REPO / ".ci" / "run").read_text().strip().splitlines()[-1]
    assert ci.startswith("python3 -m venv .venv"), f".ci/run: last line {ci!r}"
    assert ci in README.read_text().splitlines(), "README.md lacks .ci/run's command verbatim"


@pytest.mark.parametrize("doc", [README, *GUIDE], ids=rel)
def test_no_commit_hash_or_issue_number(doc: Path) -> None:
    text = doc.read_text()
    found = commit_hashes(text) + ISSUE.findall(text)
    assert not found, f"{rel(doc)}: commit hashes or issue numbers (for docs/results/): {found}"


@pytest.mark.parametrize("doc", GUIDE, ids=rel)
def test_no_date_in_the_guide(doc: Path) -> None:
    found = dates(doc.read_text())
    assert not found, f"{rel(doc)}: dates (they belong in docs/results/): {found}"


@pytest.mark.parametrize("doc", DOCS, ids=rel)
def test_every_relative_link_resolves(doc: Path) -> None:
    bad = []
    for target in links(doc):
        file_part, _, frag = target.partition("#")
        dest = doc if not file_part else (doc.parent / file_part).resolve()
        if not dest.exists():
            bad.append(f"{target}: no such file")
        elif frag and dest.suffix == ".md" and frag not in anchors(dest):
            bad.append(f"{target}: no heading #{frag} in {dest.name}")
    assert not bad, f"{rel(doc)}: " + "; ".join(bad)
