"""The equivalence harness's reduced set against the reference renderer and front-end.

tests/data/render_reference/ holds the reduced set recorded at the tag render-reference
(its README gives the command); this tree must pass experiments/render_equivalence.py's
rule against it (PSNR of every noise-free frame >= 45 dB, the front-end's errors against
truth paired within the bound), and the harness must reject a renderer whose principal
point moved by 1 px (docs/design/equivalence.md).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from experiments.render_equivalence import (
    METRICS,
    PSNR_MIN_DB,
    REDUCED_LABS,
    evaluate,
    load_record,
    paired_check,
    psnr_db,
    record,
    save_record,
)

REFERENCE = Path(__file__).resolve().parents[1] / "data" / "render_reference"


@pytest.fixture(scope="module")
def current(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("equiv") / "current"
    record(out, reduced=True)
    return out


def test_reference_data_is_the_reduced_set() -> None:
    frames, doc = load_record(REFERENCE)
    assert doc["meta"]["reduced"] and doc["meta"]["perturb_principal_point_px"] == 0.0
    assert tuple(doc["vision"]) == REDUCED_LABS
    assert len(frames) == len(REDUCED_LABS) * len(doc["meta"]["drives"])
    assert all(a.dtype == np.uint8 and a.shape == (1, 480, 640) for a in frames.values())
    size = sum(p.stat().st_size for p in REFERENCE.iterdir())
    assert size <= 2_000_000


def test_current_tree_is_equivalent_to_the_reference(current: Path) -> None:
    _k, rows = evaluate(REFERENCE, current)
    assert len(rows) == len(REDUCED_LABS) * (1 + len(METRICS))
    failed = [r for r in rows if not r["ok"]]
    assert not failed, failed


def test_principal_point_moved_by_one_pixel_fails(tmp_path: Path) -> None:
    out = tmp_path / "shifted"
    record(out, reduced=True, perturb_cx_px=1.0)
    _k, rows = evaluate(REFERENCE, out)
    psnr = [r for r in rows if r["check"] == "PSNR"]
    assert psnr and all(not r["ok"] and r["min_db"] < PSNR_MIN_DB for r in psnr)
    # the vision check sees it too on the ideal lab (exact calibration): T/d grows ~70 %
    (td,) = [r for r in rows if r["lab"] == "ideal" and r["check"] == "Td_rms"]
    assert td["mean"] > 0.3 * td["reference"] and td["z"] > 2.0


def test_psnr_against_its_definition() -> None:
    a = np.full((4, 4), 100, np.uint8)
    b = a.copy()
    assert psnr_db(a, b) == math.inf
    b[0, 0] = 116  # MSE = 16^2 / 16 = 16
    assert psnr_db(a, b) == pytest.approx(10 * math.log10(255**2 / 16))


def test_paired_rule_identical_shifted_and_noisy() -> None:
    ref = [1.0, 2.0, 3.0, 4.0]
    same = paired_check(ref, list(ref), k=2.0)
    assert same["ok"] and same["mean"] == 0.0 and same["se"] == 0.0
    shifted = paired_check(ref, [x + 0.1 for x in ref], k=2.0)  # SE ~ 0, mean 0.1
    assert not shifted["ok"]
    noisy = paired_check(ref, [1.1, 1.9, 3.1, 3.9], k=2.0)  # mean 0, scatter 0.1
    assert noisy["ok"] and noisy["mean"] == pytest.approx(0.0, abs=1e-12)
    nan_moved = paired_check([1.0, math.nan, 3.0], [1.0, 2.0, 3.0], k=2.0)
    assert not nan_moved["ok"]


def _record_of(path: Path, image: np.ndarray, gain: float) -> Path:
    vision = {"ideal": {d: {name: 1.0 + i for name, _ in METRICS} for i, d in enumerate("ab")}}
    doc = {"meta": {}, "vision": vision, "ae_gains": {"ideal/a": [gain]}}
    save_record(path, {"ideal/a": image[None]}, doc)
    return path


def test_psnr_is_taken_at_the_reference_auto_exposure_gain(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    ref_img = rng.integers(20, 200, size=(48, 64)).astype(np.uint8)
    step = 10 ** (0.5 / 20)  # one 0.5 dB auto-exposure step
    brighter = np.clip(np.rint(ref_img * step), 0, 255).astype(np.uint8)
    ref = _record_of(tmp_path / "ref", ref_img, 1.0)
    _k, rows = evaluate(ref, _record_of(tmp_path / "stepped", brighter, step))
    assert rows[0]["ok"] and rows[0]["ae_rescaled"] == 1 and rows[0]["min_db"] > 50
    assert all(r["ok"] for r in rows[1:])  # identical vision metrics pass
    _k, rows = evaluate(ref, _record_of(tmp_path / "brighter", brighter, 1.0))
    assert not rows[0]["ok"] and rows[0]["min_db"] < 35  # the same gain: a real change
