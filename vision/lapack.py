"""Small dense linear algebra of the per-frame path, by direct LAPACK calls.

``numpy.linalg`` spends most of a 3x3 call on its wrapper (argument checks, an
``errstate`` context, the gufunc set-up): 4-7 us against 1.3-3 us for the same LAPACK
routine called through ``scipy.linalg.lapack``. The functions below call the routines
``numpy.linalg`` calls (dgesdd, dsyevd on the lower triangle, dgesv), so they return the
same values bit for bit (tests/vision/test_lapack.py), and raise
``numpy.linalg.LinAlgError`` (a ValueError) where ``numpy.linalg`` does: a singular
matrix for :func:`solve` / :func:`inv`, a non-finite input for :func:`svd` /
:func:`eigh`, LAPACK not converging.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import lapack

__all__ = [
    "svd",
    "singular_values",
    "eigh",
    "eigvalsh",
    "solve",
    "inv",
]

_I3 = np.eye(3)
_LinAlgError = np.linalg.LinAlgError


def _finite(A: np.ndarray, what: str) -> None:
    if not math.isfinite(float(A.sum())):  # (NaN and inf reach the sum)
        raise _LinAlgError(f"{what} did not converge")


def svd(A: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(U, s, Vt) of a square float64 matrix, = ``np.linalg.svd(A)``."""
    _finite(A, "SVD")
    U, s, Vt, info = lapack.dgesdd(A)
    if info:
        raise _LinAlgError("SVD did not converge")
    return U, s, Vt


def singular_values(A: np.ndarray) -> np.ndarray:
    """Singular values of a float64 matrix, descending, = ``np.linalg.svd(A, compute_uv=False)``."""
    _finite(A, "SVD")
    _, s, _, info = lapack.dgesdd(A, compute_uv=0)
    if info:
        raise _LinAlgError("SVD did not converge")
    return s


def eigh(S: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(ascending eigenvalues, eigenvectors as columns) of a symmetric float64 matrix from
    its lower triangle, = ``np.linalg.eigh(S)``."""
    _finite(S, "Eigenvalues")
    w, V, info = lapack.dsyevd(S, lower=1)
    if info:
        raise _LinAlgError("Eigenvalues did not converge")
    return w, V


def eigvalsh(S: np.ndarray) -> np.ndarray:
    """Ascending eigenvalues of a symmetric float64 matrix, = ``np.linalg.eigvalsh(S)``."""
    _finite(S, "Eigenvalues")
    w, _, info = lapack.dsyevd(S, compute_v=0, lower=1)
    if info:
        raise _LinAlgError("Eigenvalues did not converge")
    return w


def solve(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """x with A x = b (b a vector or a matrix), = ``np.linalg.solve(A, b)``."""
    x, info = lapack.dgesv(A, b)[2:]
    if info:
        raise _LinAlgError("Singular matrix")
    return x


def inv(A: np.ndarray) -> np.ndarray:
    """Inverse of a 3x3 float64 matrix, = ``np.linalg.inv(A)`` (dgesv on the identity)."""
    return solve(A, _I3)
