"""Allan deviation of a rate sensor's error and its noise terms (the one importer of
allantools).

:func:`allan_deviation` computes the overlapping Allan deviation (allantools.oadev,
NIST SP 1065 eq. (11)) of a rate error sampled on a uniform grid. :func:`fit_allan`
fits the sum of the three classic terms of IEEE Std 952 (Annex C) to its variance,

    sigma^2(tau) = N^2 / tau + (2 ln 2 / pi) B^2 + K^2 tau / 3,

with N the white rate noise (angle random walk) [rad/s/sqrt(Hz)], B the bias
instability (flicker floor) [rad/s] and K the rate random walk [rad/s/sqrt(s)], by
non-negative least squares on the relative error of each point. Units follow the
input (rad/s in, rad/s out). Why this form and these taus: docs/design/identify.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import allantools
import numpy as np
from scipy import optimize

__all__ = ["AllanCurve", "AllanFit", "allan_deviation", "fit_allan", "uniform_resample"]

_B_FACTOR = 2.0 * math.log(2.0) / math.pi  # flicker: sigma_min = sqrt(2 ln2 / pi) B = 0.664 B


@dataclass(frozen=True)
class AllanCurve:
    """Averaging times ``tau_s`` [s], the Allan deviation ``adev`` and its 1-sigma
    error ``adev_err`` (units of the input), ``n`` the terms behind each point,
    ``record_s`` the record's length [s]."""

    tau_s: np.ndarray
    adev: np.ndarray
    adev_err: np.ndarray
    n: np.ndarray
    record_s: float


@dataclass(frozen=True)
class AllanFit:
    """The noise terms of :func:`fit_allan`: ``white_density`` N, ``bias_instability``
    B, ``rate_random_walk`` K (module docstring), and the curve's minimum
    ``adev_min`` at ``tau_min_s``."""

    white_density: float
    bias_instability: float
    rate_random_walk: float
    adev_min: float
    tau_min_s: float

    def model_adev(self, tau_s: np.ndarray) -> np.ndarray:
        """The fitted sigma(tau)."""
        tau = np.asarray(tau_s, dtype=float)
        var = (
            self.white_density**2 / tau
            + _B_FACTOR * self.bias_instability**2
            + self.rate_random_walk**2 * tau / 3.0
        )
        return np.sqrt(var)


def uniform_resample(t_s: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, float]:
    """(x on a uniform grid at the median sample rate, that rate [Hz]): linear
    interpolation over dropped or jittered samples, the grid starting at t_s[0]."""
    t = np.asarray(t_s, dtype=float)
    dt = float(np.median(np.diff(t)))
    if not dt > 0.0:
        raise ValueError(f"uniform_resample: median sample interval {dt} s is not > 0")
    grid = t[0] + dt * np.arange(int(math.floor((t[-1] - t[0]) / dt)) + 1)
    return np.interp(grid, t, np.asarray(x, dtype=float)), 1.0 / dt


def allan_deviation(x: np.ndarray, rate_hz: float, max_tau_fraction: float = 0.2) -> AllanCurve:
    """Overlapping Allan deviation of the rate samples ``x`` (uniform, ``rate_hz``) at
    about 10 taus per decade from 1 / rate_hz to ``max_tau_fraction`` of the record."""
    x = np.asarray(x, dtype=float)
    n_max = max(int(max_tau_fraction * x.size), 1)
    m = np.unique(
        np.round(np.logspace(0, math.log10(n_max), 10 * max(1, int(math.log10(n_max))) + 1))
    )
    taus = m / rate_hz
    tau, adev, err, n = allantools.oadev(x, rate=rate_hz, data_type="freq", taus=taus)
    return AllanCurve(
        np.asarray(tau), np.asarray(adev), np.asarray(err), np.asarray(n), x.size / rate_hz
    )


def fit_allan(curve: AllanCurve) -> AllanFit:
    """N, B, K of the module docstring: NNLS of sigma^2 on (1 / tau, 2 ln2 / pi, tau / 3),
    each row's relative residual weighted by sqrt(T / tau), T the record's length: the
    square root of the number of independent averages behind the point (its inverse
    relative error for white noise; allantools' adev_err counts overlapping terms)."""
    ok = np.isfinite(curve.adev) & (curve.adev > 0)
    tau, var = curve.tau_s[ok], curve.adev[ok] ** 2
    if tau.size < 3:
        raise ValueError(f"fit_allan: {tau.size} finite Allan points, need at least 3")
    w = np.sqrt(curve.record_s / tau) / var
    A = np.column_stack([1.0 / tau, np.full(tau.size, _B_FACTOR), tau / 3.0]) * w[:, None]
    coef, _ = optimize.nnls(A, var * w)
    i = int(np.argmin(curve.adev[ok]))
    return AllanFit(
        white_density=float(math.sqrt(coef[0])),
        bias_instability=float(math.sqrt(coef[1])),
        rate_random_walk=float(math.sqrt(coef[2])),
        adev_min=float(curve.adev[ok][i]),
        tau_min_s=float(tau[i]),
    )
