"""``graphnav budget``: registry validation, share arithmetic and a
tiny end-to-end budget."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from graphnav import config
from graphnav.cli import main
from graphnav.config.packaged import CONFIG_DIR
from graphnav.evaluation.budget import summarise
from graphnav.evaluation.budget_registry import Source, build_variants, load_registry
from graphnav.evaluation.executor import RunOutcome

REPO = Path(__file__).resolve().parents[2]
DEFAULT = CONFIG_DIR / "default.toml"

TINY = """
[camera_stamp_jitter]
description = "jitter of the camera's arrival stamps"
off = ["sensors.camera.stamp_jitter_std_s=0.0"]

[wheel_slip]
description = "per-wheel multiplicative slip"
off = ["sensors.encoder.slip_std=0.0"]
"""


def test_unknown_registry_key_exits_2_naming_it(tmp_path: Path, capsys) -> None:
    reg = tmp_path / "sources.toml"
    reg.write_text(TINY + '\n[bogus]\ndescription = "x"\noff = ["sensors.camera.no_such_key=0"]\n')
    rc = main(["budget", str(DEFAULT), "--out", str(tmp_path / "B"), "--sources", str(reg)])
    err = capsys.readouterr().err.strip()
    assert rc == 2
    assert len(err.splitlines()) == 1
    assert "bogus" in err and "sensors.camera.no_such_key" in err
    assert not (tmp_path / "B" / "runs").exists()  # stopped before any run


def test_variants_switch_the_right_sources(tmp_path: Path) -> None:
    reg = tmp_path / "sources.toml"
    reg.write_text(TINY)
    cfg = config.apply_overrides(config.load(DEFAULT), ["sensors.camera.stamp_jitter_std_s=0.003"])
    v = {x.name: x.cfg for x in build_variants(cfg, load_registry(reg), reg)}
    assert sorted(v) == sorted(
        ["all", "none"]
        + [f"{k}:{s}" for k in ("alone", "allbut") for s in ("camera_stamp_jitter", "wheel_slip")]
    )
    jit = {k: c.sensors.camera.stamp_jitter_std_s for k, c in v.items()}
    slip = {k: c.sensors.encoder.slip_std for k, c in v.items()}
    assert jit == {
        "all": 0.003, "none": 0.0, "alone:camera_stamp_jitter": 0.003,
        "allbut:camera_stamp_jitter": 0.0, "alone:wheel_slip": 0.0, "allbut:wheel_slip": 0.003,
    }  # fmt: skip
    assert slip["all"] == slip["allbut:camera_stamp_jitter"] == slip["alone:wheel_slip"] == 0.01
    assert slip["none"] == slip["allbut:wheel_slip"] == slip["alone:camera_stamp_jitter"] == 0.0


def test_share_is_the_marginal_contribution() -> None:
    sources = [Source("a", "source a", ("x=1",)), Source("b", "source b", ("y=1",))]

    class V:
        def __init__(self, name):
            self.name = name

    variants = [V(n) for n in ("all", "none", "alone:a", "allbut:a", "alone:b", "allbut:b")]
    l2 = {"all": [10, 12], "none": [1, 1], "alone:a": [8, 8], "allbut:a": [4, 6]}
    l2 |= {"alone:b": [5, 5], "allbut:b": [9, 9]}
    outcomes = [
        RunOutcome(
            "ekf", seed, Path("."), True,
            metrics={"rms_l2_m": v[seed] / 1000.0, "rms_theta_deg": v[seed] / 10.0}, tag=tag,
        )
        for tag, v in l2.items()
        for seed in (0, 1)
    ]  # fmt: skip
    s = summarise(sources, variants, ["ekf"], outcomes)
    a = s["budget"]["ekf"]["sources"]["a"]
    assert a["share_rms_l2_m"] == pytest.approx((11 - 5) / 11)
    assert a["share_rms_theta_deg"] == pytest.approx((1.1 - 0.5) / 1.1)
    assert a["alone_rms_l2_m"] == pytest.approx(8.0)  # mm
    assert a["alone_minus_none_rms_l2_m"] == pytest.approx(7.0)
    assert a["share_se_rms_l2_m"] == pytest.approx(0.0)  # both seeds differ by 6 mm
    b = s["budget"]["ekf"]["sources"]["b"]
    assert b["share_rms_l2_m"] == pytest.approx((11 - 9) / 11)


def test_tiny_budget_writes_the_three_files(tmp_path: Path) -> None:
    reg = tmp_path / "sources.toml"
    reg.write_text(TINY)
    out = tmp_path / "B"
    args = [
        "budget", str(DEFAULT), "--out", str(out), "--sources", str(reg), "--runs", "1",
        "--backend", "ekf", "--jobs", "2", "--quiet",
        "--set", 'vision.mode="ideal"', "--set", "run.closed_loop_max_s=8",
        "--set", "sensors.camera.stamp_jitter_std_s=0.003",
    ]  # fmt: skip
    assert main(args) == 0
    assert (out / "budget.png").stat().st_size > 1000
    data = json.loads((out / "budget.json").read_text())
    assert set(data["variants"]) == {
        "all", "none", "alone:camera_stamp_jitter", "allbut:camera_stamp_jitter",
        "alone:wheel_slip", "allbut:wheel_slip",
    }  # fmt: skip
    assert data["failures"] == []
    rows = data["budget"]["ekf"]["sources"]
    assert list(rows) == ["camera_stamp_jitter", "wheel_slip"]
    for r in rows.values():
        assert r["alone_rms_l2_m"] > 0 and r["allbut_rms_l2_m"] > 0
    md = (out / "budget.md").read_text()
    table = [ln for ln in md.splitlines() if ln.startswith("| camera_stamp_jitter |")]
    assert len(table) == 2  # the budget row and the source list row
    assert "share" in md.lower() and "E[all]" in md
    assert md.count("| wheel_slip |") == 2
    # --resume: every run finished with the same task and code, none runs again
    assert main([*args, "--resume"]) == 0
    again = json.loads((out / "budget.json").read_text())
    assert again["experiment"]["reused_runs"] == 6
    assert again["budget"] == data["budget"]
    assert "6 of them reused from earlier, --resume" in (out / "budget.md").read_text()


def test_kinds_limit_the_per_source_variants(tmp_path: Path) -> None:
    from graphnav.core.errors import UserError

    reg = tmp_path / "sources.toml"
    reg.write_text(TINY)
    cfg = config.load(DEFAULT)
    names = [v.name for v in build_variants(cfg, load_registry(reg), reg, ("allbut",))]
    assert names == ["all", "none", "allbut:camera_stamp_jitter", "allbut:wheel_slip"]
    with pytest.raises(UserError, match="--kinds"):
        build_variants(cfg, load_registry(reg), reg, ("alone", "both"))
