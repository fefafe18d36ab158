"""Every variants file and sweep file under experiments/ loads: its overrides name real
config keys with valid values (a renamed key or file breaks this, not a week-long run)."""

from __future__ import annotations

from pathlib import Path

import pytest

from graphnav import config
from graphnav.evaluation.sweep_spec import load_sweep
from graphnav.evaluation.variants import load_variants
from tests.conftest import CONFIGS, REPO

VARIANTS = sorted((REPO / "experiments" / "variants").glob("*.toml"))
SWEEPS = sorted((REPO / "experiments" / "sweeps").glob("*.toml"))


def test_there_are_files_to_check() -> None:
    assert len(VARIANTS) >= 5 and len(SWEEPS) >= 2


@pytest.mark.parametrize("path", VARIANTS, ids=lambda p: p.name)
def test_a_variants_file_loads(path: Path) -> None:
    cfg = config.load(CONFIGS / "paper_known_depth.toml")
    variants, reference = load_variants(path, cfg)
    assert variants and reference in {v.label for v in variants}


@pytest.mark.parametrize("path", SWEEPS, ids=lambda p: p.name)
def test_a_sweep_file_loads(path: Path) -> None:
    assert load_sweep(path).tasks()
