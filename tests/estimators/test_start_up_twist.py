"""The EKF's start-up twist ([estimator.ekf] twist_from_first_sample) and the
smoother's bias without a second rate sensor.

Held: :func:`seed_twist` is the Kalman update (15b) in the limit of a diffuse prior on
the seeded state; on a drive that starts in motion with an unbiased gyro and the
encoder's v only, the paper's start at rest (omega = 0 +- initial_velocity_std) puts a
share P_bb / (P_bb + P_ww) of the first gyro rate into the bias for good and the
heading drifts by it, while the seeded filter keeps the bias at its prior mean and the
heading at the integrated rate; off, the filter is the paper's bit for bit. The
smoother with the gyro the only rate sensor holds the bias at its prior mean; with the
encoder's omega it estimates it.
"""

from __future__ import annotations

import math

import numpy as np

from ekf_reference.filter import update_rows_inplace
from ekf_reference.model import TH, B, Row, V, W
from graphnav import config as config_mod
from graphnav.core.measurements import EncoderSample, GyroSample
from graphnav.estimators.ekf import build_ekf
from graphnav.estimators.ekf_extensions import seed_twist
from graphnav.estimators.smoother import build_smoother
from graphnav.sim.calibration import calibrated_copy

CFG = config_mod.apply_overrides(config_mod.load("default"), ['estimator.fuse.encoder=["v"]'])
OMEGA, V_MPS, GYRO_STD = 0.3, 1.0, 0.005  # the drive's truth [rad/s], [m/s]; gyro std


def _prior(big: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """A correlated 6-state prior (x, P); ``big`` added to the omega and v variances."""
    rng = np.random.default_rng(3)
    a = rng.normal(size=(6, 6))
    P = 0.01 * a @ a.T + 1e-3 * np.eye(6)
    P[W, :] = P[:, W] = 0.0
    P[V, :] = P[:, V] = 0.0
    P[W, W] = P[V, V] = 0.01 + big
    return rng.normal(size=6), P


def test_seed_equals_the_update_with_a_diffuse_prior() -> None:
    rows = [
        Row("omega_g", 0.4, 0.0, ((B, 1.0), (W, 1.0)), 2.5e-5),
        Row("v_w", 1.2, 0.0, ((V, 1.0),), 1e-3),
    ]
    x0, P0 = _prior()
    xs, Ps = seed_twist(x0, P0, rows)
    x, P = _prior(big=1e10)
    rows_at_x = [r._replace(hx=float(sum(c * x[i] for i, c in r.coeffs))) for r in rows]
    update_rows_inplace(x, P, rows_at_x, x.copy())
    np.testing.assert_allclose(xs, x, atol=1e-6)
    np.testing.assert_allclose(Ps, P, atol=1e-6)
    assert xs[B] == x0[B]  # the bias stays at its prior: the rate is omega's


def _drive(twist_from_first_sample: bool, duration_s: float = 60.0):
    """The EKF after a drive at constant (V_MPS, OMEGA) from t = 0, unbiased gyro."""
    cfg = config_mod.override_many(
        CFG, [("estimator.ekf.twist_from_first_sample", twist_from_first_sample)]
    )
    ekf = build_ekf(cfg, calibrated_copy(cfg))
    rng = np.random.default_rng(7)
    for k in range(int(duration_s * 50)):
        t = 0.02 * k
        ekf.feed(GyroSample(t, OMEGA + float(rng.normal(0.0, GYRO_STD))))
        ekf.feed(EncoderSample(t + 0.01, 0, 0, 0.02, V_MPS, 0.0))
    return ekf, OMEGA * ekf.t_s


def test_a_start_in_motion_keeps_the_bias_at_its_prior_when_seeded() -> None:
    at_rest, theta_true = _drive(False)
    seeded, _ = _drive(True)
    P0 = build_ekf(CFG, calibrated_copy(CFG)).P  # the priors of the bias and omega
    share = P0[B, B] / (P0[B, B] + P0[W, W])
    assert math.isclose(at_rest.x[B], share * OMEGA, rel_tol=0.1)  # the false prior's
    heading_err = abs(math.remainder(at_rest.x[TH] - theta_true, 2 * math.pi))
    assert heading_err > 0.5 * share * OMEGA * at_rest.t_s
    # Seeded: the bias is not measured (only its prior mean 0); the heading is the
    # integrated rate, within the gyro noise integrated over 60 s (~ 1e-3 rad).
    assert abs(seeded.x[B]) < 1e-3
    assert abs(math.remainder(seeded.x[TH] - theta_true, 2 * math.pi)) < 0.01
    assert math.isclose(seeded.x[W], OMEGA, abs_tol=0.01)


def test_off_is_the_paper_filter_bit_for_bit() -> None:
    a, _ = _drive(False, duration_s=2.0)
    b = build_ekf(CFG, calibrated_copy(CFG))
    rng = np.random.default_rng(7)
    for k in range(100):
        b.feed(GyroSample(0.02 * k, OMEGA + float(rng.normal(0.0, GYRO_STD))))
        b.feed(EncoderSample(0.02 * k + 0.01, 0, 0, 0.02, V_MPS, 0.0))
    assert np.array_equal(a.x, b.x) and np.array_equal(a.P, b.P)


def _smoother_drive(cfg, gyro_bias: float, duration_s: float = 6.0):
    """The smoother after the drive of :func:`_drive` with a gyro bias [rad/s] and the
    encoder's omega (the truth) in every sample."""
    sm = build_smoother(cfg, calibrated_copy(cfg))
    rng = np.random.default_rng(7)
    for k in range(int(duration_s * 50)):
        t = 0.02 * k
        sm.feed(GyroSample(t, OMEGA + gyro_bias + float(rng.normal(0.0, GYRO_STD))))
        sm.feed(EncoderSample(t + 0.01, 0, 0, 0.02, V_MPS, OMEGA))
    return sm, sm.estimate()


def test_smoother_holds_an_unobservable_bias_and_estimates_an_observable_one() -> None:
    # Gyro the only rate sensor: the bias stays at its prior mean, the heading is the
    # integrated rate.
    held, est = _smoother_drive(CFG, 0.0)
    assert not held._bias_observable(est.t_s)
    assert est.gyro_bias_radps == 0.0
    assert abs(math.remainder(est.theta_rad - OMEGA * est.t_s, 2 * math.pi)) < 0.01
    # The encoder's omega fused too: a 0.02 rad/s bias is estimated.
    both = config_mod.apply_overrides(CFG, ['estimator.fuse.encoder=["v", "omega"]'])
    sm, est = _smoother_drive(both, 0.02)
    assert sm._bias_observable(est.t_s)
    assert math.isclose(est.gyro_bias_radps, 0.02, abs_tol=0.005)
