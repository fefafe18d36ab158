"""experiments/before_after.py: the paired change of two compare folders, run for run."""

from __future__ import annotations

import json
import runpy
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[2] / "experiments" / "before_after.py"


def _folder(root: Path, rms_by_seed: dict[int, float]) -> Path:
    for seed, rms in rms_by_seed.items():
        run = root / "runs" / "ekf" / str(seed)
        run.mkdir(parents=True)
        (run / "metrics.json").write_text(json.dumps({"rms_l2_m": rms}))
    return root


@pytest.fixture(scope="module")
def mod() -> dict:
    return runpy.run_path(str(SCRIPT))


def test_a_shift_beyond_the_seed_spread_is_not_within_2_se(tmp_path, mod) -> None:
    before = _folder(tmp_path / "b", {0: 0.050, 1: 0.060, 2: 0.055, 3: 0.065})
    after = _folder(tmp_path / "a", {0: 0.060, 1: 0.071, 2: 0.064, 3: 0.076})
    rows, ok = mod["table"](before, after, ["rms_l2_m"])
    assert not ok
    assert "+10.25 +- 0.48 mm" in rows[1] and rows[1].endswith("NO")


def test_noise_around_zero_is_within_2_se(tmp_path, mod) -> None:
    before = _folder(tmp_path / "b", {0: 0.050, 1: 0.060, 2: 0.055, 3: 0.065})
    after = _folder(tmp_path / "a", {0: 0.052, 1: 0.058, 2: 0.056, 3: 0.064})
    rows, ok = mod["table"](before, after, ["rms_l2_m"])
    assert ok and rows[1].endswith("yes")
