"""Truth and calibration split : graphnav/sim/calibration.py."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from graphnav import config
from graphnav.config import ConfigError
from graphnav.config.packaged import CONFIG_DIR
from graphnav.core.calibration import SCALAR_NAMES
from graphnav.sim.calibration import calibrated_copy, calibration_report, true_calibration

REPO = Path(__file__).resolve().parents[2]
CONFIGS = CONFIG_DIR

# Every std of [calibration], with the odometry and the gyro scale based on the truth.
ALL_ON = [
    "calibration.fx_rel_std=0.005",
    "calibration.fy_rel_std=0.005",
    "calibration.cx_std_px=2.0",
    "calibration.cy_std_px=2.0",
    "calibration.distortion_k1_std=0.003",
    "calibration.distortion_k2_std=0.01",
    "calibration.distortion_p1_std=0.0002",
    "calibration.distortion_p2_std=0.0002",
    "calibration.distortion_k3_std=0.01",
    "calibration.mount_tilt_std_rad=0.002",
    "calibration.mount_yaw_std_rad=0.0087",
    "calibration.lever_arm_std_m=0.005",
    'calibration.odometry_from="truth"',
    "calibration.wheel_radius_rel_std=0.001",
    "calibration.wheel_radius_diff_rel_std=0.0005",
    "calibration.axle_track_rel_std=0.001",
    'calibration.gyro_scale_from="truth"',
    "calibration.gyro_scale_rel_std=0.002",
    "calibration.d_star_std_m=0.005",
    "calibration.camera_time_offset_std_s=0.001",
    "calibration.encoder_time_offset_std_s=0.001",
    "calibration.gyro_time_offset_std_s=0.001",
]
TRUE_ERRORS = [
    "sensors.encoder.axle_track_error=0.01",
    "sensors.gyro.scale_factor_error=0.01",
    "sensors.camera.distortion_k1=-0.27",
    "sensors.camera.mount_yaw_rad=0.01",
    "sensors.camera.lever_arm_x_m=0.05",
]


def _cfg(*items: str) -> config.Config:
    return config.apply_overrides(config.from_dict({}), list(items))


def test_zero_std_copy_equals_truth_and_nominal_odometry() -> None:
    cfg = _cfg(*TRUE_ERRORS)
    truth, cal = true_calibration(cfg).to_dict(), calibrated_copy(cfg, 5).to_dict()
    odometry = {"wheel_radius_left_m", "wheel_radius_right_m", "axle_track_m", "gyro_scale"}
    for name in SCALAR_NAMES:
        if name not in odometry:
            assert cal[name] == truth[name], name
    # "nominal" odometry / gyro scale: the spec-sheet values the firmware ships with.
    assert cal["wheel_radius_left_m"] == cal["wheel_radius_right_m"] == cfg.robot.wheel_radius_m
    assert cal["axle_track_m"] == cfg.robot.axle_track_m
    assert cal["gyro_scale"] == 1.0
    assert truth["axle_track_m"] == pytest.approx(cfg.robot.axle_track_m * 1.01)
    assert truth["gyro_scale"] == pytest.approx(1.01)
    # "truth" with zero stds: the copy is the truth for those too.
    cfg_t = _cfg(*TRUE_ERRORS, 'calibration.odometry_from="truth"',
                 'calibration.gyro_scale_from="truth"')  # fmt: skip
    assert calibrated_copy(cfg_t, 5).to_dict() == true_calibration(cfg_t).to_dict()


def test_copy_reproducible_by_seed_and_never_equal_to_truth() -> None:
    cfg = _cfg(*TRUE_ERRORS, *ALL_ON)
    a, b = calibrated_copy(cfg, 11).to_dict(), calibrated_copy(cfg, 11).to_dict()
    assert a == b
    other = calibrated_copy(cfg, 12).to_dict()
    truth = true_calibration(cfg).to_dict()
    for name in SCALAR_NAMES:
        assert a[name] != truth[name], name
        assert a[name] != other[name], name
    # One parameter's draw does not depend on another parameter's std.
    cfg2 = _cfg(*TRUE_ERRORS, *ALL_ON, "calibration.fy_rel_std=0")
    c2 = calibrated_copy(cfg2, 11).to_dict()
    assert c2["fy_px"] == truth["fy_px"]
    assert c2["fx_px"] == a["fx_px"] and c2["d_star_m"] == a["d_star_m"]


def test_drawn_errors_have_the_configured_std() -> None:
    cfg = _cfg(*ALL_ON)
    truth = true_calibration(cfg).to_dict()
    seeds = range(400)
    err = {n: np.array([calibrated_copy(cfg, s).to_dict()[n] - truth[n] for s in seeds])
           for n in ("fx_px", "cx_px", "mount_yaw_rad", "d_star_m", "axle_track_m")}  # fmt: skip
    expected = {
        "fx_px": 0.005 * 500.0,
        "cx_px": 2.0,
        "mount_yaw_rad": 0.0087,
        "d_star_m": 0.005,
        "axle_track_m": 0.001 * cfg.robot.axle_track_m,
    }
    for name, std in expected.items():
        # 400 draws: the sample std is within ~7 % (2 sigma) of the true one.
        assert np.std(err[name], ddof=1) == pytest.approx(std, rel=0.15), name
        assert abs(np.mean(err[name])) < 0.2 * std, name


def test_wheel_radii_common_scale_and_differential_parts() -> None:
    r = _cfg().robot.wheel_radius_m
    only_scale = _cfg('calibration.odometry_from="truth"', "calibration.wheel_radius_rel_std=0.01")
    c = calibrated_copy(only_scale, 3)
    assert c.wheel_radius_left_m == pytest.approx(c.wheel_radius_right_m * (1.0025 / 0.9975))
    only_diff = _cfg(
        'calibration.odometry_from="truth"',
        "calibration.wheel_radius_diff_rel_std=0.01",
        "sensors.encoder.wheel_radius_error_left=0",
        "sensors.encoder.wheel_radius_error_right=0",
    )
    c = calibrated_copy(only_diff, 3)
    assert c.wheel_radius_left_m != c.wheel_radius_right_m
    assert 0.5 * (c.wheel_radius_left_m + c.wheel_radius_right_m) == pytest.approx(r, rel=1e-12)


def test_radial_distortion_correlation_is_applied() -> None:
    base = [
        "calibration.distortion_k1_std=0.0026",
        "calibration.distortion_k2_std=0.0104",
        "calibration.distortion_k3_std=0.0132",
    ]
    corr = _cfg(*base, "calibration.distortion_radial_corr=[-0.912, 0.806, -0.968]")
    e = np.array([calibrated_copy(corr, s).dist_coeffs[[0, 1, 4]] for s in range(300)])
    c = np.corrcoef(e.T)
    assert c[0, 1] == pytest.approx(-0.912, abs=0.05)
    assert c[1, 2] == pytest.approx(-0.968, abs=0.05)
    # Without correlations the k1 draw is the same stream value (unit lower-triangular L).
    indep = _cfg(*base)
    assert calibrated_copy(indep, 4).dist_coeffs[0] == calibrated_copy(corr, 4).dist_coeffs[0]
    with pytest.raises(ConfigError, match="distortion_radial_corr"):
        _cfg("calibration.distortion_radial_corr=[0.99, 0.99, -0.99]")


def test_explicit_values_override_the_draw() -> None:
    cfg = _cfg(*ALL_ON, "calibration.value.fx_px=480.0", "calibration.value.gyro_scale=1.0",
               "calibration.value.wheel_radius_left_m=0.1")  # fmt: skip
    c = calibrated_copy(cfg, 1)
    assert c.K[0, 0] == 480.0 and c.gyro_scale == 1.0 and c.wheel_radius_left_m == 0.1
    assert c.K[1, 1] != 500.0  # the others are still drawn


def test_report_and_config_roundtrip_through_json() -> None:
    cfg = _cfg(*ALL_ON, "calibration.value.fx_px=480.0")
    rep = calibration_report(cfg, 2)
    assert rep["error"]["fx_px"] == pytest.approx(-20.0)
    table = config.to_dict(cfg)
    table.pop("base_dir")
    text = json.dumps(table)  # None of unset explicit values -> null
    back = config.from_dict(json.loads(text))
    assert calibrated_copy(back, 2).to_dict() == calibrated_copy(cfg, 2).to_dict()


def test_presets_load_and_realistic_copy_differs() -> None:
    ideal = config.load(CONFIGS / "lab_ideal.toml")
    assert (
        calibrated_copy(ideal, 0).to_dict()
        == calibrated_copy(config.load(CONFIGS / "default.toml"), 0).to_dict()
    )
    real = config.load(CONFIGS / "lab_realistic.toml")
    assert calibrated_copy(real, 0).to_dict() != true_calibration(real).to_dict()
    for name in ("paper_known_depth", "paper_estimated_depth", "depth_2p22", "depth_4p34",
                 "deployment_rooms"):  # fmt: skip
        cfg = config.load(CONFIGS / f"{name}.toml")
        assert cfg.calibration == real.calibration, name


# Where a true calibration parameter could be read: the config keys of the truth.
_TRUTH_READS = [
    r"sensors\.camera\.(fx_px|fy_px|cx_px|cy_px|distortion_|mount_|lever_arm_)",
    r"robot\.(wheel_radius_m|axle_track_m)",
    r"world\.d_star_m",
    r"(wheel_radius_error|axle_track_error|scale_factor_error)",
    r"camera_matrix\(",
    r"\b(cam|camera)\.(fx_px|fy_px|cx_px|cy_px|distortion_k|mount_yaw|lever_arm_)",
]
# The estimator side: every package that is given the calibrated copy and may never read
# the truth (docs/design/conventions.md "Truth and the calibrated copy").
_ESTIMATOR_SIDE = ["vision", "ekf_reference", "control", "graphnav/core", "graphnav/estimators"]
# The run loop builds the estimators AND evaluates them against the truth: a truth read
# there must say so on its line (``depth_true_m``, ``log_depth_truth``).
_RUN_LOOP = ["graphnav/runtime"]
# Files the scan must reach (the layout's estimator-side modules), so that a moved
# package cannot make the grep pass on an empty or partial file list.
_MUST_SCAN = [
    "vision/frontend.py",
    "ekf_reference/ekf.py",
    "control/frenet.py",
    "graphnav/core/measurements.py",
    "graphnav/estimators/ekf.py",
    "graphnav/estimators/baselines.py",
    "graphnav/estimators/smoother/smoother.py",
    "graphnav/runtime/setup.py",
]


def _py_files(dirs: list[str]) -> list[Path]:
    files = []
    for d in dirs:
        found = sorted((REPO / d).rglob("*.py"))
        assert found, f"{d}: no Python files (moved?); update the truth-read scan"
        files += found
    return files


def _truth_reads(path: Path, named_truth_ok: bool = False) -> list[str]:
    """Lines of ``path`` that read a true parameter (comments ignored); with
    ``named_truth_ok`` a line that names what it reads as the truth ("true", "truth")."""
    out = []
    for lineno, line in enumerate(path.read_text().splitlines(), 1):
        code = line.split("#", 1)[0]
        if named_truth_ok and re.search(r"true|truth", code):
            continue
        if any(re.search(p, code) for p in _TRUTH_READS):
            out.append(f"{path.name}:{lineno}: {line.strip()}  ({path})")
    return out


def test_the_truth_read_scan_covers_the_layout() -> None:
    scanned = {p.relative_to(REPO).as_posix() for p in _py_files(_ESTIMATOR_SIDE + _RUN_LOOP)}
    missing = [f for f in _MUST_SCAN if f not in scanned]
    assert not missing, f"the truth-read scan misses {missing}"
    assert not any(f.startswith("graphnav/sim/") for f in scanned)


def test_no_estimator_side_module_reads_a_true_parameter() -> None:
    offenders = [o for p in _py_files(_ESTIMATOR_SIDE) for o in _truth_reads(p)]
    offenders += [o for p in _py_files(_RUN_LOOP) for o in _truth_reads(p, named_truth_ok=True)]
    assert not offenders, "\n".join(offenders)


def test_the_grep_finds_a_planted_truth_read(tmp_path: Path) -> None:
    planted = tmp_path / "planted.py"
    planted.write_text(
        "K = camera_matrix(cfg.sensors.camera)\n"
        "d = cfg.world.d_star_m  # a comment does not excuse it\n"
        "depth_true_m = cfg.world.d_star_m\n"
        "# cfg.world.d_star_m in a comment is no read\n"
    )
    assert len(_truth_reads(planted)) == 3
    assert [h.split(":")[1] for h in _truth_reads(planted, named_truth_ok=True)] == ["1", "2"]


def test_run_writes_truth_and_copy_to_meta_and_metrics(tmp_path: Path) -> None:
    from graphnav.runtime.closed_loop import run_closed_loop

    cfg = _cfg(*ALL_ON, 'vision.mode="ideal"', 'estimator.backend="deadreckoning"',
               "run.closed_loop_max_s=1.0")  # fmt: skip
    metrics = run_closed_loop(cfg, tmp_path, seed=7, progress=False)
    expected = calibration_report(cfg, 7)
    assert metrics["calibration"]["calibrated"] == pytest.approx(expected["calibrated"])
    meta = json.loads((tmp_path / "meta.json").read_text())
    assert meta["extra"]["calibration"]["truth"] == pytest.approx(expected["truth"])
    assert metrics["calibration"]["calibrated"]["d_star_m"] != expected["truth"]["d_star_m"]
