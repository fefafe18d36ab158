"""Re-seeding the smoother's window from its marginals: the joint marginal of some
variables in a window's factors, and the prior that carries it into a fresh window
(a window reset, a gap restart: docs/design/smoother_conditioning.md).

The marginal is exact for the linearised window: every factor linearised at the
estimate, every other variable eliminated by sparse Householder QR (no squared
condition number, so it works where GTSAM's Cholesky has just failed), and the factors
left on the kept variables stacked and factorised A = Q R: R^T R = Sigma_kk^-1. Pose2
blocks are in GTSAM's local coordinates (a right perturbation), like every Pose2 prior.
"""

from __future__ import annotations

from collections.abc import Sequence

import gtsam
import numpy as np

from graphnav.estimators.smoother.keys import key_kind

__all__ = ["covariance_from_sqrt_information", "marginal_prior", "sqrt_information"]


def _dim(values: gtsam.Values, key: int) -> int:
    """The tangent dimension of ``key``'s value (Pose2: 3, a vector: its length)."""
    return 3 if key_kind(key) == "pose" else int(np.asarray(values.atVector(key)).size)


def _signature(f: gtsam.NonlinearFactor) -> tuple[tuple[int, ...], str]:
    f_keys = f.keys()  # a GTSAM KeyVector
    return tuple(f_keys), type(f).__name__


def sqrt_information(
    factors: gtsam.NonlinearFactorGraph,
    values: gtsam.Values,
    keys: Sequence[int],
    exclude: gtsam.NonlinearFactorGraph | None = None,
) -> np.ndarray:
    """Upper-triangular R (n, n), n the total dimension of ``keys`` (in their order),
    with R^T R the marginal information of ``keys`` in the Gaussian of ``factors``
    linearised at ``values`` (module docstring). Left out: empty factor slots, factors
    with a key that has no value, and one factor of ``factors`` per factor of
    ``exclude`` with the same keys and type (a failed update's factors, which iSAM2 may
    have kept). Raises ValueError if a key of ``keys`` is in none of the others."""
    skip: dict[tuple[tuple[int, ...], str], int] = {}
    for i in range(exclude.size() if exclude is not None else 0):
        sig = _signature(exclude.at(i))
        skip[sig] = skip.get(sig, 0) + 1
    graph = gtsam.NonlinearFactorGraph()
    for i in range(factors.size()):
        f = factors.at(i)
        if f is None:  # a slot iSAM2 freed
            continue
        sig = _signature(f)
        if skip.get(sig, 0) > 0:
            skip[sig] -= 1
        elif all(values.exists(k) for k in sig[0]):
            graph.add(f)
    linear = graph.linearize(values)
    present = set(linear.keyVector())
    missing = [k for k in keys if k not in present]
    if missing:
        raise ValueError(f"smoother re-seed: variables {missing} are in no factor")
    kept = set(keys)
    others = [k for k in linear.keyVector() if k not in kept]
    if others:  # sparse QR elimination of the rest: the factors left are on ``keys``
        _, linear = linear.eliminatePartialMultifrontal(others, gtsam.EliminateQR)
    ordering = gtsam.Ordering()
    for k in keys:
        ordering.push_back(k)
    A, _ = linear.jacobian(ordering)
    R = np.linalg.qr(A, mode="r")
    n = sum(_dim(values, k) for k in keys)
    if R.shape[0] < n:
        raise ValueError("smoother re-seed: the kept variables' marginal is singular")
    return np.triu(R[:n, :n])


def covariance_from_sqrt_information(R: np.ndarray) -> np.ndarray:
    """Sigma = (R^T R)^-1 of a square-root information matrix R (square, regular)."""
    r_inv = np.linalg.inv(R)
    cov = r_inv @ r_inv.T
    return 0.5 * (cov + cov.T)


def marginal_prior(
    keys: tuple[int, int, int], values: gtsam.Values, R: np.ndarray
) -> gtsam.LinearContainerFactor:
    """A prior on three variables (a keyframe's pose, twist and bias) at their
    ``values`` with the square-root information ``R`` (:func:`sqrt_information` of
    those keys): the Gaussian factor 0.5 |R delta|^2, delta the local coordinates of
    the variables at ``values``, kept at that linearisation point (GTSAM's own form
    of a marginal, as the fixed-lag smoother leaves on the oldest kept variables)."""
    dims = [_dim(values, k) for k in keys]
    cols = np.cumsum([0, *dims])
    blocks = [np.ascontiguousarray(R[:, cols[i] : cols[i + 1]]) for i in range(3)]
    jf = gtsam.JacobianFactor(
        keys[0],
        blocks[0],
        keys[1],
        blocks[1],
        keys[2],
        blocks[2],
        np.zeros(R.shape[0]),
        gtsam.noiseModel.Unit.Create(R.shape[0]),
    )
    point = gtsam.Values()
    for k in keys:
        if key_kind(k) == "pose":
            point.insert(k, values.atPose2(k))
        else:
            point.insert(k, np.asarray(values.atVector(k)))
    return gtsam.LinearContainerFactor(jf, point)
