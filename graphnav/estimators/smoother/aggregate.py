"""Encoder / gyro samples between two keyframes: noise (16) and sample times.

Every sample reaches the graph: the samples since the previous keyframe k-1 go into
one encoder and one gyro factor on keyframe k, one row per sample, each measuring
the twist at the sample's own time, linearly interpolated between the twists of
keyframes k-1 and k (``factors.interpolation_weight``). Linear interpolation is
the white-noise-on-acceleration mean to first order over one keyframe period
(<= 1 / keyframe_rate_hz); a plain average attached to keyframe k would instead
need a time-offset variance q |t_k - t_i| that, with the EKF's loose q_omega,
would swamp the encoders' precision.
"""

from __future__ import annotations

from graphnav.core.measurements import EncoderSample

__all__ = ["encoder_sigmas", "encoder_time_s", "mean"]


def encoder_sigmas(
    sample: EncoderSample,
    delta_v: float,
    delta_omega: float,
    v_floor_mps: float,
    omega_floor_radps: float,
) -> tuple[float, float]:
    """Motion-dependent encoder stds (16a), (16b) with absolute values and a floor.

    sigma_omega = delta_omega dt (|omega_w| + |v_w|) + floor   (16a, erratum 7)
    sigma_v     = delta_v     dt (|omega_w| + |v_w|) + floor   (16b, erratum 7)
    The paper's terms are products that go negative when turning right and vanish at
    rest; absolute values and the floor keep the factor well conditioned.
    Returns (sigma_v_mps, sigma_omega_radps).
    """
    motion = abs(sample.omega_radps) + abs(sample.v_mps)
    return (
        delta_v * sample.dt_s * motion + v_floor_mps,
        delta_omega * sample.dt_s * motion + omega_floor_radps,
    )


def encoder_time_s(sample: EncoderSample, at_stamp: bool = False) -> float:
    """The time of an encoder sample's twist [s]: the midpoint of [t - dt, t], over which
    it averages the velocity; with ``at_stamp`` its stamp t (a twist already placed in
    time: [estimator.noise] encoder_twist_time = "stamp")."""
    return sample.t_s if at_stamp else sample.t_s - 0.5 * sample.dt_s


def mean(values: list[float]) -> float:
    """Plain mean (initial values only)."""
    return sum(values) / len(values)
