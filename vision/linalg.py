"""Small dense linear algebra of the per-frame path: numpy.linalg's LAPACK kernels called
without their Python wrappers (docs/design/vision.md "Per-frame linear algebra").

Each function returns the values of its ``numpy.linalg`` namesake bit for bit (the same
gufunc on the same float64 input) for a finite, contiguous float64 input, and raises
``numpy.linalg.LinAlgError`` where a kernel failed (its output is then NaN); unlike the
wrapper it also raises on a non-finite input. Where numpy does not expose the kernels
(``numpy.linalg._umath_linalg``) the wrappers themselves are used.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["eigh", "eigvalsh", "inv", "solve", "svd", "svd_values"]

try:  # numpy >= 1.x keeps the gufuncs here; the wrappers are the fallback
    from numpy.linalg import _umath_linalg as _ul

    _KERNELS = all(
        hasattr(_ul, n) for n in ("svd_f", "svd", "solve1", "eigh_lo", "eigvalsh_lo", "inv")
    )
except ImportError:  # pragma: no cover - another numpy layout
    _KERNELS = False


# a failed kernel sets NaN and the invalid flag: raised below instead of a warning
_QUIET = {"invalid": "ignore", "divide": "ignore", "over": "ignore"}


def _checked(out: np.ndarray, what: str) -> np.ndarray:
    if not math.isfinite(float(out.sum())):
        raise np.linalg.LinAlgError(f"{what}: failed or non-finite")
    return out


def svd(a: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(U, s, Vt) of ``np.linalg.svd(a)`` for a float64 matrix (full matrices)."""
    if not _KERNELS:
        return tuple(np.linalg.svd(a))
    with np.errstate(**_QUIET):
        u, s, vt = _ul.svd_f(a, signature="d->ddd")
    _checked(s, "svd")
    return u, s, vt


def svd_values(a: np.ndarray) -> np.ndarray:
    """Singular values, descending: ``np.linalg.svd(a, compute_uv=False)``."""
    if not _KERNELS:
        return np.linalg.svd(a, compute_uv=False)
    with np.errstate(**_QUIET):
        s = _ul.svd(a, signature="d->d")
    return _checked(s, "svd")


def solve(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``np.linalg.solve(a, b)`` for a float64 (n, n) ``a`` and (n,) or (n, k) ``b``."""
    if not _KERNELS or b.ndim > 2:
        return np.linalg.solve(a, b)
    kernel = _ul.solve1 if b.ndim == 1 else _ul.solve
    with np.errstate(**_QUIET):
        x = kernel(a, b, signature="dd->d")
    return _checked(x, "solve")


def inv(a: np.ndarray) -> np.ndarray:
    """``np.linalg.inv(a)`` for a float64 square matrix."""
    if not _KERNELS:
        return np.linalg.inv(a)
    with np.errstate(**_QUIET):
        x = _ul.inv(a, signature="d->d")
    return _checked(x, "inv")


def eigh(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(eigenvalues ascending, eigenvectors) of ``np.linalg.eigh(a)`` (lower triangle)."""
    if not _KERNELS:
        return tuple(np.linalg.eigh(a))
    with np.errstate(**_QUIET):
        w, v = _ul.eigh_lo(a, signature="d->dd")
    _checked(w, "eigh")
    return w, v


def eigvalsh(a: np.ndarray) -> np.ndarray:
    """``np.linalg.eigvalsh(a)`` (lower triangle), ascending."""
    if not _KERNELS:
        return np.linalg.eigvalsh(a)
    with np.errstate(**_QUIET):
        w = _ul.eigvalsh_lo(a, signature="d->d")
    return _checked(w, "eigvalsh")
