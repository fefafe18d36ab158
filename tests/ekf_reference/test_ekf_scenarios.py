"""The EKF against simulator truth (graphnav.sim.World with ideal vision, or the
self-contained generator when the simulator is absent): position RMS, gyro bias,
depth convergence (7th state, 1-D filter, coupled Jacobian), vision blackout."""

from __future__ import annotations

import math

import numpy as np
import pytest
from ekf_scenario import HAVE_SIM, position_errors, rms, scenario

import graphnav.config as gconfig
from ekf_reference.model import B
from graphnav.core.measurements import EstimatorMode, VisionSample
from graphnav.estimators.ekf import build_ekf
from graphnav.estimators.ekf_extensions import GraphnavEkf

MOVING = {"duration_s": 10.0, "script": [{"duration_s": 10.0, "v_mps": 0.15, "omega_radps": 0.05}]}


def _run(cfg, seed, **kw):
    samples, truth = scenario(cfg, seed, **kw)
    ekf = build_ekf(cfg)
    for s in samples:
        ekf.feed(s)
    return ekf, ekf.smoothed(), truth


def test_build_ekf_reads_shared_figures() -> None:
    cfg = gconfig.from_dict(
        {
            "world": {"d_star_m": 3.0},
            "sensors": {"gyro": {"rate_hz": 200.0, "noise_density_radps_sqrthz": 0.01}},
            "vision": {"sigma_xy_d_over_d": 0.007},
            "estimator": {"ekf": {"paper_literal_F": True}},
        }
    )
    ekf = build_ekf(cfg)
    assert isinstance(ekf, GraphnavEkf)
    assert ekf.noise.gyro_std_radps == pytest.approx(0.01 * math.sqrt(200.0))
    assert ekf.noise.q_bias == pytest.approx(cfg.sensors.gyro.bias_rw_density_radps_sqrts**2)
    assert ekf.noise.sigma_xy_d_over_d == 0.007 and ekf.options.paper_literal_F
    assert ekf.d_star_m == 3.0 and ekf.x.shape == (6,)
    cfg = gconfig.override(cfg, "estimator.depth.estimate", True)
    ekf = build_ekf(cfg)
    assert ekf.x.shape == (7,) and ekf.d_star_m == cfg.estimator.depth.initial_m


def test_position_rms_on_60s_scripted_run() -> None:
    cfg = gconfig.from_dict({"vision": {"mode": "ideal"}})
    _, hist, truth = _run(cfg, seed=0)
    t, err = position_errors(hist, truth)
    print(f"60 s scripted run, seed 0: L2 position RMS = {100 * rms(err):.2f} cm")
    assert t[-1] > 59.0 and np.all(np.isfinite(err))
    assert rms(err) < 0.05
    assert all(e.mode is EstimatorMode.FULL for e in hist[1:])


def test_gyro_bias_after_30s() -> None:
    """Default gyro (0.5 deg/s + random walk). Only the gyro sees the bias, so its white
    noise averaged over 30 s (0.035 rad/s / sqrt(3000) = 6.4e-4 rad/s = 7 % of the bias,
    more with the random walk; the filter's own std is ~9e-4) bounds the accuracy: the
    10 % check sits at ~1 sigma. We assert consistency (< 3 sigma) on every seed and
    10 % on the median; with a 4x quieter gyro, 10 % on every seed."""
    cfg = gconfig.from_dict({"vision": {"mode": "ideal"}, "run": {"duration_s": 30.0}})
    rel, z = [], []
    for seed in range(6):
        ekf, hist, truth = _run(cfg, seed)
        b_true = float(truth.interp("bias_radps", hist[-1].t_s))
        rel.append(abs(hist[-1].gyro_bias_radps / b_true - 1.0))
        z.append(abs(hist[-1].gyro_bias_radps - b_true) / math.sqrt(ekf.P[B, B]))
    print("bias rel. error at 30 s per seed:", np.round(rel, 3), "z:", np.round(z, 2))
    assert max(z) < 3.0
    assert np.median(rel) < 0.10
    cfg = gconfig.override(cfg, "sensors.gyro.noise_density_radps_sqrthz", 0.000875)
    rel = []
    for seed in range(4):
        _, hist, truth = _run(cfg, seed)
        rel.append(abs(hist[-1].gyro_bias_radps / truth.interp("bias_radps", hist[-1].t_s) - 1))
    print("bias rel. error at 30 s, gyro noise / 4:", np.round(rel, 3))
    assert max(rel) < 0.10


def _depth_run(d_true: float, factor: float, seed: int, **ekf):
    cfg = gconfig.from_dict(
        {
            "world": {"d_star_m": d_true},
            "vision": {"mode": "ideal"},
            "run": MOVING,
            "estimator": {"depth": {"estimate": True, "initial_m": factor * d_true},
                          "ekf": ekf},
        }
    )  # fmt: skip
    _, hist, _ = _run(cfg, seed)
    t = np.array([e.t_s for e in hist])
    d = np.array([e.d_star_m for e in hist])
    bad = np.abs(d / d_true - 1.0) > 0.05
    if not bad.any():
        t_conv = float(t[0])
    elif bad[-1]:
        t_conv = math.inf  # never (stays) within 5 %
    else:
        t_conv = float(t[np.nonzero(bad)[0][-1] + 1])
    return t, d, t_conv


@pytest.mark.parametrize("d_true", [2.22, 4.34])
@pytest.mark.parametrize("factor", [0.5, 1.5])
def test_depth_7th_state_converges_within_4s(d_true: float, factor: float) -> None:
    t, d, t_conv = _depth_run(d_true, factor, seed=1)
    print(f"d*={d_true} from {factor * d_true:.2f}: within 5 % from t = {t_conv:.2f} s, "
          f"d(4 s) = {d[t.searchsorted(4.0)]:.3f}, d(10 s) = {d[-1]:.3f}")  # fmt: skip
    assert t_conv < 4.0
    assert np.all(np.isfinite(d))


def test_depth_filter_equals_7th_state_and_coupled_converges() -> None:
    """Paper: the depth state is independent of the others, so the separate 1-D KF
    gives the same depth as the 7th state. Coupled Jacobian: converges too."""
    t, d7, _ = _depth_run(2.22, 0.5, seed=2, depth_coupled_jacobian=False)
    _, d1, _ = _depth_run(2.22, 0.5, seed=2, depth_filter=True, depth_coupled_jacobian=False)
    np.testing.assert_allclose(d1, d7, rtol=1e-9)
    _, dc, t_conv = _depth_run(2.22, 0.5, seed=2, depth_coupled_jacobian=True)
    assert t_conv < 4.0 and abs(dc[-1] / 2.22 - 1.0) < 0.02


def test_vision_blackout_and_recovery() -> None:
    """10 s blackout with a 3 % encoder scale error: the error rises, the mode is
    REDUCED exactly while vision is invalid, and 2 s after vision returns the error is
    back at the level of the same run without blackout (the chained vision pose is the
    reference both runs converge to), no NaN."""
    cfg = gconfig.from_dict({"vision": {"mode": "ideal"}, "run": {"duration_s": 40.0}})
    _, h_ref, truth = _run(cfg, 1, odometry_scale=1.03)
    _, h_bo, _ = _run(cfg, 1, blackout_s=(20.0, 30.0), odometry_scale=1.03)
    t, e_ref = position_errors(h_ref, truth)
    _, e_bo = position_errors(h_bo, truth)
    assert np.all(np.isfinite(e_bo))
    pre = (t >= 15.0) & (t < 20.0)
    during = (t >= 20.0) & (t < 30.0)
    after = t >= 32.0
    print(f"blackout: pre RMS {100 * rms(e_bo[pre]):.2f} cm, max during "
          f"{100 * e_bo[during].max():.2f} cm, after 32 s max |diff to no-blackout| "
          f"{1000 * np.abs(e_bo - e_ref)[after].max():.2f} mm")  # fmt: skip
    assert e_bo[during].max() > 2.0 * rms(e_bo[pre])
    assert np.abs(e_bo - e_ref)[after].max() < 0.003
    modes = np.array([e.mode is EstimatorMode.REDUCED for e in h_bo])
    assert np.all(modes[during]) and not np.any(modes[(t > 30.05) | ((t > 0.1) & (t < 20.0))])
    sd = np.array([math.sqrt(e.P_pose[0, 0] + e.P_pose[1, 1]) for e in h_bo])
    assert sd[during][-1] > 3.0 * sd[pre].max()


@pytest.mark.skipif(not HAVE_SIM, reason="graphnav.sim not available")
def test_textureless_patch_in_simulator() -> None:
    """The simulator's own outage: a textureless ceiling patch over the first straight
    (robot inside for t ~ 8-12 s), 3 % encoder scale error. REDUCED while inside, FULL
    after reacquisition (a new anchor opens), no NaN; the error rises while inside and,
    2 s after reacquisition, the filter is back on the vision pose: its distance to the
    vision world pose is at the pre-outage level. (Truth error after the outage is not
    comparable with before: the simulator's reacquired anchor keeps the chain's rigid
    error, whose rotation part grows with distance.)"""
    cfg = gconfig.from_dict(
        {
            "vision": {"mode": "ideal"},
            "run": {"duration_s": 20.0},
            "world": {"textureless_patches": [
                {"x_min_m": 0.9, "y_min_m": -0.5, "x_max_m": 1.5, "y_max_m": 0.5}
            ]},
        }
    )  # fmt: skip
    samples, truth = scenario(cfg, 3, odometry_scale=1.03)
    ekf = build_ekf(cfg)
    for s in samples:
        ekf.feed(s)
    hist = ekf.smoothed()  # one estimate per vision sample, same order
    vision = [s for s in samples if isinstance(s, VisionSample)]
    assert len(vision) == len(hist)
    t, e = position_errors(hist, truth)
    reduced = np.array([h.mode is EstimatorMode.REDUCED for h in hist]) & (t > 1.0)
    t0, t1 = t[reduced].min(), t[reduced].max()
    assert reduced.sum() > 60 and t0 > 7.0 and t1 < 13.0
    assert np.all(np.isfinite(e))
    assert not reduced[t > t1 + 0.05].any()
    d = cfg.world.d_star_m
    to_vision = np.array(
        [
            math.hypot(h.x_m - v.world_x_over_d * d, h.y_m - v.world_y_over_d * d)
            if v.pose_valid
            else np.nan
            for h, v in zip(hist, vision, strict=True)
        ]
    )
    pre = (t >= t0 - 4.0) & (t < t0)
    after = t >= t1 + 2.0
    print(
        f"patch: outage {t0:.2f}-{t1:.2f} s; truth error pre RMS {100 * rms(e[pre]):.2f} cm, "
        f"max inside {100 * e[reduced].max():.2f} cm; filter-to-vision RMS pre "
        f"{1000 * rms(to_vision[pre]):.1f} mm, from t1 + 2 s {1000 * rms(to_vision[after]):.1f} mm"
    )
    assert e[reduced].max() > 2.0 * rms(e[pre])
    assert rms(to_vision[after]) < 1.5 * rms(to_vision[pre]) + 0.002
