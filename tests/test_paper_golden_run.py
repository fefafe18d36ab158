"""Golden runs: a short closed loop of the paper's protocol, held byte for byte.

Held: ``estimate.tum`` of an 8 s closed-loop run of paper_known_depth.toml (the
realistic lab, real front-end, d* known; seed 0), one run per back-end (ekf,
smoother), equals ``tests/data/golden_runs/<backend>_estimate.tum`` byte for byte.
Why: it is the estimate the controller acted on, so it carries the simulator, the
front-end, the back-end and the controller together; a change that only moves code
must not change one digit of it. The files pin this machine's floating point (numpy,
OpenCV, GTSAM builds); a run elsewhere may differ in the last digits.

Regenerate, only for a change meant to alter these runs (and say so in its commit):
``GRAPHNAV_REGEN_GOLDEN=1 python -m pytest tests/test_paper_golden_run.py`` writes
the files and skips the comparison.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from graphnav import config
from graphnav.runtime.closed_loop import run_closed_loop

RUN_S = 8.0
SEED = 0
HERE = Path(__file__).resolve().parent
GOLDEN = HERE / "data" / "golden_runs"
REGEN = os.environ.get("GRAPHNAV_REGEN_GOLDEN") == "1"


@pytest.mark.parametrize("backend", ["ekf", "smoother"])
def test_paper_run_estimate_matches_golden(tmp_path, backend) -> None:
    cfg = config.load("paper_known_depth")
    cfg = config.override_many(
        cfg, [("estimator.backend", backend), ("run.closed_loop_max_s", RUN_S)]
    )
    run_closed_loop(cfg, tmp_path / "run", seed=SEED, progress=False)
    got = (tmp_path / "run" / "estimate.tum").read_bytes()
    golden = GOLDEN / f"{backend}_estimate.tum"
    if REGEN:
        golden.parent.mkdir(parents=True, exist_ok=True)
        golden.write_bytes(got)
        pytest.skip(f"GRAPHNAV_REGEN_GOLDEN=1: wrote {golden}")
    assert golden.is_file(), f"{golden} missing: GRAPHNAV_REGEN_GOLDEN=1 writes it"
    want = golden.read_bytes()
    if got == want:
        return
    a, b = want.decode().splitlines(), got.decode().splitlines()
    diff = [i for i in range(min(len(a), len(b))) if a[i] != b[i]]
    first = diff[0] if diff else min(len(a), len(b))
    pytest.fail(
        f"{backend}: estimate.tum differs from {golden.name}: {len(b)} lines vs {len(a)}, "
        f"{len(diff)} lines differ, the first at line {first + 1}:\n"
        f"  golden: {a[first] if first < len(a) else '<end>'}\n"
        f"  run:    {b[first] if first < len(b) else '<end>'}"
    )
