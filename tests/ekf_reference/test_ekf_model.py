"""Model maths of the paper's EKF: Jacobians vs central differences, F, Q, (16), rows."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg
from ekf_figures import NOISE
from hypothesis import given, settings
from hypothesis import strategies as st

from ekf_reference.model import (
    TH,
    V,
    W,
    X,
    Y,
    encoder_rows,
    encoder_std,
    gyro_rows,
    h_encoder,
    h_gyro,
    h_vision_pose,
    h_vision_velocity,
    motion_jacobian,
    motion_model,
    process_noise,
    rows_to_dense,
    vision_pose_rows,
    vision_velocity_rows,
)


def numerical_jacobian(f, x: np.ndarray, eps: float = 1e-6) -> np.ndarray:
    cols = []
    for i in range(x.shape[0]):
        dx = np.zeros_like(x)
        dx[i] = eps
        cols.append((f(x + dx) - f(x - dx)) / (2 * eps))
    return np.stack(cols, axis=1)


states = st.tuples(
    st.floats(-3.0, 3.0),  # theta (away from the wrap)
    st.floats(-0.05, 0.05),  # bias
    st.floats(-1.5, 1.5),  # omega
    st.floats(-20.0, 20.0),  # x
    st.floats(-20.0, 20.0),  # y
    st.floats(-0.8, 0.8),  # v
    st.floats(0.5, 6.0),  # d*
).map(np.array)


@settings(max_examples=50, deadline=None)
@given(x=states, dt=st.floats(0.0, 0.1))
def test_motion_jacobian_matches_central_differences(x: np.ndarray, dt: float) -> None:
    F = motion_jacobian(x, dt)
    F_num = numerical_jacobian(lambda s: motion_model(s, dt), x)
    np.testing.assert_allclose(F, F_num, atol=1e-7)


def test_paper_literal_F_is_the_papers_matrix() -> None:
    x = np.array([0.7, 0.01, 0.3, 1.0, 2.0, 0.4])
    dt = 0.05
    c, s = math.cos(0.7), math.sin(0.7)
    paper = np.array(
        [
            [1, 0, dt, 0, 0, 0],
            [0, 1, 0, 0, 0, 0],
            [0, 0, 1, 0, 0, 0],
            [0, 0, 0, 1, 0, c * dt],
            [0, 0, 0, 0, 1, s * dt],
            [0, 0, 0, 0, 0, 1],
        ]
    )
    np.testing.assert_allclose(motion_jacobian(x, dt, paper_literal_F=True), paper)
    # "F x" propagates the Euler step exactly (erratum 5).
    euler = motion_model(x, dt, midpoint=False)
    np.testing.assert_allclose(euler[[X, Y]], (paper @ x)[[X, Y]])


def _van_loan(A: np.ndarray, G: np.ndarray, q: float, dt: float) -> np.ndarray:
    n = A.shape[0]
    M = np.zeros((2 * n, 2 * n))
    M[:n, :n] = -A
    M[:n, n:] = G @ G.T * q
    M[n:, n:] = A.T
    E = scipy.linalg.expm(M * dt)
    Phi = E[n:, n:].T
    return Phi @ E[:n, n:]


@pytest.mark.parametrize("theta", [0.0, 0.9, -2.4])
def test_process_noise_is_the_white_noise_discretisation(theta: float) -> None:
    dt, qw, qv, qb, qd = 0.03, 0.4, 0.07, 1e-6, 2e-5
    x = np.array([theta, 0.0, 0.1, 0.0, 0.0, 0.2, 2.2])
    Q = process_noise(x, dt, qw, qv, qb, qd)
    # (theta, omega): double integrator driven by white noise on omega_dot.
    Qd = _van_loan(np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0], [1.0]]), qw, dt)
    np.testing.assert_allclose(Q[np.ix_([TH, W], [TH, W])], Qd, rtol=1e-9)
    # (x_r, v) along the heading: the cross term is cos(theta) q dt^2/2 as in the paper.
    c, s = math.cos(theta), math.sin(theta)
    Qv = _van_loan(
        np.array([[0.0, 0.0, c], [0.0, 0.0, s], [0.0, 0.0, 0.0]]),
        np.array([[0.0], [0.0], [1.0]]),
        qv,
        dt,
    )
    idx = [X, Y, V]
    np.testing.assert_allclose(Q[np.ix_(idx, idx)][2], Qv[2], rtol=1e-9, atol=1e-15)
    # The paper's diagonal: sigma_3^v on both x_r and y_r (kept as written).
    assert Q[X, X] == pytest.approx(qv * dt**3 / 3) and Q[Y, Y] == pytest.approx(qv * dt**3 / 3)
    assert Q[1, 1] == pytest.approx(qb * dt) and Q[6, 6] == pytest.approx(qd * dt)
    np.testing.assert_allclose(Q, Q.T)
    assert np.linalg.eigvalsh(Q).min() > -1e-18


def test_encoder_std_uses_absolute_values_and_floor() -> None:
    assert encoder_std(4.0, 0.02, 0.0, 0.0, 0.004) == 0.004
    assert encoder_std(4.0, 0.02, -0.3, 0.2, 0.004) == pytest.approx(4.0 * 0.02 * 0.5 + 0.004)
    assert encoder_std(4.0, 0.02, -0.3, 0.2, 0.0) == encoder_std(4.0, 0.02, 0.3, -0.2, 0.0)


@settings(max_examples=50, deadline=None)
@given(x=states, coupled=st.booleans())
def test_measurement_rows_match_numerical_jacobians(x: np.ndarray, coupled: bool) -> None:
    n = x.shape[0]
    d_lin = float(x[6])
    cases = [
        (encoder_rows(x, 0.1, 0.2, 0.02, NOISE), h_encoder),
        (gyro_rows(x, 0.1, NOISE), h_gyro),
        (
            vision_velocity_rows(x, 0.1, 0.05, d_lin, NOISE, coupled=coupled),
            lambda s: h_vision_velocity(s, d_lin, coupled),
        ),
        (
            vision_pose_rows(x, 0.1, 0.3, 0.4, d_lin, NOISE, coupled=coupled),
            lambda s: h_vision_pose(s, d_lin, coupled),
        ),
    ]
    for rows, h in cases:
        _, hx, H, R = rows_to_dense(rows, n)
        np.testing.assert_allclose(hx, h(x), atol=1e-12)
        np.testing.assert_allclose(H, numerical_jacobian(h, x), atol=1e-6)
        assert np.all(np.diag(R) > 0)


def test_gyro_row_is_bias_plus_omega() -> None:
    _, _, H, _ = rows_to_dense(gyro_rows(np.zeros(6), 0.0, NOISE), 6)
    np.testing.assert_array_equal(H, [[0, 1, 1, 0, 0, 0]])  # erratum 8


def test_vision_rows_scale_by_depth_and_inflate() -> None:
    x = np.zeros(6)
    rows = vision_pose_rows(x, 0.2, 0.5, -0.25, 2.0, NOISE, inflation=10.0)
    z, _, _, R = rows_to_dense(rows, 6)
    np.testing.assert_allclose(z, [0.2, 1.0, -0.5])
    assert math.sqrt(R[1, 1]) == pytest.approx(NOISE.sigma_xy_d_over_d * 2.0 * 10.0)
    assert math.sqrt(R[0, 0]) == pytest.approx(NOISE.sigma_theta_d_rad)
    assert rows[0].angle and not rows[1].angle
    z, _, _, _ = rows_to_dense(vision_velocity_rows(x, 0.1, 0.05, 4.0, NOISE), 6)
    np.testing.assert_allclose(z, [0.1, 0.2])
