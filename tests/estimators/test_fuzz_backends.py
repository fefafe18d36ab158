"""Fuzzing the estimator boundary: random sample sequences into every back-end.

Random types (encoder, gyro, vision, ground truth, and foreign objects), random times
(increasing, repeated, backwards, NaN, inf, huge) and random values (NaN, inf, huge,
zero, tiny, ordinary). Properties:

* the only exception ``feed`` raises is :class:`graphnav.core.measurements.SampleError`;
* no estimate is ever NaN (x, y, theta, v, omega, bias, d*; deadreckoning reports no
  covariance by design, so P is not checked);
* a rejected sample leaves the estimate unchanged.

The default run uses a bounded example count; ``-m slow`` runs the longer profile.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from graphnav import config as config_mod
from graphnav.core.measurements import (
    EncoderSample,
    GroundTruthSample,
    GyroSample,
    SampleError,
    StateEstimate,
    VisionSample,
)
from graphnav.estimators.registry import build_estimator

BACKENDS = ("ekf", "smoother", "oracle", "deadreckoning")

# Values: the pathological ones often, plus ordinary magnitudes.
_SPECIAL = st.sampled_from(
    [math.nan, math.inf, -math.inf, 0.0, -0.0, 1e300, -1e300, 1e-300, 1e12, -1e12, 5e-324]
)
VALUES = st.one_of(_SPECIAL, st.floats(-10.0, 10.0), st.floats(allow_nan=True, allow_infinity=True))
INTS = st.one_of(st.integers(-(2**62), 2**62), st.integers(-5, 5))


@st.composite
def sample_sequences(draw, max_len: int = 25):
    """A list of samples with mostly increasing, sometimes broken times."""
    n = draw(st.integers(1, max_len))
    t = 0.0
    out = []
    for _ in range(n):
        step = draw(
            st.one_of(
                st.floats(0.0, 0.1),
                st.sampled_from([0.0, -0.05, -1e9, 1e9, math.nan, math.inf, -math.inf, 1e300]),
            )
        )
        t_s = t + step
        if math.isfinite(t_s) and step >= 0 and t_s < 1e6:
            t = t_s
        kind = draw(st.sampled_from(["encoder", "gyro", "vision", "truth", "other"]))
        if kind == "encoder":
            out.append(
                EncoderSample(t_s, draw(INTS), draw(INTS), draw(VALUES), draw(VALUES), draw(VALUES))
            )
        elif kind == "gyro":
            out.append(GyroSample(t_s, draw(VALUES)))
        elif kind == "vision":
            out.append(
                VisionSample(
                    t_s=t_s,
                    anchor_id=draw(INTS),
                    anchor_t_s=draw(st.one_of(VALUES, st.just(t))),
                    chain_event=draw(st.booleans()),
                    rel_x_over_d=draw(VALUES),
                    rel_y_over_d=draw(VALUES),
                    rel_theta_rad=draw(VALUES),
                    world_x_over_d=draw(VALUES),
                    world_y_over_d=draw(VALUES),
                    world_theta_rad=draw(VALUES),
                    omega_radps=draw(VALUES),
                    v_over_d_per_s=draw(VALUES),
                    vy_over_d_per_s=draw(VALUES),
                    pose_valid=draw(st.booleans()),
                    velocity_valid=draw(st.booleans()),
                    n_features=draw(st.integers(0, 500)),
                )
            )
        elif kind == "truth":
            out.append(GroundTruthSample(t_s, *(draw(VALUES) for _ in range(6))))
        else:
            out.append(draw(st.sampled_from([None, 1.5, "gyro", (t_s, 0.1)])))
    return out


def _fields(est: StateEstimate) -> tuple:
    P = np.asarray(est.P_pose, dtype=float)
    return (
        est.t_s,
        est.x_m,
        est.y_m,
        est.theta_rad,
        est.v_mps,
        est.omega_radps,
        est.gyro_bias_radps,
        est.d_star_m,
        tuple(P.ravel().tolist()),
        est.mode,
    )


def _same(a: tuple, b: tuple) -> bool:
    def eq(x, y) -> bool:
        if isinstance(x, tuple):
            return len(x) == len(y) and all(eq(u, v) for u, v in zip(x, y))
        if isinstance(x, float) and math.isnan(x):
            return isinstance(y, float) and math.isnan(y)
        return x == y

    return eq(a, b)


def _finite(est: StateEstimate) -> bool:
    return all(
        math.isfinite(v)
        for v in (
            est.x_m,
            est.y_m,
            est.theta_rad,
            est.v_mps,
            est.omega_radps,
            est.gyro_bias_radps,
            est.d_star_m,
        )
    )


_CFG = config_mod.from_dict({})
_CFG_DEPTH = config_mod.override(_CFG, "estimator.depth.estimate", True)


def check_sequence(backend: str, samples: list, *, depth: bool = False) -> None:
    cfg = _CFG_DEPTH if depth else _CFG
    est = build_estimator(dataclasses.replace(cfg), backend)
    for s in samples:
        before = _fields(est.estimate())
        try:
            est.feed(s)
        except SampleError:
            after = _fields(est.estimate())
            assert _same(before, after), f"{backend}: state changed after rejecting {s!r}"
            continue
        e = est.estimate()
        assert _finite(e), f"{backend}: non-finite estimate {e!r} after accepting {s!r}"


_FAST = settings(
    max_examples=40,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    derandomize=True,
)
_SLOW = settings(
    max_examples=1500,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)


@pytest.mark.parametrize("backend", BACKENDS)
@_FAST
@given(samples=sample_sequences())
def test_fuzz_backend(backend, samples):
    check_sequence(backend, samples)


@pytest.mark.parametrize("backend", ("ekf", "smoother"))
@_FAST
@given(samples=sample_sequences())
def test_fuzz_backend_estimated_depth(backend, samples):
    check_sequence(backend, samples, depth=True)


@pytest.mark.slow
@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("depth", (False, True))
@_SLOW
@given(samples=sample_sequences(max_len=60))
def test_fuzz_backend_long(backend, depth, samples):
    check_sequence(backend, samples, depth=depth)
