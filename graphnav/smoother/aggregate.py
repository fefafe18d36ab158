"""Combining the encoder / gyro samples between two keyframes into one factor.

Every sample reaches the graph: the samples since the previous keyframe are fused
into one measurement on the new keyframe k by inverse-variance weighting. A sample
taken at t_i measures the velocity at t_i, not at the keyframe time t_k; under the
motion prior's white-noise acceleration (intensity q, NOTES erratum 6) the velocity
changes by a random walk of variance q |t_k - t_i|, which is added to the sample's
own variance before weighting. (The time-offset errors of samples in one interval
are correlated; treating them as independent makes the fused variance slightly
optimistic, by at most q * interval, which is small against the sensor variances.)
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from graphnav.measurements import EncoderSample


def fuse(
    values: Sequence[float],
    sigmas: Sequence[float],
    times_s: Sequence[float],
    t_key_s: float,
    q: float,
) -> tuple[float, float]:
    """Inverse-variance fusion of scalar samples of one channel into one at ``t_key_s``.

    var_i = sigma_i^2 + q |t_key - t_i|; z = sum(z_i / var_i) / sum(1 / var_i);
    sigma = 1 / sqrt(sum(1 / var_i)). Returns (z, sigma). Needs >= 1 sample.
    """
    if not values:
        raise ValueError("fuse: no samples")
    w_sum = 0.0
    wz_sum = 0.0
    for z, s, t in zip(values, sigmas, times_s, strict=True):
        w = 1.0 / (s * s + q * abs(t_key_s - t))
        w_sum += w
        wz_sum += w * z
    return wz_sum / w_sum, 1.0 / math.sqrt(w_sum)


def encoder_sigmas(
    sample: EncoderSample,
    delta_v: float,
    delta_omega: float,
    v_floor_mps: float,
    omega_floor_radps: float,
) -> tuple[float, float]:
    """Motion-dependent encoder stds (16a), (16b) with absolute values and a floor.

    sigma_omega = delta_omega dt (|omega_w| + |v_w|) + floor   (16a, NOTES erratum 7)
    sigma_v     = delta_v     dt (|omega_w| + |v_w|) + floor   (16b, NOTES erratum 7)
    The paper's terms are products that go negative when turning right and vanish at
    rest; absolute values and the floor keep the factor well conditioned.
    Returns (sigma_v_mps, sigma_omega_radps).
    """
    motion = abs(sample.omega_radps) + abs(sample.v_mps)
    return (
        delta_v * sample.dt_s * motion + v_floor_mps,
        delta_omega * sample.dt_s * motion + omega_floor_radps,
    )


def encoder_time_s(sample: EncoderSample) -> float:
    """An encoder sample averages the velocity over [t - dt, t]: its time is the midpoint."""
    return sample.t_s - 0.5 * sample.dt_s
