"""Continuous homography (5): exact flows of plane points -> (w, v/d) by both methods."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from vision.chain import robot_velocity_from_camera
from vision.continuous import (
    continuous_normal_equations,
    decompose_continuous,
    estimate_continuous_homography,
    estimate_velocity_known_normal,
    estimate_velocity_planar,
    known_normal_system,
    skew,
)

unit = st.floats(-1.0, 1.0, allow_nan=False)
vec3 = st.tuples(unit, unit, unit).map(np.array)


def exact_flow(Hc: np.ndarray, n: np.ndarray, seed: int = 0, count: int = 30):
    """Normalised plane points x (x3 = 1) and u = (I - x e3^T) Hc x (docs/design/vision.md)."""
    rng = np.random.default_rng(seed)
    x = np.column_stack([rng.uniform(-0.6, 0.6, (count, 2)), np.ones(count)])
    x = x[x @ n > 0.05]
    Hx = x @ Hc.T
    u = Hx - x * Hx[:, 2:3]
    return x, u


normal = st.tuples(unit, unit).map(
    lambda a: np.array([0.5 * a[0], 0.5 * a[1], 1.0]) / np.hypot(0.5 * np.hypot(*a), 1)
)


@settings(max_examples=50, deadline=None)
@given(w=vec3, v=vec3, n=normal, d=st.floats(0.5, 5.0))
def test_continuous_round_trip_both_methods(w, v, n, d):
    # The general decomposition takes square roots of the eigenvalues of H + H^T;
    # keep v away from the plane normal so both are well separated from zero.
    assume(np.linalg.norm(v) > 0.1 and np.linalg.norm(np.cross(v, n)) > 0.3 * np.linalg.norm(v))
    Hc = skew(w) + np.outer(v, n) / d
    x, u = exact_flow(Hc, n)
    np.testing.assert_allclose(estimate_continuous_homography(x, u), Hc, atol=1e-9)
    om, vt = decompose_continuous(estimate_continuous_homography(x, u), n)
    np.testing.assert_allclose(om, w, atol=1e-9)
    np.testing.assert_allclose(vt, v / d, atol=1e-9)
    om2, vt2 = estimate_velocity_known_normal(x, u, n)
    np.testing.assert_allclose(om2, w, atol=1e-9)
    np.testing.assert_allclose(vt2, v / d, atol=1e-9)


@settings(max_examples=50, deadline=None)
@given(wz=unit, vx=unit, vy=unit, n=normal, d=st.floats(0.5, 5.0))
def test_planar_round_trip(wz, vx, vy, n, d):
    # Planar motion: rotation about n, translation orthogonal to n.
    v = np.array([vx, vy, 0.0])
    v = v - (v @ n) * n
    w = wz * n
    x, u = exact_flow(skew(w) + np.outer(v, n) / d, n)
    om, vt = estimate_velocity_planar(x, u, n)
    np.testing.assert_allclose(om, w, atol=1e-9)
    np.testing.assert_allclose(vt, v / d, atol=1e-9)


def test_pure_rotation_general_method():
    w = np.array([0.01, -0.02, 0.3])
    n = np.array([0.0, 0.0, 1.0])
    x, u = exact_flow(skew(w), n)
    om, vt = decompose_continuous(estimate_continuous_homography(x, u), n)
    np.testing.assert_allclose(om, w, atol=1e-9)
    np.testing.assert_allclose(vt, 0.0, atol=1e-9)


def test_robot_velocity_sign_conventions():
    # Robot driving forward (+x robot = +y camera) at 0.3 m/s and turning CCW at 0.2
    # rad/s under a ceiling at d = 2: the scene's apparent motion is w = -Omega, v = -V.
    R_rc = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    V_cam = R_rc.T @ np.array([0.3, 0.0, 0.0])
    Om_cam = np.array([0.0, 0.0, 0.2])
    n = np.array([0.0, 0.0, 1.0])
    x, u = exact_flow(skew(-Om_cam) + np.outer(-V_cam, n) / 2.0, n)
    om, v, vy = robot_velocity_from_camera(*estimate_velocity_known_normal(x, u, n))
    assert om == pytest.approx(0.2, abs=1e-12)
    assert v == pytest.approx(0.15, abs=1e-12)
    assert vy == pytest.approx(0.0, abs=1e-12)


def test_bad_input_raises_clear_errors():
    with pytest.raises(ValueError, match="need >= 3"):
        estimate_velocity_known_normal(np.ones((2, 3)), np.zeros((2, 3)), np.array([0, 0, 1.0]))
    x = np.ones((5, 3))
    u = np.zeros((5, 3))
    u[0, 0] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        estimate_continuous_homography(x, u)
    with pytest.raises(ValueError, match=r"\(N, 3\)"):
        estimate_continuous_homography(np.ones((5, 2)), np.ones((5, 2)))


def _skew_rows(x: np.ndarray) -> np.ndarray:
    """(N, 3, 3) stack of [x_j]x."""
    S = np.zeros((x.shape[0], 3, 3))
    S[:, 0, 1], S[:, 0, 2] = -x[:, 2], x[:, 1]
    S[:, 1, 0], S[:, 1, 2] = x[:, 2], -x[:, 0]
    S[:, 2, 0], S[:, 2, 1] = -x[:, 1], x[:, 0]
    return S


def _known_normal_system_batched(x: np.ndarray, u: np.ndarray, n: np.ndarray):
    """Rows 0, 1 of (I - x e3^T) [-[x]x | (n^T x) I] as batched 3x3 products."""
    n = np.asarray(n, dtype=float)
    n = n / np.linalg.norm(n)
    N = x.shape[0]
    P = np.zeros((N, 2, 3))  # rows 0, 1 of (I - x e3^T)
    P[:, 0, 0] = 1.0
    P[:, 1, 1] = 1.0
    P[:, :, 2] = -x[:, :2]
    M = np.concatenate([-_skew_rows(x), (x @ n)[:, None, None] * np.eye(3)[None]], axis=2)
    A = np.einsum("jab,jbc->jac", P, M).reshape(-1, 6)
    return A, u[:, :2].reshape(-1)


def _decompose_continuous_numpy(Hc: np.ndarray, n_ref: np.ndarray):
    """decompose_continuous written with numpy arrays (the same algorithm and operations)."""
    Hc = np.asarray(Hc, dtype=float)
    n_ref = np.asarray(n_ref, dtype=float)
    n_ref = n_ref / np.linalg.norm(n_ref)
    lam, V = np.linalg.eigh(Hc + Hc.T)
    l3, l1 = min(lam[0], 0.0), max(lam[2], 0.0)
    alpha, scale = 0.5 * (l1 - l3), max(1.0, float(np.abs(Hc).max()))
    if alpha <= 1e-12 * scale:
        vt = np.zeros(3)
    else:
        a = np.sqrt(l1) * V[:, 2]
        b = np.sqrt(-l3) * V[:, 0]
        best = None
        for bb in (b, -b):
            for sgn in (1.0, -1.0):
                vt_i = sgn * np.sqrt(alpha / 2.0) * (a + bb)
                N_i = sgn * (a - bb) / np.sqrt(2.0 * alpha)
                score = float(N_i @ n_ref)
                if best is None or score > best[0]:
                    best = (score, vt_i, N_i)
        _, vt, N = best
        Hc = Hc - np.outer(vt, N)
    W = 0.5 * (Hc - Hc.T)
    return np.array([W[2, 1], W[0, 2], W[1, 0]]), vt


def test_known_normal_system_equals_the_batched_form_bit_for_bit():
    # the written-out design matrix is the batched one, sign of zero included (a signed
    # zero can flip a Householder reflection in lstsq)
    rng = np.random.default_rng(3)
    for n in (np.array([0.0, 0.0, 1.0]), np.array([0.02, -0.03, 1.0])):
        x = np.column_stack([rng.uniform(-0.7, 0.7, (200, 2)), np.ones(200)])
        x[0, :2] = 0.0  # exact zeros: signed-zero products
        x[1, 0] = -0.0
        u = np.column_stack([rng.normal(0.0, 0.1, (200, 2)), np.zeros(200)])
        A, b = known_normal_system(x, u, n)
        A_ref, b_ref = _known_normal_system_batched(x, u, n)
        assert A.shape == A_ref.shape == (400, 6)
        assert np.array_equal(A, A_ref) and np.array_equal(b, b_ref)
        assert np.array_equal(np.signbit(A), np.signbit(A_ref))


def test_decompose_continuous_equals_the_numpy_form_bit_for_bit():
    # Python-float 3-vectors, the same operations as the numpy form

    rng = np.random.default_rng(6)
    n_ref = np.array([0.0, 0.0, 1.0])
    for k in range(300):
        w, v = rng.normal(0.0, 0.2, 3), rng.normal(0.0, 0.1, 3)
        n = n_ref + rng.normal(0.0, 0.02, 3)
        Hc = skew(w) + np.outer(v, n / np.linalg.norm(n)) + rng.normal(0.0, 1e-3, (3, 3))
        if k % 10 == 0:
            Hc = skew(w)  # pure rotation branch
        om, vt = decompose_continuous(Hc, n_ref)
        om_ref, vt_ref = _decompose_continuous_numpy(Hc, n_ref)
        assert np.array_equal(om, om_ref) and np.array_equal(vt, vt_ref)


def test_normal_equations_are_those_of_the_stacked_rows():
    # A's row block j is x_j^T kron [x_j]x, b's is [x_j]x u_j (the stacked form the
    # closed-form sums replace); A vec(I) = 0, so the least-squares minimum-norm
    # solution and the regularised normal equations give the same Hc.
    rng = np.random.default_rng(3)
    x = np.column_stack([rng.uniform(-0.5, 0.5, (40, 2)), np.ones(40)])
    u = np.column_stack([rng.normal(0.0, 0.05, (40, 2)), np.zeros(40)])
    S = np.stack([skew(xj) for xj in x])
    A = (S[:, :, None, :] * x[:, None, :, None]).reshape(-1, 9)
    b = np.einsum("jar,jr->ja", S, u).reshape(-1)
    M, g = continuous_normal_equations(x, u)
    np.testing.assert_allclose(M, A.T @ A, rtol=0, atol=1e-12)
    np.testing.assert_allclose(g, A.T @ b, rtol=0, atol=1e-14)
    h = np.linalg.lstsq(A, b, rcond=None)[0].reshape(3, 3, order="F")
    H_ls = h - 0.5 * np.linalg.eigvalsh(h + h.T)[1] * np.eye(3)
    np.testing.assert_allclose(estimate_continuous_homography(x, u), H_ls, rtol=0, atol=1e-13)
