"""vision.lapack: the values of numpy.linalg bit for bit, and its errors."""

from __future__ import annotations

import numpy as np
import pytest

from vision import lapack


def _cases(rng: np.random.Generator, n: int = 300):
    for k in range(n):
        A = rng.normal(size=(3, 3)) * 10.0 ** rng.uniform(-3, 3)
        if k % 3 == 0:  # near the identity (a homography of a small motion)
            A = np.eye(3) + 1e-3 * rng.normal(size=(3, 3))
        yield A


def test_svd_and_eigen_equal_numpy_bit_for_bit() -> None:
    for A in _cases(np.random.default_rng(1)):
        for got, want in zip(lapack.svd(A), np.linalg.svd(A), strict=True):
            assert np.array_equal(got, want)
        assert np.array_equal(lapack.singular_values(A), np.linalg.svd(A, compute_uv=False))
        S = A + A.T
        for got, want in zip(lapack.eigh(S), np.linalg.eigh(S), strict=True):
            assert np.array_equal(got, want)
        assert np.array_equal(lapack.eigvalsh(S), np.linalg.eigvalsh(S))


def test_solve_and_inverse_equal_numpy_bit_for_bit() -> None:
    rng = np.random.default_rng(2)
    for A in _cases(rng):
        B = rng.normal(size=(3, 3))
        assert np.array_equal(lapack.solve(A, B), np.linalg.solve(A, B))
        assert np.array_equal(lapack.inv(A), np.linalg.inv(A))
        M = rng.normal(size=(9, 9))
        M = M @ M.T + np.eye(9)
        g = rng.normal(size=9)
        assert np.array_equal(lapack.solve(M, g), np.linalg.solve(M, g))


def test_errors_are_numpy_linalg_errors() -> None:
    with pytest.raises(np.linalg.LinAlgError, match="Singular matrix"):
        lapack.inv(np.zeros((3, 3)))
    bad = np.eye(3)
    bad[1, 2] = np.nan
    with pytest.raises(np.linalg.LinAlgError, match="SVD did not converge"):
        lapack.svd(bad)
    with pytest.raises(np.linalg.LinAlgError, match="Eigenvalues did not converge"):
        lapack.eigh(np.full((3, 3), np.inf))
