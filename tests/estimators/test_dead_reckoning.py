"""The dead-reckoning baseline: encoder v plus the raw gyro z, midpoint heading.

Held against closed forms: on a circle at constant (v, omega) each encoder interval
moves v dt along the heading at its midpoint, so the position is the sum of chords
v dt (cos, sin)(omega (t_k - dt / 2)); the encoder's omega is not used; the gyro's bias
is not compensated (the heading is the raw rate's integral).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from graphnav.core.measurements import EncoderSample, GyroSample, SampleError
from graphnav.estimators.baselines import DeadReckoningEstimator

V, W, DT_ENC, DT_GYRO = 0.5, 0.3, 0.02, 0.01


def _feed(dr: DeadReckoningEstimator, t_end: float, omega_enc: float, bias: float = 0.0) -> None:
    events = [(k * DT_GYRO, 0, k) for k in range(int(round(t_end / DT_GYRO)) + 1)]
    events += [(k * DT_ENC, 1, k) for k in range(1, int(round(t_end / DT_ENC)) + 1)]
    for t, kind, _ in sorted(events):
        if kind == 0:
            dr.feed(GyroSample(t, W + bias))
        else:
            dr.feed(EncoderSample(t, 0, 0, DT_ENC, V, omega_enc))


def test_midpoint_heading_on_a_circle_matches_the_closed_form() -> None:
    dr = DeadReckoningEstimator(2.22)
    _feed(dr, 4.0, omega_enc=W)
    t_k = np.arange(1, 201) * DT_ENC
    th_mid = W * (t_k - 0.5 * DT_ENC)
    x, y = np.sum(V * DT_ENC * np.cos(th_mid)), np.sum(V * DT_ENC * np.sin(th_mid))
    est = dr.estimate()
    assert est.x_m == pytest.approx(x, abs=1e-12) and est.y_m == pytest.approx(y, abs=1e-12)
    assert est.theta_rad == pytest.approx(W * 4.0, abs=1e-12)
    # and the chords are within O(dt^2) of the true arc
    assert (
        math.hypot(est.x_m - V / W * math.sin(W * 4.0), est.y_m - V / W * (1 - math.cos(W * 4.0)))
        < 1e-4
    )


def test_the_encoder_omega_is_not_used_and_the_bias_is_not_compensated() -> None:
    a, b = DeadReckoningEstimator(2.22), DeadReckoningEstimator(2.22)
    _feed(a, 2.0, omega_enc=W)
    _feed(b, 2.0, omega_enc=-5.0)
    ea, eb = a.estimate(), b.estimate()
    assert (ea.x_m, ea.y_m, ea.theta_rad) == (eb.x_m, eb.y_m, eb.theta_rad)
    c = DeadReckoningEstimator(2.22)
    _feed(c, 2.0, omega_enc=W, bias=0.01)
    assert c.estimate().theta_rad == pytest.approx(ea.theta_rad + 0.02, abs=1e-12)


def test_estimate_extrapolates_and_old_samples_are_refused() -> None:
    dr = DeadReckoningEstimator(2.22)
    _feed(dr, 1.0, omega_enc=W)
    e0, e1 = dr.estimate(), dr.estimate(1.5)
    assert e1.t_s == 1.5 and e1.theta_rad == pytest.approx(e0.theta_rad + 0.5 * W, abs=1e-12)
    assert math.hypot(e1.x_m - e0.x_m, e1.y_m - e0.y_m) == pytest.approx(0.5 * V, rel=1e-3)
    with pytest.raises(SampleError, match="older than the last"):
        dr.feed(GyroSample(0.5, 0.0))
