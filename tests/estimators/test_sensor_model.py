"""The estimators' sensor model ([estimator.noise], [estimator.fuse]) in both back-ends.

Held: the figures each ``noise_from`` resolves to and the source it names; both
back-ends told the same figures, the smoother's bias random walk the gyro's (as the
EKF's Q); a field that [estimator.fuse] leaves out has provably no effect on either
back-end's estimate (its values replaced by garbage, the estimate is bit for bit the
same, while fusing it changes the estimate); a sample's own variance (noise_from =
"message") acts exactly like the same figure given in the config, NaN falls back and
is counted; the smoother's encoder gate rejects an outlier and counts it.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import gtsam
import numpy as np
import pytest

from graphnav import config as config_mod
from graphnav.config import ConfigError
from graphnav.core.measurements import ControlCommand, EncoderSample, GyroSample, VisionSample
from graphnav.estimators.ekf import build_ekf
from graphnav.estimators.noise import MessageCounts, message_var, resolve_sensor_model
from graphnav.estimators.smoother import build_smoother
from graphnav.sim.calibration import calibrated_copy
from graphnav.sim.runner import command_at
from graphnav.sim.world import World

CFG = config_mod.load("default")


def _cfg(*items: str, base: config_mod.Config = CFG) -> config_mod.Config:
    return config_mod.apply_overrides(base, list(items))


def _drive(cfg: config_mod.Config, duration_s: float, vision: bool) -> list:
    """The scripted drive's encoder, gyro (and ideal vision) samples in feed order."""
    cfg = config_mod.override_many(cfg, [("vision.mode", "ideal"), ("run.duration_s", duration_s)])
    world = World(cfg, render=False)
    out, step = [], 1.0 / 30.0
    for i in range(int(round(duration_s / step))):
        v, w, _ = command_at(cfg.run.script, i * step)
        for s in world.advance((i + 1) * step, ControlCommand(i * step, v, w)):
            if isinstance(s, EncoderSample | GyroSample) or (
                vision and isinstance(s, VisionSample)
            ):
                out.append(s)
    return out


@pytest.fixture(scope="module")
def drive_with_vision() -> list:
    return _drive(CFG, 6.0, vision=True)


@pytest.fixture(scope="module")
def drive_odometry() -> list:
    return _drive(CFG, 5.0, vision=False)


def _garbage(samples: list, field: str, kind: type, seed: int = 1) -> list:
    """``samples`` with ``field`` of every ``kind`` sample replaced by random values."""
    rng = np.random.default_rng(seed)
    out = []
    for s in samples:
        if isinstance(s, kind) and (kind is not VisionSample or s.pose_valid):
            s = dataclasses.replace(s, **{field: float(rng.uniform(-3.0, 3.0))})
        out.append(s)
    return out


def _ekf_state(cfg: config_mod.Config, samples: list) -> tuple[np.ndarray, np.ndarray]:
    ekf = build_ekf(cfg, calibrated_copy(cfg))
    for s in samples:
        ekf.feed(s)
    return ekf.x, ekf.P


def _smoother_state(cfg: config_mod.Config, samples: list) -> np.ndarray:
    sm = build_smoother(cfg, calibrated_copy(cfg))
    for s in samples:
        sm.feed(s)
    e = sm.estimate()
    traj = [(k.x_m, k.y_m, k.theta_rad, k.v_mps, k.omega_radps) for k in sm.smoothed()]
    return np.array([e.x_m, e.y_m, e.theta_rad, e.omega_radps, *np.ravel(traj)])


# ----------------------------------------------------------------------------- resolution


def test_sensors_is_the_default_and_gives_the_simulated_lab_figures() -> None:
    m = resolve_sensor_model(CFG)
    enc, gyro, vis = CFG.sensors.encoder, CFG.sensors.gyro, CFG.vision
    assert (m.encoder.delta_v, m.encoder.omega_std_floor_radps) == (
        enc.delta_v,
        enc.omega_std_floor_radps,
    )
    assert m.gyro.std_radps == gyro.noise_density_radps_sqrthz * math.sqrt(gyro.rate_hz)
    assert m.gyro.bias_rw_q == gyro.bias_rw_density_radps_sqrts**2
    assert m.vision.sigma_theta_d_rad == vis.sigma_theta_d_rad
    assert m.gyro.bias_prior_std_radps is None and not m.per_sample
    assert m.fuses_everything
    src = m.noise_source
    assert src["encoder.delta_v"] == src["gyro.rate_hz"] == src["vision.sigma_xy_d_over_d"]
    assert src["encoder.delta_v"] == "sensors"
    assert "initial_bias_std_radps" in src["gyro.bias_prior_std_radps"]


def test_a_figure_set_in_the_section_wins_and_says_config() -> None:
    m = resolve_sensor_model(_cfg("estimator.noise.encoder.delta_v=0.7"))
    assert m.encoder.delta_v == 0.7 and m.noise_source["encoder.delta_v"] == "config"
    assert m.noise_source["encoder.delta_omega"] == "sensors"


def test_noise_from_config_needs_every_figure() -> None:
    with pytest.raises(ConfigError, match=r"estimator\.noise\.encoder\.delta_v: not set"):
        _cfg('estimator.noise.noise_from="config"')


def _write_noise_file(path: Path) -> Path:
    path.write_text(
        "# graphnav identify (test)\n"
        "[estimator.noise.encoder]\ndelta_v = 0.25\nv_std_floor_mps = 0.02\n"
        "[estimator.noise.gyro]\nbias_rw_density_radps_sqrts = 3e-4\n"
    )
    return path


def test_noise_from_file_reads_the_fragment_then_the_sensors(tmp_path) -> None:
    f = _write_noise_file(tmp_path / "noise.toml")
    cfg = _cfg('estimator.noise.noise_from="file"', f'estimator.noise.file="{f}"',
               "estimator.noise.encoder.v_std_floor_mps=0.05")  # fmt: skip
    m = resolve_sensor_model(cfg)
    assert (m.encoder.delta_v, m.gyro.bias_rw_density_radps_sqrts) == (0.25, 3e-4)
    assert m.noise_source["encoder.delta_v"] == m.noise_source["gyro.bias_rw_density_radps_sqrts"]
    assert m.noise_source["encoder.delta_v"] == "file"
    assert m.encoder.v_std_floor_mps == 0.05  # the config wins over the file
    assert m.noise_source["encoder.v_std_floor_mps"] == "config"
    assert m.noise_source["gyro.noise_density_radps_sqrthz"] == "sensors"
    assert build_smoother(cfg)._q_bias == build_ekf(cfg).noise.q_bias == 3e-4**2


def test_a_bad_noise_file_names_the_file_and_key(tmp_path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("[estimator.noise.gyro]\nrate_hz = -1.0\n")
    cfg = _cfg('estimator.noise.noise_from="file"', f'estimator.noise.file="{bad}"')
    with pytest.raises(
        ConfigError, match=r"bad\.toml: estimator\.noise\.gyro\.rate_hz: must be > 0"
    ):
        resolve_sensor_model(cfg)
    bad.write_text("[estimator.ekf]\nq_v = 1.0\n")
    with pytest.raises(ConfigError, match=r"bad\.toml: unexpected key estimator\.ekf"):
        resolve_sensor_model(cfg)
    missing = _cfg(
        'estimator.noise.noise_from="file"', f'estimator.noise.file="{tmp_path}/no.toml"'
    )
    with pytest.raises(ConfigError, match=r"estimator\.noise\.file: .*no such noise file"):
        resolve_sensor_model(missing)


def test_message_var_floors_and_refuses_what_is_no_variance() -> None:
    assert message_var(1e-3, 1e-9) == 1e-3 and message_var(0.0, 1e-9) == 1e-9
    assert message_var(math.nan, 1e-9) is None and message_var(-1.0, 1e-9) is None
    assert message_var(math.inf, 1e-9) is None
    c = MessageCounts()
    for s in (EncoderSample(0.1, 0, 0, 0.1, 0.1, 0.0, 1e-3, math.nan), GyroSample(0.1, 0.0, -2.0)):
        c.add(s)
    assert c.counts["encoder.v"]["used"] == c.counts["encoder.omega"]["nan"] == 1
    assert c.counts["gyro.omega"]["invalid"] == 1


# ----------------------------------------------------------------------------- both back-ends


def test_both_back_ends_are_told_the_same_figures_and_the_bias_walk_is_the_gyros() -> None:
    ekf, sm = build_ekf(CFG), build_smoother(CFG)
    gyro = CFG.sensors.gyro
    assert sm._q_bias == ekf.noise.q_bias == gyro.bias_rw_density_radps_sqrts**2
    assert sm._enc == (ekf.noise.delta_v, ekf.noise.delta_omega, ekf.noise.v_std_floor_mps,
                       ekf.noise.omega_std_floor_radps)  # fmt: skip
    assert sm._vis.sigma_theta_d_rad == ekf.noise.sigma_theta_d_rad
    # The random-walk factor in the graph carries sqrt(q dt) of the gyro's figure.
    for t in np.arange(1, 40) / 50.0:
        sm.feed(EncoderSample(float(t), 0, 0, 0.02, 0.1, 0.0))
    graph, dt_kf = sm.fixed_lag_smoother.getFactors(), sm._kf_t[2] - sm._kf_t[1]
    sigmas = [graph.at(i).noiseModel().sigmas()[0] for i in range(graph.size())
              if isinstance(graph.at(i), gtsam.BetweenFactorVector)]  # fmt: skip
    assert sigmas and math.isclose(sigmas[1], math.sqrt(ekf.noise.q_bias * dt_kf), rel_tol=1e-9)


def test_a_set_bias_prior_reaches_both_back_ends() -> None:
    cfg = _cfg("estimator.noise.gyro.bias_prior_std_radps=0.05")
    assert build_ekf(cfg).options.initial_bias_std_radps == 0.05
    assert build_smoother(cfg)._bias_prior_std == 0.05
    assert build_ekf(CFG).options.initial_bias_std_radps == CFG.estimator.ekf.initial_bias_std_radps


@pytest.mark.parametrize(
    ("mask", "field", "kind"),
    [
        ('estimator.fuse.encoder=["v"]', "omega_radps", EncoderSample),
        ('estimator.fuse.encoder=["omega"]', "v_mps", EncoderSample),
        ("estimator.fuse.gyro=[]", "omega_radps", GyroSample),
        ('estimator.fuse.vision=["velocity"]', "world_theta_rad", VisionSample),
    ],
)
def test_an_unfused_field_has_no_effect_on_the_ekf(drive_with_vision, mask, field, kind) -> None:
    cfg = _cfg(mask)
    x, P = _ekf_state(cfg, drive_with_vision)
    x2, P2 = _ekf_state(cfg, _garbage(drive_with_vision, field, kind))
    assert np.array_equal(x, x2) and np.array_equal(P, P2)
    x3, _ = _ekf_state(CFG, _garbage(drive_with_vision, field, kind))  # fused: it matters
    assert not np.allclose(x, x3, atol=1e-3)


@pytest.mark.parametrize(
    ("mask", "field", "kind"),
    [
        ('estimator.fuse.encoder=["v"]', "omega_radps", EncoderSample),
        ("estimator.fuse.gyro=[]", "omega_radps", GyroSample),
    ],
)
def test_an_unfused_field_has_no_effect_on_the_smoother(drive_odometry, mask, field, kind) -> None:
    cfg = _cfg(mask)
    a = _smoother_state(cfg, drive_odometry)
    b = _smoother_state(cfg, _garbage(drive_odometry, field, kind))
    assert np.array_equal(a, b)
    c = _smoother_state(CFG, _garbage(drive_odometry, field, kind))
    assert not np.allclose(a, c, atol=1e-3)


def test_an_unfused_vision_pose_has_no_effect_on_the_smoother(drive_with_vision) -> None:
    samples = [s for s in drive_with_vision if s.t_s < 3.0]
    cfg = _cfg('estimator.fuse.vision=["velocity"]')
    a = _smoother_state(cfg, samples)
    b = _smoother_state(cfg, _garbage(samples, "rel_theta_rad", VisionSample))
    assert np.array_equal(a, b)
    assert not np.allclose(
        a, _smoother_state(CFG, _garbage(samples, "rel_theta_rad", VisionSample))
    )


def _with_variances(samples: list, v_var: float, w_var: float, g_var: float) -> list:
    out = []
    for s in samples:
        if isinstance(s, EncoderSample):
            s = dataclasses.replace(s, v_var_m2ps2=v_var, omega_var_rad2ps2=w_var)
        elif isinstance(s, GyroSample):
            s = dataclasses.replace(s, omega_var_rad2ps2=g_var)
        out.append(s)
    return out


def test_message_variances_act_as_the_same_figures_given(drive_odometry) -> None:
    """A sample's own variance equals the (16) model with delta 0 and that std as its
    floor, and a gyro of that std (rate 1 Hz: density = std): both back-ends."""
    sv, sw, sg = 0.03, 0.2, 0.006
    msg = _with_variances(drive_odometry, sv * sv, sw * sw, sg * sg)
    given = _cfg('estimator.noise.noise_from="config"', *[
        f"estimator.noise.{k}" for k in (
            "encoder.delta_v=0.0", "encoder.delta_omega=0.0", f"encoder.v_std_floor_mps={sv}",
            f"encoder.omega_std_floor_radps={sw}", f"gyro.noise_density_radps_sqrthz={sg}",
            "gyro.rate_hz=1.0", "gyro.bias_rw_density_radps_sqrts=0.0002",
            "vision.sigma_theta_d_rad=1e-3", "vision.sigma_xy_d_over_d=1e-3",
            "vision.sigma_omega_c_radps=1e-2", "vision.sigma_v_c_over_d_per_s=1e-2")])  # fmt: skip
    message = _cfg('estimator.noise.noise_from="message"')
    x1, P1 = _ekf_state(message, msg)
    x2, P2 = _ekf_state(given, drive_odometry)
    np.testing.assert_allclose(x1, x2, rtol=0, atol=1e-12)
    np.testing.assert_allclose(P1, P2, rtol=1e-9, atol=1e-15)
    s1, s2 = _smoother_state(message, msg), _smoother_state(given, drive_odometry)
    np.testing.assert_allclose(s1, s2, rtol=0, atol=1e-9)
    assert not np.allclose(x1, _ekf_state(CFG, drive_odometry)[0], atol=1e-6)


def test_a_nan_variance_falls_back_to_the_model_and_is_counted(drive_odometry) -> None:
    message = _cfg('estimator.noise.noise_from="message"')
    x1, P1 = _ekf_state(message, drive_odometry)  # NaN everywhere: the model's figures
    x2, P2 = _ekf_state(CFG, drive_odometry)
    assert np.array_equal(x1, x2) and np.array_equal(P1, P2)
    ekf = build_ekf(message)
    sm = build_smoother(message)
    for s in drive_odometry:
        ekf.feed(s)
        sm.feed(s)
    n_enc = sum(isinstance(s, EncoderSample) for s in drive_odometry)
    for est in (ekf, sm):
        rep = est.extra_metrics()["sensor_model"]
        assert rep["noise_from"] == "message" and rep["noise_source"]["encoder.v"] == "message"
        assert rep["message_variances"]["encoder.v"] == {"used": 0, "nan": n_enc, "invalid": 0}


def test_metrics_say_where_each_figure_came_from() -> None:
    for est in (build_ekf(CFG), build_smoother(CFG)):
        rep = est.extra_metrics()["sensor_model"]
        assert rep["noise_source"]["gyro.bias_rw_density_radps_sqrts"] == "sensors"
        assert rep["figures"]["gyro.rate_hz"] == CFG.sensors.gyro.rate_hz
        assert rep["fuse"] == {"encoder": ["v", "omega"], "gyro": ["omega"],
                               "vision": ["pose", "velocity"]}  # fmt: skip


def test_the_smoother_encoder_gate_rejects_an_outlier_and_counts_it(drive_odometry) -> None:
    """Off by default; on, a +2 m/s outlier in steady driving is one rejection more than
    the clean drive has (the speed step at t = 2 s exceeds the process noise and is
    rejected in both: docs/design/sensor_model.md "Encoder gate")."""
    sm = build_smoother(CFG)
    for s in drive_odometry:
        sm.feed(s)
    assert sm.encoder_gate == {"tested": 0, "rejected": 0}
    assert sm.extra_metrics()["gating"]["encoder"]["threshold_sigma"] is None
    cfg = _cfg("estimator.smoother.encoder_rejection_threshold=5.0")
    i_bad = next(i for i, s in enumerate(drive_odometry) if isinstance(s, EncoderSample)
                 and s.t_s > 4.0)  # fmt: skip
    bad = list(drive_odometry)
    bad[i_bad] = dataclasses.replace(bad[i_bad], v_mps=bad[i_bad].v_mps + 2.0)
    clean, gated = build_smoother(cfg), build_smoother(cfg)
    for s, b in zip(drive_odometry, bad, strict=True):
        clean.feed(s)
        gated.feed(b)
    gate = gated.extra_metrics()["gating"]["encoder"]
    assert gate["threshold_sigma"] == 5.0 and gate["tested"] == clean.encoder_gate["tested"] > 200
    assert gate["rejected"] == clean.encoder_gate["rejected"] + 1
    e, c = gated.estimate(), clean.estimate()
    assert math.hypot(e.x_m - c.x_m, e.y_m - c.y_m) < 1e-3


def test_a_mask_the_smoother_calibration_cannot_use_is_an_error() -> None:
    with pytest.raises(ConfigError, match=r"estimator\.fuse\.encoder: the smoother's wheel_radii"):
        _cfg('estimator.fuse.encoder=["v"]', "estimator.smoother.calibration.wheel_radii=true")
    with pytest.raises(ConfigError, match=r"estimator\.fuse\.gyro: the smoother's gyro_scale"):
        _cfg("estimator.fuse.gyro=[]", "estimator.smoother.calibration.gyro_scale=true")
