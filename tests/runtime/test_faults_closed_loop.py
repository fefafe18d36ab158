"""Regressions found by the fault catalogue, in the closed loop (real vision)."""

from __future__ import annotations

from graphnav import config
from graphnav.runtime.closed_loop import run_closed_loop
from tests.conftest import CONFIGS


def test_smoother_survives_backwards_stamps(tmp_path):
    """A rejected chain-event frame left a feature set without an anchor key; the next
    chain link then read a relative pose as a world pose (0.26 m RMS over 14 s)."""
    cfg = config.apply_overrides(
        config.load(CONFIGS / "faults.toml"),
        [
            "run.closed_loop_max_s=14",
            'faults=[{kind="samples_backwards", onset_s=8.0, duration_s=5.0}]',
            'estimator.backend="smoother"',
        ],
    )
    m = run_closed_loop(cfg, tmp_path, progress=False)
    assert m["rejected_samples"] > 0
    assert m["rms_l2_m"] < 0.005
    assert m["safe_stop"] is None
