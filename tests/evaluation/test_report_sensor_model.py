"""The report's sensor-model section and the gap/factorisation counters beside the resets,
built from small fake metrics (the sensor model's own report of the default config)."""

from __future__ import annotations

from pathlib import Path

from graphnav import config as config_mod
from graphnav.estimators.noise import resolve_sensor_model
from graphnav.evaluation import report
from graphnav.evaluation.executor import RunOutcome
from tests.conftest import CONFIGS


def _model_report() -> dict:
    return resolve_sensor_model(config_mod.load(CONFIGS / "paper_known_depth.toml")).report()


def test_every_figure_is_printed_with_its_value_and_source():
    m = _model_report()
    text = "\n".join(report.sensor_model_table({"backends": {"ekf": {"sensor_model": m}}}))
    assert f"### ekf: noise_from = {m['noise_from']}" in text
    rows = [r for r in text.splitlines() if r.startswith("| ") and not r.startswith("| figure")]
    assert len(rows) == len(m["figures"])
    for name, value in m["figures"].items():
        shown = "-" if value is None else f"{float(value):.6g}"
        source = m["noise_source"][name].replace("|", "\\|")
        assert f"| {name} | {shown} | {source} |" in rows
        assert rows[list(m["figures"]).index(name)].replace("\\|", "").count("|") == 4
    assert "Fused: encoder: v, omega; gyro: omega; vision: pose, velocity." in text


def test_no_sensor_model_no_section_and_an_empty_mask_says_none():
    assert report.sensor_model_table({"backends": {"ekf": {"runs_ok": 1}}}) == []
    m = {**_model_report(), "fuse": {"encoder": ["v"], "gyro": [], "vision": ["pose"]}}
    text = "\n".join(report.sensor_model_table({"backends": {"smoother": {"sensor_model": m}}}))
    assert "Fused: encoder: v; gyro: none; vision: pose." in text


def _outcome(label: str, seed: int, metrics: dict) -> RunOutcome:
    base = {"rms_l2_m": 0.1 + seed, "rms_theta_deg": 1.0, "nees_pose_mean": 3.0}
    return RunOutcome(label, seed, Path("."), True, metrics={**base, **metrics})


def test_gap_restarts_and_the_factorisation_stand_beside_the_resets():
    qr = {"smoother_factorization": "qr"}
    outcomes = [
        _outcome("qr", 0, {"smoother_resets": 1, "gap_restarts": 2, **qr}),
        _outcome("qr", 1, {"smoother_resets": 3, "gap_restarts": 4, **qr}),
        _outcome("ekf", 0, {"gap_restarts": 5}),
        _outcome("ekf", 1, {"gap_restarts": 7}),
    ]
    variants = [{"label": "qr", "backend": "smoother"}, {"label": "ekf", "backend": "ekf"}]
    text = "\n".join(report.ablation_table(report.ablation_summary(outcomes, variants, "ekf")))
    assert "| smoother_resets | 2.0 | - |" in text
    assert "| gap_restarts | 3.0 | 6.0 |" in text
    assert "| smoother_factorization | qr | - |" in text
