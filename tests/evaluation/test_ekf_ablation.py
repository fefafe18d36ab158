"""The EKF ablation rows read from run folders (graphnav/evaluation/ekf_ablation.py)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from graphnav.evaluation.ekf_ablation import ablation_rows, ablation_table, ekf_variant


def _run(root: Path, name: str, ekf: dict, cam_s: float, proc_s: float, l2_m: float) -> Path:
    d = root / name
    d.mkdir()
    config = {
        "estimator": {"ekf": ekf},
        "sensors": {"camera": {"time_offset_s": cam_s}},
        "vision": {"processing_latency_s": proc_s},
    }
    (d / "meta.json").write_text(json.dumps({"config": config}))
    metrics = {
        "backend": "ekf", "seed": 0, "rms_l2_m": l2_m, "rms_theta_deg": 1.5, "faults": [],
        "late_vision_samples": 10 if proc_s else 0,
        "out_of_order": {"accepted": 10, "rejected_too_old": 1},
        "gating": {"vision_pose": {"tested": 30, "rejected": 3, "threshold_sigma": 4.0}},
        "ekf_history": {"rewinds": 10, "reapplied_samples": 40},
    }  # fmt: skip
    (d / "metrics.json").write_text(json.dumps(metrics))
    return d


def test_rows_and_table_from_run_folders(tmp_path: Path) -> None:
    h = {"history_length_s": 0.5}
    hg = {"history_length_s": 0.5, "vision_pose_rejection_threshold": 4.0}
    dirs = [
        _run(tmp_path, "a", h, 0.0, 0.0, 0.040),
        _run(tmp_path, "b", h, 0.05, 0.02, 0.044),
        _run(tmp_path, "c", hg, 0.05, 0.02, 0.050),
        tmp_path / "not_a_run",
    ]
    (tmp_path / "not_a_run").mkdir()
    rows = ablation_rows(dirs)
    assert [r["variant"] for r in rows] == ["history", "history", "history+gating"]
    assert rows[1]["rms_l2_mm"] == pytest.approx(44.0)
    assert rows[2]["gated_vision_pose"] == 3 and rows[2]["gated_gyro"] == 0
    assert rows[0]["out_of_order_rejected_too_old"] == 1
    assert rows[1]["latency"] == "camera +50 ms, processing 20 ms"
    table = ablation_table(rows)
    line = next(x for x in table if x.startswith("| history | camera +50"))
    assert "| 44.0 | 1.10 |" in line
    gated = next(x for x in table if x.startswith("| history+gating"))
    assert gated.endswith("| 0 / 0 / 0 / 3 (10.0 %) |")  # 3 of 30 tested: not flagged
    assert not any("rejecting more than" in x for x in table)
    rows[2]["gated_vision_pose"] = 4  # 4 of 30: above 10 %, a likely lock-out
    flagged = next(x for x in ablation_table(rows) if "rejecting more than" in x)
    assert "history+gating (camera +50 ms, processing 20 ms, faults none): vision_pose" in flagged
    assert ekf_variant({}) == "paper"
    assert ekf_variant({"estimator": {"ekf": {**h, "correct_time_offsets": True}}}) == (
        "history+offsets"
    )
