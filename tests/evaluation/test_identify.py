"""graphnav identify: the maths on synthetic series with known figures, the simulator's
own figures recovered from a simulated log (bounds stated per figure, measured in
docs/results/identify.md), a position-only (GPS) truth, and bad input."""

from __future__ import annotations

import math
import shutil
import tomllib
from pathlib import Path

import numpy as np
import pytest

from graphnav import config
from graphnav.cli.commands import main
from graphnav.evaluation.allan import allan_deviation, fit_allan
from graphnav.evaluation.identify import identify, overlay_text, overlay_values
from graphnav.evaluation.noise_fit import (
    integrated_autocorrelation,
    interval_velocities,
    pick_std_model,
)
from graphnav.logs.runlog import read_meta, read_npz, write_npz
from graphnav.sim.runner import simulate

DURATION_S = 1800.0
GYRO_SCALE_ERROR = 0.01


# ----------------------------------------------------------------------------- the maths


def test_interval_velocities_of_a_circular_arc_are_exact() -> None:
    """On a circle driven at v, omega the interval means are v, 0 (lateral), omega."""
    t = np.linspace(0.0, 20.0, 2001)
    v, w = 0.4, 0.3
    x, y, th = v / w * np.sin(w * t), v / w * (1 - np.cos(w * t)), w * t
    t_end = np.linspace(1.0, 19.0, 50)
    vf, vl, om = interval_velocities(t, x, y, th, t_end, np.full(50, 0.02))
    # linear interpolation of a 10 ms grid: the chord is cut by < 1e-6 of v
    np.testing.assert_allclose(vf, v, rtol=1e-5)
    np.testing.assert_allclose(vl, 0.0, atol=1e-5)
    np.testing.assert_allclose(om, w, rtol=1e-9)


def test_integrated_autocorrelation_of_an_ar1_process() -> None:
    """AR(1) with coefficient rho: tau_int = (1 + rho) / (1 - rho)."""
    rng = np.random.default_rng(3)
    rho, n = 0.8, 200_000
    e = rng.standard_normal(n)
    x = np.empty(n)
    x[0] = e[0]
    for k in range(1, n):
        x[k] = rho * x[k - 1] + e[k]
    assert integrated_autocorrelation(x) == pytest.approx((1 + rho) / (1 - rho), rel=0.1)
    assert integrated_autocorrelation(rng.standard_normal(n)) == pytest.approx(1.0, abs=0.05)


def test_std_model_recovers_model16_and_prefers_a_constant_when_there_is_one() -> None:
    rng = np.random.default_rng(4)
    motion = rng.uniform(0.0, 0.02, 50_000)
    err = rng.standard_normal(motion.size) * (0.3 * motion + 5e-4)
    chosen, m16, const = pick_std_model(err, motion)
    assert chosen is m16 and m16.delta == pytest.approx(0.3, rel=0.05)
    assert m16.floor == pytest.approx(5e-4, rel=0.05)
    flat = rng.standard_normal(motion.size) * 2e-3
    chosen, m16, const = pick_std_model(flat, motion)
    assert chosen is const and const.floor == pytest.approx(2e-3, rel=0.02)


def test_allan_fit_recovers_white_noise_and_rate_random_walk() -> None:
    """White noise N and a random-walk bias K (as the simulated gyro draws them)."""
    rng = np.random.default_rng(5)
    rate, n = 100.0, 360_000
    N, K = 0.0035, 0.0002
    bias = np.cumsum(K * math.sqrt(1 / rate) * rng.standard_normal(n))
    x = N * math.sqrt(rate) * rng.standard_normal(n) + bias
    fit = fit_allan(allan_deviation(x, rate))
    assert fit.white_density == pytest.approx(N, rel=0.02)
    assert fit.rate_random_walk == pytest.approx(K, rel=0.4)


# ----------------------------------------------------------------------------- a simulated log


def _script(seed: int = 5) -> list[dict]:
    """10 s segments, 0.1-0.7 m/s, |omega| <= 0.15 rad/s (the paper's speed class), 8 %
    of them at standstill, from a fixed generator."""
    rng = np.random.default_rng(seed)
    segs = [{"duration_s": 10.0, "v_mps": 0.0, "omega_radps": 0.0}]
    for _ in range(int(DURATION_S / 10) - 1):
        still = rng.random() < 0.08
        v, w = rng.uniform(0.1, 0.7), rng.uniform(-0.15, 0.15)
        segs.append({"duration_s": 10.0, "v_mps": 0.0 if still else round(v, 3),
                     "omega_radps": 0.0 if still else round(w, 3)})  # fmt: skip
    return segs


@pytest.fixture(scope="module")
def sim_log(tmp_path_factory) -> tuple[Path, config.Config]:
    cfg = config.override_many(
        config.load("default"),
        [("run.duration_s", DURATION_S), ("run.script", _script()),
         ("sensors.gyro.scale_factor_error", GYRO_SCALE_ERROR)],
    )  # fmt: skip
    out = tmp_path_factory.mktemp("identify") / "sim"
    simulate(cfg, out, seed=0, progress=False)
    return out, cfg


@pytest.fixture(scope="module")
def ident(sim_log):
    return identify(sim_log[0])


def _encoder_truth(run_dir: Path, cfg: config.Config) -> dict[str, float]:
    """The encoder's deterministic figures implied by the simulator's truth and the
    calibrated copy the conversion uses (graphnav/sim/sensors.py): a = r_cal / r_true
    per wheel, v' = v (a_L + a_R) / 2, omega' = omega (b_true / b_cal)(a_L + a_R) / 2
    + v (a_R - a_L) / b_cal."""
    cal = read_meta(run_dir)["extra"]["calibration"]
    c, t = cal["calibrated"], cal["truth"]
    a_l = c["wheel_radius_left_m"] / t["wheel_radius_left_m"]
    a_r = c["wheel_radius_right_m"] / t["wheel_radius_right_m"]
    b_cal, b_true = c["axle_track_m"], t["axle_track_m"]
    return {"v_scale": (a_l + a_r) / 2, "omega_scale": b_true / b_cal * (a_l + a_r) / 2,
            "coupling": (a_r - a_l) / b_cal}  # fmt: skip


def _encoder_std_truth(cfg: config.Config, v: np.ndarray, w: np.ndarray):
    """The encoder's residual std the simulator's figures imply at (v, omega): per-wheel
    slip slip_std * |v_wheel| (white) and the tick quantisation, whose differenced
    uniform error has a std of step / (sqrt(6) dt) per wheel."""
    enc, rob = cfg.sensors.encoder, cfg.robot
    b, dt = rob.axle_track_m, 1.0 / enc.rate_hz
    step = 2 * math.pi * rob.wheel_radius_m / enc.ticks_per_rev
    v_l, v_r = v - w * b / 2, v + w * b / 2
    slip2 = enc.slip_std**2 * (v_l**2 + v_r**2)
    q2 = step**2 / (6 * dt**2)
    return np.sqrt(slip2 / 4 + q2 / 2), np.sqrt(slip2 / b**2 + 2 * q2 / b**2)


def test_encoder_scale_offset_and_coupling_are_the_simulators(sim_log, ident) -> None:
    want = _encoder_truth(*sim_log)
    v, w = ident.encoder["v"], ident.encoder["omega"]
    assert v.scale == pytest.approx(want["v_scale"], abs=5e-4)
    assert w.scale == pytest.approx(want["omega_scale"], abs=3e-3)
    assert w.coupling == pytest.approx(want["coupling"], rel=0.05)
    assert abs(v.offset) < 1e-4 and abs(w.offset) < 1e-3


def test_encoder_std_is_the_simulators_within_stated_bounds(sim_log, ident) -> None:
    """The chosen std model against the std the simulator's [sensors.encoder] figures
    imply: (16) fits better than a constant (AIC); its RMS over the script's segments
    within 10 % of the simulator's, each segment within a factor 1.8 (the form (16)
    weighs omega like v, the simulator's noise grows with the wheel speeds)."""
    _, cfg = sim_log
    segs = [s for s in cfg.run.script if s.v_mps != 0.0]
    v = np.array([s.v_mps for s in segs])
    w = np.array([s.omega_radps for s in segs])
    motion = (np.abs(v) + np.abs(w)) / cfg.sensors.encoder.rate_hz
    for fit, truth in zip(
        (ident.encoder["v"], ident.encoder["omega"]), _encoder_std_truth(cfg, v, w)
    ):
        assert fit.chosen.name == "model16" and fit.model16.aic < fit.constant.aic
        got = fit.chosen.std(motion)
        assert math.sqrt(np.mean(got**2)) == pytest.approx(math.sqrt(np.mean(truth**2)), rel=0.1)
        assert np.all(got / truth > 1 / 1.8) and np.all(got / truth < 1.8), fit.name
        assert fit.white.tau_int == pytest.approx(1.0, abs=0.05)  # white in the simulator


def test_lateral_velocity_is_zero_for_the_simulated_unicycle(ident) -> None:
    assert abs(ident.lateral_mean_mps) < 1e-4 and ident.lateral.std < 1e-4


def test_gyro_figures_are_the_simulators(sim_log, ident) -> None:
    """Bounds (seeds 0-5 in docs/results/identify.md): N 3 %, K 40 % (one 30 min record
    of a random walk), scale 3 of its standard errors, initial bias 2e-3 rad/s, mean
    bias 5e-4 rad/s of the truth's own bias column."""
    run_dir, cfg = sim_log
    g, gyro = ident.gyro, cfg.sensors.gyro
    assert g.source == "truth" and g.bias_terms_identified
    assert g.noise.white_density == pytest.approx(gyro.noise_density_radps_sqrthz, rel=0.03)
    assert g.noise.rate_random_walk == pytest.approx(gyro.bias_rw_density_radps_sqrts, rel=0.4)
    assert g.scale == pytest.approx(1.0 + GYRO_SCALE_ERROR, abs=3 * g.scale_se)
    assert g.scale_se < 2e-3
    assert g.bias_initial_radps == pytest.approx(gyro.bias_initial_radps, abs=2e-3)
    true_bias = read_npz(run_dir / "groundtruth.npz")["gyro_bias_radps"]
    assert g.bias_mean_radps == pytest.approx(float(np.mean(true_bias)), abs=5e-4)


def test_noise_file_holds_the_identified_figures(ident) -> None:
    """Only [estimator.noise.encoder|gyro] tables, white-equivalent figures
    (tau_int = 1 here: the simulator's noise is white)."""
    table = tomllib.loads(overlay_text(ident))
    assert list(table) == ["estimator"] and list(table["estimator"]) == ["noise"]
    noise = table["estimator"]["noise"]
    assert set(noise) == {"encoder", "gyro"}
    for section, values in overlay_values(ident).items():
        assert noise[section] == pytest.approx(values, rel=1e-5)
    enc, gyro = noise["encoder"], noise["gyro"]
    assert enc["delta_v"] == pytest.approx(ident.encoder["v"].chosen.delta, rel=1e-3)
    assert enc["omega_std_floor_radps"] == pytest.approx(
        ident.encoder["omega"].chosen.floor, rel=1e-3
    )
    assert gyro["noise_density_radps_sqrthz"] == pytest.approx(
        ident.gyro.noise.white_density, rel=1e-5
    )
    assert gyro["rate_hz"] == pytest.approx(100.0, rel=1e-6)
    assert gyro["bias_rw_density_radps_sqrts"] == pytest.approx(
        ident.gyro.noise.rate_random_walk, rel=1e-5
    )


def test_noise_file_is_read_by_the_sensor_model(ident, tmp_path) -> None:
    """The file loads as [estimator.noise] noise_from = "file" reads it, and as a run's
    --overlay (graphnav/config/noise.py's keys)."""
    load = getattr(config, "load_noise_file", None)
    if load is None:
        pytest.skip("needs [estimator.noise] (graphnav/config/noise.py)")
    path = tmp_path / "noise.toml"
    path.write_text(overlay_text(ident))
    values = overlay_values(ident)
    noise = load(path)
    for section in ("encoder", "gyro"):
        for key, value in values[section].items():
            assert getattr(getattr(noise, section), key) == pytest.approx(value, rel=1e-5)
    cfg = config.override_many(config.load("default"), [
        ("estimator.noise.noise_from", "file"), ("estimator.noise.file", str(path))])  # fmt: skip
    assert cfg.estimator.noise.file == str(path)


def test_cli_writes_overlay_report_and_figure(sim_log, tmp_path, capsys) -> None:
    out = tmp_path / "noise.toml"
    assert main(["identify", str(sim_log[0]), "--out", str(out)]) == 0
    assert out.is_file() and out.with_suffix(".png").stat().st_size > 10_000
    report = out.with_suffix(".md").read_text()
    assert "## Gyro" in report and "model16" in report and "noise.png" in report
    assert "wrote" in capsys.readouterr().out


# ----------------------------------------------------------------------------- GPS truth


def _gps_log(sim_dir: Path, out: Path, std_m: float = 0.3) -> Path:
    """The simulated log with its groundtruth replaced by 1 Hz GPS fixes in an ENU frame
    (rotated 0.7 rad, shifted), noise ``std_m`` per axis, and one fix without a fix."""
    shutil.copytree(sim_dir, out)
    gt = read_npz(out / "groundtruth.npz")
    for name in ("groundtruth.npz", "groundtruth.tum"):
        (out / name).unlink()
    rng = np.random.default_rng(1)
    t, x, y = gt["t_s"][::100], gt["x_m"][::100], gt["y_m"][::100]
    c, s = math.cos(0.7), math.sin(0.7)
    status = np.zeros(t.size, dtype=np.int64)
    status[5] = -1
    write_npz(out / "gps.npz", {
        "t_s": t, "x_m": 5 + c * x - s * y + rng.normal(0, std_m, t.size),
        "y_m": -3 + s * x + c * y + rng.normal(0, std_m, t.size), "status": status,
        "var_x_m2": np.full(t.size, std_m**2), "var_y_m2": np.full(t.size, std_m**2)})  # fmt: skip
    return out


def test_gps_truth_gives_the_speed_scale_and_the_gyro_at_standstill(sim_log, tmp_path) -> None:
    run_dir, cfg = sim_log
    got = identify(_gps_log(run_dir, tmp_path / "gps"))
    assert got.truth == "gps" and got.encoder == {} and got.lateral is None
    s = got.gps_scale
    assert abs(s.scale - _encoder_truth(run_dir, cfg)["v_scale"]) < max(3 * s.scale_se, 0.01)
    assert s.scale_se < 0.02
    g = got.gyro
    assert g.source == "standstill" and math.isnan(g.scale)
    assert g.noise.white_density == pytest.approx(
        cfg.sensors.gyro.noise_density_radps_sqrthz, rel=0.05
    )
    table = tomllib.loads(overlay_text(got))
    # position-only truth: of the encoder, only its speed scale (true / reported)
    assert table["estimator"]["noise"]["encoder"] == {"v_scale": pytest.approx(s.scale, rel=1e-5)}
    # 9 s stretches cannot show the random walk: no K in the overlay, a note says why
    assert "bias_rw_density_radps_sqrts" not in table["estimator"]["noise"]["gyro"]
    assert any("record too short" in n for n in g.notes)


# ----------------------------------------------------------------------------- bad input


def test_a_log_without_truth_is_one_line_naming_the_folder(sim_log, tmp_path, capsys) -> None:
    bare = tmp_path / "bare"
    shutil.copytree(sim_log[0], bare)
    for name in ("groundtruth.npz", "groundtruth.tum"):
        (bare / name).unlink()
    assert main(["identify", str(bare), "--out", str(tmp_path / "n.toml")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and str(bare) in err and "no ground truth" in err
    assert not (tmp_path / "n.toml").exists()
    assert main(["identify", str(tmp_path / "nowhere"), "--out", str(tmp_path / "n.toml")]) == 2
    assert "no such run folder" in capsys.readouterr().err


def test_identify_reads_no_estimator_or_simulator_truth_parameter() -> None:
    """identify uses only the log's streams: no module of it reads [sensors.*]."""
    import graphnav.evaluation.identify as mod
    import graphnav.evaluation.identify_fits as fits

    for m in (mod, fits):
        src = Path(m.__file__).read_text()
        assert "cfg.sensors" not in src and "graphnav.sim" not in src


def test_truth_without_a_yaw_rate_column_uses_the_heading(sim_log, tmp_path) -> None:
    """Motion-capture truth has poses only (v, omega NaN): the gyro's true rate is the
    heading change about each stamp, and the figures stay the simulator's."""
    run_dir, cfg = sim_log
    mocap = tmp_path / "mocap"
    shutil.copytree(run_dir, mocap)
    gt = read_npz(mocap / "groundtruth.npz")
    for col in ("v_mps", "omega_radps", "gyro_bias_radps"):
        gt[col] = np.full(gt["t_s"].size, np.nan)
    write_npz(mocap / "groundtruth.npz", gt)
    g = identify(mocap).gyro
    assert g.noise.white_density == pytest.approx(
        cfg.sensors.gyro.noise_density_radps_sqrthz, rel=0.03
    )
    assert g.scale == pytest.approx(1.0 + GYRO_SCALE_ERROR, abs=3 * g.scale_se)


TEST1_BAG = Path(__file__).resolve().parents[1] / "data" / "bags" / "robot_localization_test1.bag"


def test_a_real_log_with_gps_truth_gives_figures(tmp_path) -> None:
    """robot_localization's test1.bag (Husky, /fix as the gps stream): the speed scale
    from GPS chords and the gyro at standstill (docs/results/identify.md)."""
    map_file = TEST1_BAG.with_name("robot_localization_test1.map.toml")
    if not TEST1_BAG.is_file() or not map_file.is_file():
        pytest.skip("needs tests/data/bags/robot_localization_test1.bag and its map file")
    from graphnav.io.importer import import_log

    import_log(TEST1_BAG, tmp_path / "t1", map_file)
    got = identify(tmp_path / "t1")
    assert got.truth == "gps" and got.encoder == {}
    assert 0.9 < got.gps_scale.scale < 1.05 and got.gps_scale.scale_se < 0.05
    assert 1e-5 < got.gyro.noise.white_density < 1e-2
    values = overlay_values(got)
    assert set(values["gyro"]) == {"noise_density_radps_sqrthz", "rate_hz"}
    assert values["gyro"]["rate_hz"] == pytest.approx(30.0, rel=0.01)
