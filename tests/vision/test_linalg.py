"""vision.linalg returns numpy.linalg's values bit for bit and raises where it fails."""

from __future__ import annotations

import numpy as np
import pytest

from vision import linalg


def _mats(n: int, size: int) -> list[np.ndarray]:
    rng = np.random.default_rng(1)
    return [rng.normal(size=(size, size)) for _ in range(n)]


def test_same_values_as_numpy() -> None:
    for a in _mats(50, 3) + _mats(10, 9):
        s = a + a.T
        b = a[:, 0].copy()
        for mine, ref in (
            (linalg.svd(a), np.linalg.svd(a)),
            ((linalg.svd_values(a),), (np.linalg.svd(a, compute_uv=False),)),
            ((linalg.solve(a, b),), (np.linalg.solve(a, b),)),
            ((linalg.solve(a, a.T),), (np.linalg.solve(a, a.T),)),
            ((linalg.inv(a),), (np.linalg.inv(a),)),
            (linalg.eigh(s), np.linalg.eigh(s)),
            ((linalg.eigvalsh(s),), (np.linalg.eigvalsh(s),)),
        ):
            for x, y in zip(mine, ref, strict=True):
                assert x.dtype == y.dtype and np.array_equal(x, y)


def test_failure_raises() -> None:
    singular = np.array([[1.0, 2.0, 3.0], [2.0, 4.0, 6.0], [0.0, 0.0, 1.0]])
    with pytest.raises(np.linalg.LinAlgError):
        linalg.solve(singular, np.ones(3))
    with pytest.raises(np.linalg.LinAlgError):
        linalg.inv(singular)
    bad = np.full((3, 3), np.nan)
    for fn in (linalg.svd, linalg.svd_values, linalg.eigh, linalg.eigvalsh):
        with pytest.raises(np.linalg.LinAlgError):
            fn(bad)


def test_kernels_in_use() -> None:
    """The numpy of this project exposes the kernels (else the wrappers are used)."""
    assert linalg._KERNELS
