"""The EKF's filter steps and the stateful wrapper: pure vs class, sample checks,
reduced mode, and consistency (NEES) on a linear-Gaussian toy problem."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from ekf_figures import NOISE, OPTIONS, options
from ekf_testgen import generate
from scipy.stats import chi2

import graphnav.config as gconfig
from ekf_reference.ekf import Ekf
from ekf_reference.filter import nees, predict, update, update_rows
from ekf_reference.model import (
    TH,
    Row,
    encoder_rows,
    gyro_rows,
    motion_model,
    process_noise,
    rows_to_dense,
    vision_pose_rows,
    vision_velocity_rows,
)
from ekf_reference.params import EkfNoise, EkfOptions
from graphnav.core.measurements import (
    EncoderSample,
    Estimator,
    EstimatorMode,
    GyroSample,
    SampleError,
    VisionSample,
)


def _vision(t: float, **kw) -> VisionSample:
    base = dict(
        t_s=t, anchor_id=0, anchor_t_s=0.0, chain_event=False, rel_x_over_d=0.0,
        rel_y_over_d=0.0, rel_theta_rad=0.0, world_x_over_d=0.0, world_y_over_d=0.0,
        world_theta_rad=0.0, omega_radps=0.0, v_over_d_per_s=0.0, vy_over_d_per_s=0.0,
        pose_valid=True, velocity_valid=True,
    )  # fmt: skip
    base.update(kw)
    return VisionSample(**base)


def _random_spd(rng: np.random.Generator, n: int) -> np.ndarray:
    A = rng.standard_normal((n, n))
    return A @ A.T + n * np.eye(n)


def test_update_rows_equals_dense_update() -> None:
    rng = np.random.default_rng(3)
    for _ in range(20):
        x = rng.standard_normal(7)
        x[6] = 2.0 + rng.random()
        P = _random_spd(rng, 7) * 0.01
        rows = (
            gyro_rows(x, 0.3, NOISE)
            + vision_velocity_rows(x, 0.1, 0.05, x[6], NOISE, coupled=True)
            + vision_pose_rows(x, x[TH] + 0.05, 0.3, 0.4, x[6], NOISE, coupled=True)
            + [Row("depth", 2.5, x[6], ((6, 1.0),), 0.04)]
        )
        z, hx, H, R = rows_to_dense(rows, 7)
        xs, Ps = update_rows(x, P, rows)
        xd, Pd = update(x, P, z, H, R, hx=hx, angle_rows=(3,))
        np.testing.assert_allclose(xs, xd, atol=1e-10)
        np.testing.assert_allclose(Ps, Pd, atol=1e-10)


def test_angle_residual_is_wrapped() -> None:
    x = np.zeros(6)
    x[TH] = math.pi - 0.01
    P = np.eye(6) * 0.01
    rows = [Row("theta_d", -math.pi + 0.01, x[TH], ((TH, 1.0),), 0.01, True)]
    xs, _ = update_rows(x, P, rows)
    # residual +0.02 across the wrap, half of it applied: theta stays near pi.
    assert abs(math.remainder(xs[TH] - math.pi, 2 * math.pi)) < 0.011


def _pure_replay(samples: list, noise: EkfNoise, opt: EkfOptions):
    """The filter written with the pure dense functions only (known d*)."""
    x = np.zeros(6)
    P = np.diag(
        np.square(
            [opt.initial_theta_std_rad, opt.initial_bias_std_radps, opt.initial_velocity_std,
             opt.initial_pose_std_m, opt.initial_pose_std_m, opt.initial_velocity_std]
        )
    )  # fmt: skip
    t = 0.0
    for s in samples:
        x, P = predict(x, P, s.t_s - t, noise.q_omega, noise.q_v, noise.q_bias)
        t = s.t_s
        if isinstance(s, GyroSample):
            rows = gyro_rows(x, s.omega_radps, noise)
        elif isinstance(s, EncoderSample):
            rows = encoder_rows(x, s.omega_radps, s.v_mps, s.dt_s, noise)
        else:
            rows = []
            if s.velocity_valid:
                rows += vision_velocity_rows(
                    x, s.omega_radps, s.v_over_d_per_s, opt.d_star_m, noise
                )
            if s.pose_valid:
                rows += vision_pose_rows(
                    x, s.world_theta_rad, s.world_x_over_d, s.world_y_over_d, opt.d_star_m, noise
                )
        z, hx, H, R = rows_to_dense(rows, 6)
        angle = tuple(i for i, r in enumerate(rows) if r.angle)
        x, P = update(x, P, z, H, R, hx=hx, angle_rows=angle)
        yield x, P


def test_class_agrees_with_pure_form() -> None:
    cfg = gconfig.from_dict({"vision": {"mode": "ideal"}})
    samples, _ = generate(cfg, seed=5, script=[(2.0, 0.2, 0.3), (2.0, 0.1, -0.4)])
    samples = samples[:300] + [
        dataclasses.replace(s, pose_valid=False) if isinstance(s, VisionSample) else s
        for s in samples[300:500]
    ]
    opt = options(history="all")
    ekf = Ekf(NOISE, opt)
    for s, (x, P) in zip(samples, _pure_replay(samples, NOISE, opt), strict=True):
        ekf.feed(s)
        np.testing.assert_allclose(ekf.x, x, atol=1e-9)
        np.testing.assert_allclose(ekf.P, P, atol=1e-9)
    assert len(ekf.smoothed()) == len(samples)
    assert isinstance(ekf, Estimator)


def test_estimate_extrapolates_without_changing_state() -> None:
    ekf = Ekf(NOISE, OPTIONS)
    ekf.feed(EncoderSample(0.02, 0, 0, 0.02, 0.3, 0.5))
    x0, P0 = ekf.x, ekf.P
    est = ekf.estimate(0.5)
    x_pred, P_pred = predict(x0, P0, 0.48, NOISE.q_omega, NOISE.q_v, NOISE.q_bias)
    assert (est.x_m, est.y_m, est.theta_rad) == pytest.approx((x_pred[3], x_pred[4], x_pred[0]))
    np.testing.assert_allclose(est.P_pose, P_pred[np.ix_([3, 4, 0], [3, 4, 0])])
    np.testing.assert_array_equal(ekf.x, x0)
    np.testing.assert_array_equal(ekf.P, P0)
    assert ekf.estimate().t_s == 0.02
    with pytest.raises(SampleError, match="before the last sample"):
        ekf.estimate(0.01)


@pytest.mark.parametrize(
    ("sample", "stream"),
    [
        (GyroSample(0.1, float("nan")), "gyro"),
        (EncoderSample(0.1, 0, 0, 0.02, float("inf"), 0.0), "encoder"),
        (EncoderSample(0.1, 0, 0, 0.0, 0.1, 0.0), "encoder"),
        (_vision(0.1, world_x_over_d=float("nan")), "vision"),
        (_vision(0.1, v_over_d_per_s=float("nan")), "vision"),
        (GyroSample(float("nan"), 0.0), "gyro"),
    ],
)
def test_bad_sample_rejected_state_unchanged(sample, stream: str) -> None:
    ekf = Ekf(NOISE, options(history="all"))
    ekf.feed(GyroSample(0.05, 0.01))
    x0, P0, n0 = ekf.x, ekf.P, len(ekf.smoothed())
    with pytest.raises(SampleError, match=stream):
        ekf.feed(sample)
    np.testing.assert_array_equal(ekf.x, x0)
    np.testing.assert_array_equal(ekf.P, P0)
    assert ekf.t_s == 0.05 and len(ekf.smoothed()) == n0


def test_out_of_order_rejected_equal_time_accepted() -> None:
    ekf = Ekf(NOISE, OPTIONS)
    ekf.feed(GyroSample(0.10, 0.01))
    ekf.feed(EncoderSample(0.10, 0, 0, 0.02, 0.0, 0.0))  # equal time: dt = 0, fine
    x0 = ekf.x
    with pytest.raises(SampleError, match=r"encoder sample at t=0\.090000 s is older"):
        ekf.feed(EncoderSample(0.09, 0, 0, 0.02, 0.0, 0.0))
    with pytest.raises(SampleError, match="unknown sample type"):
        ekf.feed(object())  # type: ignore[arg-type]
    np.testing.assert_array_equal(ekf.x, x0)


def test_invalid_vision_fields_may_be_nan_and_modes() -> None:
    nan = float("nan")
    ekf = Ekf(NOISE, OPTIONS)
    assert ekf.estimate().mode is EstimatorMode.REDUCED  # no vision pose yet
    ekf.feed(_vision(0.033))
    assert ekf.estimate().mode is EstimatorMode.FULL
    # velocity invalid only: pose rows used, still FULL.
    ekf.feed(_vision(0.066, velocity_valid=False, omega_radps=nan, v_over_d_per_s=nan))
    assert ekf.estimate().mode is EstimatorMode.FULL
    # pose invalid: REDUCED, but the continuous-homography rows are used.
    x0, P0 = ekf.x, ekf.P
    ekf.feed(_vision(0.1, pose_valid=False, world_x_over_d=nan, world_theta_rad=nan,
                     omega_radps=0.3, v_over_d_per_s=0.1))  # fmt: skip
    assert ekf.estimate().mode is EstimatorMode.REDUCED
    assert ekf.x[2] > x0[2] + 0.01 and ekf.x[5] > x0[5] + 0.01
    # both invalid: pure prediction; the covariance only grows.
    x0, P0 = ekf.x, ekf.P
    ekf.feed(_vision(0.133, pose_valid=False, velocity_valid=False, world_x_over_d=nan,
                     omega_radps=nan, v_over_d_per_s=nan))  # fmt: skip
    x_pred, P_pred = predict(x0, P0, 0.033, NOISE.q_omega, NOISE.q_v, NOISE.q_bias)
    np.testing.assert_allclose(ekf.x, x_pred, atol=1e-12)
    np.testing.assert_allclose(ekf.P, P_pred, atol=1e-12)
    ekf.feed(_vision(0.166))
    assert ekf.estimate().mode is EstimatorMode.FULL


def test_history_vision_only() -> None:
    ekf = Ekf(NOISE, OPTIONS)
    ekf.feed(GyroSample(0.01, 0.0))
    ekf.feed(_vision(0.033))
    ekf.feed(GyroSample(0.04, 0.0))
    assert [e.t_s for e in ekf.smoothed()] == [0.033]
    ekf = Ekf(NOISE, options(history="none"))
    ekf.feed(_vision(0.033))
    assert ekf.smoothed() == []


def _toy_run(rng: np.random.Generator, noise: EkfNoise, opt: EkfOptions, n_steps: int):
    """Straight line, data generated by the filter's own model and noise (erratum 6 Q)."""
    d = opt.d_star_m
    P0 = np.diag(np.square([opt.initial_theta_std_rad, opt.initial_bias_std_radps,
                            opt.initial_velocity_std, opt.initial_pose_std_m,
                            opt.initial_pose_std_m, opt.initial_velocity_std]))  # fmt: skip
    x_nom = np.array([0.0, 0.01, 0.0, 0.0, 0.0, 0.2])
    ekf = Ekf(noise, dataclasses.replace(opt, initial_state=tuple(x_nom)))
    x = x_nom + rng.multivariate_normal(np.zeros(6), P0)
    dt = 0.01
    out = []
    for k in range(1, n_steps + 1):
        t = k * dt
        Q = process_noise(x, dt, noise.q_omega, noise.q_v, noise.q_bias)
        x = motion_model(x, dt) + rng.multivariate_normal(np.zeros(6), Q)
        fl = noise.v_std_floor_mps, noise.omega_std_floor_radps
        ekf.feed(GyroSample(t, x[1] + x[2] + noise.gyro_std_radps * rng.standard_normal()))
        if k % 2 == 0:
            ekf.feed(EncoderSample(t, 0, 0, 0.02, x[5] + fl[0] * rng.standard_normal(),
                                   x[2] + fl[1] * rng.standard_normal()))  # fmt: skip
        if k % 3 == 0:
            sxy, n = noise.sigma_xy_d_over_d, rng.standard_normal(5)
            ekf.feed(_vision(
                t, world_theta_rad=x[0] + noise.sigma_theta_d_rad * n[0],
                world_x_over_d=x[3] / d + sxy * n[1], world_y_over_d=x[4] / d + sxy * n[2],
                omega_radps=x[2] + noise.sigma_omega_c_radps * n[3],
                v_over_d_per_s=x[5] / d + noise.sigma_v_c_over_d_per_s * n[4],
            ))  # fmt: skip
        if k % 50 == 0:
            out.append(nees(x, ekf.x, ekf.P))
    return out


def test_nees_consistent_on_linear_gaussian_toy() -> None:
    # Exact models: encoder noise constant (delta = 0, floors only), small process noise.
    noise = dataclasses.replace(NOISE, delta_v=0.0, delta_omega=0.0, q_omega=1e-3, q_v=1e-3,
                                q_bias=1e-7)  # fmt: skip
    opt = options(history="none")
    rng = np.random.default_rng(2024)
    runs = 50
    nees_runs = np.array([_toy_run(rng, noise, opt, 500) for _ in range(runs)])  # (50, 10)
    anees = nees_runs.mean(axis=0)
    lo, hi = (float(v) for v in chi2.ppf([0.025, 0.975], 6 * runs) / runs)
    inside = (anees > lo) & (anees < hi)
    print("ANEES per check time:", np.round(anees, 2), "band", (round(lo, 2), round(hi, 2)))
    assert inside.mean() >= 0.8, (anees, lo, hi)
    assert lo < anees.mean() < hi


def test_depth_measurement_guard_and_value() -> None:
    from ekf_reference.depth import depth_measurement, translation_in_anchor

    assert depth_measurement((0.1, 0.0), (0.0, 0.0), 0.2, 0.005, 2.0, 0.05) is None  # T_d = 0
    assert depth_measurement((0.1, 0.0), (0.04, 0.0), 0.2, 0.005, 2.0, 0.05) is None
    y, var = depth_measurement((0.6, 0.2), (0.3, 0.1), 0.2, 0.005, 2.0, 0.05)
    assert y == pytest.approx(2.0)  # (20): T = d* T_d exactly
    assert var == pytest.approx(0.04 + (2.0 * 0.005) ** 2 / 0.1)
    # T in the anchor frame: anchor at (1, 1) facing +y, robot moved 0.5 m along +y.
    T_m = translation_in_anchor(1.0, 1.5, 1.0, 1.0, math.pi / 2)
    assert T_m == pytest.approx((0.5, 0.0))


def test_anchor_pose_stored_on_chain_and_anchor_change() -> None:
    opt = options(estimate_depth=True, d_star_m=2.0, history="none")
    ekf = Ekf(NOISE, opt)
    ekf.feed(_vision(0.033, anchor_id=0, anchor_t_s=0.033, chain_event=True))
    assert ekf._anchor_id == 0 and ekf._anchor_pose is not None  # noqa: SLF001
    for k in range(2, 6):
        ekf.feed(GyroSample(k * 0.033, 0.0))
    # anchor_id changes without a chain flag, anchor time in the past: buffer lookup.
    ekf.feed(_vision(0.2, anchor_id=3, anchor_t_s=0.099))
    assert ekf._anchor_id == 3  # noqa: SLF001
    assert ekf._anchor_pose == ekf._pose_at(0.099)  # noqa: SLF001


def test_paper_literal_F_runs_and_differs() -> None:
    cfg = gconfig.from_dict({"vision": {"mode": "ideal"}})
    samples, _ = generate(cfg, seed=4, script=[(3.0, 0.3, 0.5)])
    a = Ekf(NOISE, options(paper_literal_F=True))
    b = Ekf(NOISE, OPTIONS)
    for s in samples:
        a.feed(s)
        b.feed(s)
    assert np.all(np.isfinite(a.P)) and np.linalg.eigvalsh(a.P).min() > 0
    assert np.abs(a.P - b.P).max() > 1e-9
