"""The smoother without vision: well conditioned at any length (QR), the window reset
only as a last resort and with an honest covariance, and gaps in both back-ends
(docs/design/smoother_conditioning.md)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from graphnav import config as config_mod
from graphnav.core.measurements import EncoderSample, GyroSample
from graphnav.estimators.registry import build_estimator
from graphnav.estimators.smoother import Smoother, reseed
from graphnav.estimators.smoother.keys import bias_key, pose_key, velocity_key
from graphnav.sim.calibration import calibrated_copy

from .scenario import make_cfg


def feed_no_vision(sm, t_end_s: float, seed: int, v_mps: float = 0.75, t0_s: float = 0.0):
    """A straight drive without vision as a Husky logs it (test1.bag): encoder 10 Hz,
    gyro 30 Hz, at ``v_mps``, with white noise on every reading, from ``t0_s``."""
    rng = np.random.default_rng(seed)
    events = [(t0_s + i / 10 + 3e-4, "e") for i in range(1, int(t_end_s * 10) + 1)]
    events += [(t0_s + i / 30 + 1e-4, "g") for i in range(1, int(t_end_s * 30) + 1)]
    for t, kind in sorted(events):
        if kind == "e":
            w = 1e-3 * rng.standard_normal()
            sm.feed(EncoderSample(t, 0, 0, 0.1, v_mps + 0.01 * rng.standard_normal(), w))
        else:
            sm.feed(GyroSample(t, 5e-3 * rng.standard_normal()))


def _on_the_drive(sm, v_mps: float) -> None:
    est = sm.estimate()
    assert abs(est.x_m - v_mps * est.t_s) < 0.05 * v_mps * est.t_s, est.x_m
    assert abs(est.v_mps - v_mps) < 0.05
    assert np.all(np.isfinite(est.P_pose)) and np.linalg.eigvalsh(est.P_pose).min() > 0.0
    traj = sm.smoothed()
    assert len(traj) == len(sm._kf_t)
    assert all(math.isfinite(s.x_m) and math.isfinite(s.theta_rad) for s in traj)


@pytest.mark.parametrize("seed", range(10))
def test_a_drive_without_vision_never_resets(seed):
    """60 s each (Cholesky fails after ~30 s, the next test): 0 resets."""
    sm = Smoother(make_cfg())
    feed_no_vision(sm, 60.0, seed)
    assert sm.resets == 0 and sm.gap_restarts == 0
    _on_the_drive(sm, 0.75)


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(10))
def test_ten_minutes_without_vision_never_reset(seed):
    sm = Smoother(make_cfg())
    feed_no_vision(sm, 600.0, seed)
    assert sm.resets == 0
    _on_the_drive(sm, 0.75)


def test_cholesky_meets_the_indeterminate_system_and_resets_the_window():
    """A real-bag failure in miniature (Husky test1.bag: encoder 10 Hz, gyro 30 Hz, no
    vision, ~1 m/s straight): with Cholesky, GTSAM 4.3 throws
    IndeterminateSystemException after ~32 s (the window's pose marginal grows without
    vision while the twist stays tightly constrained); the window is reset from its
    marginals (and factorised by QR from then on) and the smoother carries on. The bias
    random walk is the one the smoother read before it took the gyro's figure (25x the
    default gyro's), with which the failure comes within these 36 s."""
    noise = {"gyro": {"bias_rw_density_radps_sqrts": 1e-3}}
    sm = Smoother(
        make_cfg(
            {"estimator.smoother": {"factorization": "cholesky"}, "estimator": {"noise": noise}}
        )
    )
    feed_no_vision(sm, 36.0, 0, v_mps=1.0)
    assert sm.resets == 1 and sm.factorization == "qr"  # met (gtsam 4.3) and survived
    est = sm.estimate()
    assert abs(est.x_m - est.t_s) < 0.05 * est.t_s and abs(est.y_m) < 0.05 * est.t_s
    traj = sm.smoothed()
    assert all(math.isfinite(s.x_m) and math.isfinite(s.theta_rad) for s in traj)


def test_sqrt_information_is_the_window_marginal():
    """reseed.sqrt_information's joint marginal of a keyframe's pose, twist and bias
    equals iSAM2's own marginal of each (a Bayes-tree query at its linearisation
    point), block by block."""
    sm = Smoother(make_cfg())
    feed_no_vision(sm, 10.0, 1)
    k = len(sm._kf_t) - 3
    keys = [pose_key(k), velocity_key(k), bias_key(k)]
    fls = sm.fixed_lag_smoother
    R = reseed.sqrt_information(fls.getFactors(), fls.getLinearizationPoint(), keys)
    cov = reseed.covariance_from_sqrt_information(R)
    for key, sl in zip(keys, (slice(0, 3), slice(3, 6), slice(6, 7)), strict=True):
        np.testing.assert_allclose(cov[sl, sl], fls.marginalCovariance(key), rtol=1e-6)


def test_a_reset_keeps_the_covariance_honest(monkeypatch):
    """A forced GTSAM failure: the fresh window is seeded from the old window's joint
    marginal, so the reported covariance stays what it was (grown over 0.2 s),
    not the start-up priors' 1e-4."""
    sm = Smoother(make_cfg())
    feed_no_vision(sm, 20.0, 2)
    before = sm.estimate().P_pose
    real = sm._fls

    class FailOnce:
        def __getattr__(self, name):
            return getattr(real, name)

        def update(self, *args):
            raise RuntimeError("Indeterminate linear system detected (forced)")

    sm._fls = FailOnce()
    for i in range(1, 7):  # 0.2 s more
        sm.feed(GyroSample(20.0 + i / 30 + 1e-4, 0.0))
    after = sm.estimate().P_pose
    assert sm.resets == 1
    ratio = np.diag(after) / np.diag(before)
    assert np.all(ratio > 0.95) and np.all(ratio < 1.5), ratio


def _gap_drive(est, v_mps: float, t0_s: float, n: int) -> None:
    for i in range(n):
        t = t0_s + i / 30
        est.feed(GyroSample(t, 0.0))
        if i % 3 == 0:
            est.feed(EncoderSample(t, 0, 0, 0.1, v_mps, 0.0))


@pytest.mark.parametrize("backend", ["smoother", "ekf"])
def test_a_gap_restarts_from_the_last_estimate_with_the_process_noise(backend):
    """3 s straight at 0.5 m/s, 20 s without any sample, 3 s more. Both back-ends
    restart once, use every sample after the gap and carry the pose across it at
    constant twist; the along-track variance has grown by at least the white-noise-on-
    acceleration bridge q_v gap^3 / 12 (both end velocities known), and the heading is
    lost (std > 1 rad: q_omega = 0.5 rad^2/s^3 over 20 s)."""
    cfg = config_mod.from_dict({})
    est = build_estimator(cfg, backend, calibration=calibrated_copy(cfg))
    v, gap = 0.5, 20.0
    _gap_drive(est, v, 0.0, 90)
    before = est.estimate()
    _gap_drive(est, v, 3.0 + gap, 90)
    after = est.estimate()
    assert est.gap_restarts == 1
    assert after.t_s == pytest.approx(3.0 + gap + 89 / 30)
    assert after.x_m == pytest.approx(v * after.t_s, rel=0.01)
    q_v = cfg.estimator.ekf.q_v
    assert after.P_pose[0, 0] - before.P_pose[0, 0] >= q_v * gap**3 / 12
    assert after.P_pose[2, 2] > 1.0
