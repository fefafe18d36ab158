"""The history EKF in the closed loop: late vision inserted at its stamp, counters in
metrics.json (graphnav/estimators/ekf_extensions.py)."""

from __future__ import annotations

import json
from pathlib import Path

from graphnav import config
from graphnav.config.packaged import CONFIG_DIR
from graphnav.runtime.closed_loop import run_closed_loop

DEFAULT = CONFIG_DIR / "default.toml"


def test_closed_loop_history_ekf_counts_in_metrics(tmp_path: Path) -> None:
    cfg = config.apply_overrides(
        config.load(DEFAULT),
        [
            'vision.mode="ideal"',
            "run.closed_loop_max_s=4",
            'estimator.backend="ekf"',
            "vision.processing_latency_s=0.05",
            "estimator.ekf.history_length_s=0.5",
            "estimator.ekf.vision_pose_rejection_threshold=6.0",
        ],
    )
    m = run_closed_loop(cfg, tmp_path / "run", progress=False)
    saved = json.loads((tmp_path / "run" / "metrics.json").read_text())
    late = saved["late_vision_samples"]
    assert late > 100 and late == m["late_vision_samples"]
    assert saved["out_of_order"]["accepted"] == late == saved["ekf_history"]["rewinds"]
    assert saved["out_of_order"]["accepted_as_current"] == 0
    assert saved["out_of_order"]["rejected_too_old"] == 0
    # each rewind re-applies the ~9 gyro/encoder samples stamped in the 50 ms
    assert 5 * late <= saved["ekf_history"]["reapplied_samples"] <= 12 * late
    pose = saved["gating"]["vision_pose"]
    assert pose["threshold_sigma"] == 6.0 and pose["tested"] == late
    assert saved["gating"]["gyro"]["threshold_sigma"] is None
    assert saved["gating"]["gyro"]["tested"] == 0
