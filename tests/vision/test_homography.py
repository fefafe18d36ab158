"""Discrete homography (3), (4): decomposition round trips and the robust fit."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from vision.homography import (
    collinearity_ratio,
    decompose_discrete,
    decompose_known_normal,
    fit_homography,
    normalise_homography,
    pixels_to_normalised,
)

unit = st.floats(-1.0, 1.0, allow_nan=False)
vec3 = st.tuples(unit, unit, unit).map(np.array)


def rotation_from_quat(q: np.ndarray) -> np.ndarray:
    w, x, y, z = q / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


quat = st.tuples(unit, unit, unit, unit).map(np.array).filter(lambda q: np.linalg.norm(q) > 0.2)


def plane_points(n: np.ndarray, rng: np.random.Generator, count: int = 20) -> np.ndarray:
    """Normalised anchor points (x3 = 1) of visible plane points (n^T x > 0)."""
    x = np.column_stack([rng.uniform(-0.6, 0.6, (count, 2)), np.ones(count)])
    return x[x @ n > 0.05]


normal = st.tuples(unit, unit).map(
    lambda a: np.array([a[0], a[1], 1.0]) / np.hypot(np.hypot(*a), 1)
)
direction = vec3.filter(lambda a: np.linalg.norm(a) > 0.1).map(lambda a: a / np.linalg.norm(a))


@settings(max_examples=50, deadline=None)
@given(
    q=quat,
    T_dir=direction,
    t_over_d=st.floats(0.05, 0.7),
    n=normal,
    d=st.floats(0.5, 5.0),
    scale=st.floats(0.1, 10.0),
    flip=st.booleans(),
)
def test_decompose_discrete_round_trip(q, T_dir, t_over_d, n, d, scale, flip):
    R = rotation_from_quat(q)
    T = T_dir * t_over_d * d  # |T|/d <= 0.7 keeps 1 + n^T R^T T / d > 0 (camera side)
    # The plane is seen in both views, and T is not (nearly) along n: there an extreme
    # singular value of H is 1 and the analytic form loses precision to ~sqrt(eps).
    assume((R @ n)[2] > 0.3 and np.linalg.norm(np.cross(T_dir, n)) > 0.3)
    scale = -scale if flip else scale
    H = scale * (R + np.outer(T, n) / d)  # (4), arbitrary scale and sign
    R_est, t_est = decompose_discrete(H, n)
    np.testing.assert_allclose(R_est, R, atol=1e-9)
    np.testing.assert_allclose(t_est, T / d, atol=1e-9)
    R_kn, t_kn = decompose_known_normal(H, n)
    np.testing.assert_allclose(R_kn, R, atol=1e-9)
    np.testing.assert_allclose(t_kn, T / d, atol=1e-9)


def test_decompose_discrete_with_visibility_points():
    rng = np.random.default_rng(3)
    n = np.array([0.05, -0.1, 1.0])
    n /= np.linalg.norm(n)
    R = rotation_from_quat(np.array([1.0, 0.02, -0.03, 0.3]))
    T = np.array([0.3, -0.2, 0.05])
    H = R + np.outer(T, n) / 2.22
    R_est, t_est = decompose_discrete(H, np.array([0.0, 0.0, 1.0]), plane_points(n, rng))
    np.testing.assert_allclose(R_est, R, atol=1e-9)
    np.testing.assert_allclose(t_est, T / 2.22, atol=1e-9)


@pytest.mark.parametrize("tiny", [0.0, 1e-12, 1e-6])
def test_pure_rotation_branch(tiny):
    R = rotation_from_quat(np.array([1.0, 0.01, 0.02, 0.4]))
    n = np.array([0.0, 0.0, 1.0])
    T = tiny * np.array([1.0, 0.5, 0.0])
    R_est, t_est = decompose_discrete(3.0 * (R + np.outer(T, n)), n)
    np.testing.assert_allclose(R_est, R, atol=1e-9)
    np.testing.assert_allclose(t_est, T, atol=1e-9)


def test_normalise_homography_middle_singular_value_and_sign():
    H = -4.0 * (np.eye(3) + np.outer([0.1, 0.2, 0.0], [0, 0, 1]))
    Hn = normalise_homography(H)
    assert math.isclose(np.linalg.svd(Hn, compute_uv=False)[1], 1.0)
    assert np.linalg.det(Hn) > 0
    with pytest.raises(ValueError, match="singular"):
        normalise_homography(np.zeros((3, 3)))


def _project(K, H, x):
    y = x @ H.T
    y = y / y[:, 2:3]
    return (y @ K.T)[:, :2]


def test_fit_homography_recovers_pose_with_outliers():
    rng = np.random.default_rng(0)
    K = np.array([[500.0, 0, 319.5], [0, 500.0, 239.5], [0, 0, 1]])
    n = np.array([0.0, 0.0, 1.0])
    c, s = math.cos(0.2), math.sin(0.2)
    R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
    T = np.array([0.3, -0.1, 0.0])
    px0 = rng.uniform([50, 50], [590, 430], (150, 2))
    x0 = pixels_to_normalised(px0, K)
    px1 = _project(K, R + np.outer(T, n) / 2.22, x0) + rng.normal(0, 0.1, (150, 2))
    px1[:20] += rng.uniform(10, 40, (20, 2))  # gross outliers
    fit = fit_homography(px0, px1, K, threshold_px=2.0)
    assert not fit.inlier_mask[:20].any() and fit.inlier_mask[20:].mean() > 0.95
    assert 0.8 < fit.inlier_ratio < 0.9 and fit.reproj_rms_px < 0.3
    R_est, t_est = decompose_known_normal(fit.H, n)
    assert np.abs(R_est - R).max() < 2e-3 and np.abs(t_est - T / 2.22).max() < 2e-3


def test_fit_homography_too_few_points_raises_clear_error():
    K = np.eye(3)
    with pytest.raises(ValueError, match=">= 4"):
        fit_homography(np.zeros((3, 2)), np.zeros((3, 2)), K, 2.0)


def test_collinearity_ratio():
    line = np.column_stack([np.linspace(0, 100, 10), np.linspace(0, 50, 10)])
    assert collinearity_ratio(line) < 1e-12
    square = np.array([[0, 0], [1, 0], [0, 1], [1, 1.0]])
    assert collinearity_ratio(square) == pytest.approx(1.0)


def test_reprojection_errors_equal_the_norm_form_bit_for_bit():
    # sqrt(dx^2 + dy^2) written out is np.linalg.norm(..., axis=1) exactly
    from vision.homography import reprojection_errors_px

    rng = np.random.default_rng(5)
    G = np.array([[1.01, 0.02, 3.0], [-0.015, 0.99, -2.0], [1e-5, -2e-5, 1.0]])
    src = rng.uniform(0.0, 640.0, (300, 2))
    dst = rng.uniform(0.0, 640.0, (300, 2))
    src_h = np.hstack([src, np.ones((300, 1))])
    proj = src_h @ G.T
    ref = np.linalg.norm(proj[:, :2] / proj[:, 2:3] - dst, axis=1)
    assert np.array_equal(reprojection_errors_px(G, src, dst), ref)


def test_small_matrix_fast_paths_equal_their_numpy_forms():
    # cofactor determinant (sign), Procrustes without np.linalg.det / np.diag,
    # and homography_solutions given the caller's SVD
    from vision.homography import det3, homography_solutions, proper_procrustes

    rng = np.random.default_rng(7)
    for _ in range(200):
        M = rng.normal(size=(3, 3))
        assert np.sign(det3(M)) == np.sign(np.linalg.det(M))
        U, _, Vt = np.linalg.svd(M)
        D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt)) or 1.0])
        assert np.array_equal(proper_procrustes(M), U @ D @ Vt)
        H = normalise_homography(np.eye(3) + 0.1 * M)
        for (R, t, n), (R2, t2, n2) in zip(
            homography_solutions(H), homography_solutions(H, np.linalg.svd(H)), strict=True
        ):
            assert np.array_equal(R, R2) and np.array_equal(t, t2) and np.array_equal(n, n2)
