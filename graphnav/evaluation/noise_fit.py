"""Noise-figure maths shared by ``graphnav identify`` and experiments/calibrate_noise.py.

Pure functions on arrays (numpy, scipy): the true mean velocity of an interval from
ground-truth poses, the fit of the encoder model (16), a constant-std alternative and
the criterion that picks one, and the correlation time of an error sequence with its
white-equivalent std. Frames: world poses in, robot-frame (REP-103) velocities out;
units SI. Rationale: docs/design/identify.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import optimize

__all__ = [
    "StdModel",
    "WhiteEquivalent",
    "fit_constant_std",
    "fit_encoder_model",
    "fit_std_model",
    "integrated_autocorrelation",
    "interval_velocities",
    "pick_std_model",
    "white_equivalent",
]


def interval_velocities(
    t_truth_s: np.ndarray,
    x_m: np.ndarray,
    y_m: np.ndarray,
    theta_rad: np.ndarray,
    t_end_s: np.ndarray,
    dt_s: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """True mean (v_forward [m/s], v_lateral [m/s], omega [rad/s]) over each interval
    [t_end - dt, t_end], from poses interpolated linearly in time (theta unwrapped).

    The displacement is projected on the mid-interval heading, so v_forward is signed
    and, for a circular arc, v_lateral is exactly 0 (the chord points along the mid
    heading); omega = heading change / dt. Intervals must lie inside the truth's span.
    """
    th = np.unwrap(np.asarray(theta_rad, dtype=float))
    t1 = np.asarray(t_end_s, dtype=float)
    t0 = t1 - np.asarray(dt_s, dtype=float)

    def at(col: np.ndarray, tt: np.ndarray) -> np.ndarray:
        return np.interp(tt, t_truth_s, col)

    dx, dy = at(x_m, t1) - at(x_m, t0), at(y_m, t1) - at(y_m, t0)
    th0, th1 = at(th, t0), at(th, t1)
    mid = 0.5 * (th0 + th1)
    c, s = np.cos(mid), np.sin(mid)
    dt = t1 - t0
    return (c * dx + s * dy) / dt, (-s * dx + c * dy) / dt, (th1 - th0) / dt


@dataclass(frozen=True)
class StdModel:
    """A residual std model: std = delta * motion + floor, motion = dt (|omega| + |v|)
    (the paper's (16), erratum 7); ``delta = 0`` is the constant std ``floor``.
    ``aic``: Akaike's criterion 2 k - 2 ln L of the Gaussian likelihood (k = 2 for
    (16), 1 for the constant); ``name``: "model16" or "constant"."""

    name: str
    delta: float
    floor: float
    aic: float

    def std(self, motion: np.ndarray) -> np.ndarray:
        """The model's std at ``motion`` = dt (|omega| + |v|) [s (rad/s + m/s)]."""
        return self.delta * np.asarray(motion, dtype=float) + self.floor


def _neg_log_likelihood(err: np.ndarray, std: np.ndarray) -> float:
    """-ln L of zero-mean Gaussian residuals with per-sample std (constants kept)."""
    return float(
        np.sum(np.log(std) + 0.5 * (err / std) ** 2) + 0.5 * err.size * math.log(2 * np.pi)
    )


def fit_encoder_model(err: np.ndarray, motion: np.ndarray) -> tuple[float, float]:
    """(delta, floor) of std = delta * motion + floor, (16): least squares of
    |err| * sqrt(pi / 2) (E|e| = std sqrt(2 / pi) for a Gaussian; the mean is removed
    first) on motion = dt (|omega| + |v|)."""
    y = np.abs(err - np.mean(err)) * math.sqrt(math.pi / 2.0)
    A = np.column_stack([motion, np.ones_like(motion)])
    (delta, floor), *_ = np.linalg.lstsq(A, y, rcond=None)
    return float(delta), float(floor)


def fit_constant_std(err: np.ndarray) -> StdModel:
    """The constant-std model: the sample std of the residuals (their ML estimate)."""
    e = np.asarray(err, dtype=float) - np.mean(err)
    std = max(float(np.sqrt(np.mean(e**2))), 1e-12)
    return StdModel("constant", 0.0, std, 2.0 + 2.0 * _neg_log_likelihood(e, np.full(e.size, std)))


def fit_std_model(err: np.ndarray, motion: np.ndarray) -> StdModel:
    """(16) by maximum likelihood, delta >= 0 and floor > 0, started from
    :func:`fit_encoder_model`'s least-squares figures (clipped into the bounds)."""
    e = np.asarray(err, dtype=float) - np.mean(err)
    m = np.asarray(motion, dtype=float)
    scale = max(float(np.std(e)), 1e-12)
    d0, f0 = fit_encoder_model(e, m)
    x0 = np.array([max(d0, 0.0), max(f0, 0.05 * scale)]) / scale

    def cost(p: np.ndarray) -> float:
        return _neg_log_likelihood(e / scale, p[0] * m + p[1])

    bounds = [(0.0, None), (1e-6, None)]
    res = optimize.minimize(cost, x0, method="L-BFGS-B", bounds=bounds)
    delta, floor = (float(v) * scale for v in res.x)
    return StdModel("model16", delta, floor, 4.0 + 2.0 * _neg_log_likelihood(e, delta * m + floor))


def pick_std_model(err: np.ndarray, motion: np.ndarray) -> tuple[StdModel, StdModel, StdModel]:
    """(chosen, model16, constant): the model with the lower AIC (docs/design/identify.md
    "Which std model")."""
    m16, const = fit_std_model(err, motion), fit_constant_std(err)
    return (m16 if m16.aic < const.aic else const), m16, const


def integrated_autocorrelation(x: np.ndarray, max_lag: int = 300) -> float:
    """tau_int = 1 + 2 sum_k rho_k [samples], summed until rho first drops below 0
    (Geyer's initial-positive rule); 1 for white noise."""
    x = np.asarray(x, dtype=float) - np.mean(x)
    var = float(np.dot(x, x)) / x.size if x.size else 0.0
    if x.size < 3 or var == 0.0:
        return 1.0
    tau = 1.0
    for k in range(1, min(max_lag, x.size - 1)):
        rho = float(np.dot(x[:-k], x[k:])) / (x.size * var)
        if rho <= 0.0:
            break
        tau += 2.0 * rho
    return tau


@dataclass(frozen=True)
class WhiteEquivalent:
    """An error sequence's std, its integrated autocorrelation time ``tau_int``
    [samples] and ``correlation_time_s`` = tau_int / rate, and the std a white-noise
    model must use so that a mean over many samples has the right variance:
    ``white_std = std * sqrt(tau_int)``."""

    std: float
    tau_int: float
    correlation_time_s: float
    white_std: float


def white_equivalent(err: np.ndarray, rate_hz: float, max_lag: int = 300) -> WhiteEquivalent:
    """:class:`WhiteEquivalent` of ``err`` sampled at ``rate_hz`` (mean removed)."""
    e = np.asarray(err, dtype=float)
    std = float(np.std(e)) if e.size else math.nan
    tau = integrated_autocorrelation(e, max_lag)
    return WhiteEquivalent(std, tau, tau / rate_hz, std * math.sqrt(tau))
