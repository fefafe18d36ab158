"""Wheel encoders and the yaw-rate gyro of the simulated robot.

Encoders: each wheel's true travel is accumulated between encoder ticks; at a
tick the increment is multiplied by (1 + slip_std * n) (per-wheel slip) and added
to the measured cumulative travel; the cumulative tick count is
floor(travel / (2 pi r_true) * ticks_per_rev), where r_true = r (1 + wheel_radius_error)
is the wheel's true radius; the conversion uses the nominal r. v and omega are formed from the tick
differences over the interval since the previous DELIVERED encoder sample with
(2a) v = (v_R + v_L)/2 and (2b) omega = (v_R - v_L)/b (NOTES erratum 1: CCW sign).

Gyro (H row 2, erratum 8): omega_g = omega + b + n, n ~ N(0, (noise_density *
sqrt(rate))^2); the bias is a random walk updated at each gyro tick:
b += bias_rw_density * sqrt(dt) * n', starting from bias_initial_radps.
Draws happen on every tick, also for dropped samples (stream determinism).
"""

from __future__ import annotations

import math

import numpy as np

from graphnav.measurements import EncoderSample, GyroSample
from graphnav.sim.params import EncoderParams, GyroParams
from graphnav.sim.unicycle import body_twist


def ticks_from_travel(travel_m: float, wheel_radius_m: float, ticks_per_rev: int) -> int:
    """Cumulative quantised tick count of a wheel that travelled ``travel_m``."""
    return int(math.floor(travel_m / (2.0 * math.pi * wheel_radius_m) * ticks_per_rev))


def twist_from_ticks(
    d_ticks_left: int,
    d_ticks_right: int,
    dt_s: float,
    wheel_radius_m: float,
    axle_track_m: float,
    ticks_per_rev: int,
) -> tuple[float, float]:
    """(v [m/s], omega [rad/s]) from tick increments over dt_s: (2a), (2b) with erratum 1."""
    metres_per_tick = 2.0 * math.pi * wheel_radius_m / ticks_per_rev
    v_left = d_ticks_left * metres_per_tick / dt_s
    v_right = d_ticks_right * metres_per_tick / dt_s
    return body_twist(v_left, v_right, axle_track_m)


class EncoderModel:
    """Stateful per-wheel encoders; feed true wheel travel, sample at encoder ticks."""

    def __init__(
        self,
        params: EncoderParams,
        wheel_radius_m: float,
        axle_track_m: float,
        rng: np.random.Generator,
    ) -> None:
        self.params = params
        self.wheel_radius_m = wheel_radius_m
        self.axle_track_m = axle_track_m
        self._rng = rng
        self._inc_left_m = 0.0
        self._inc_right_m = 0.0
        self._meas_left_m = 0.0
        self._meas_right_m = 0.0
        self._last_t_s = 0.0
        self._last_ticks = (0, 0)

    def accumulate(self, d_left_m: float, d_right_m: float) -> None:
        """Add true wheel travel [m] since the last call."""
        self._inc_left_m += d_left_m
        self._inc_right_m += d_right_m

    def sample(self, t_s: float, dropped: bool = False) -> EncoderSample | None:
        """Encoder tick at t_s: applies slip, quantises; None when ``dropped``."""
        slip = (self._rng.standard_normal(2) * self.params.slip_std).tolist()
        self._meas_left_m += self._inc_left_m * (1.0 + slip[0])
        self._meas_right_m += self._inc_right_m * (1.0 + slip[1])
        self._inc_left_m = self._inc_right_m = 0.0
        if dropped:
            return None
        r, tpr = self.wheel_radius_m, self.params.ticks_per_rev
        # Calibration error: the wheels' true radii differ from the nominal radius that
        # the conversion (2a), (2b) uses (UMBmark-style systematic odometry error).
        r_left = r * (1.0 + self.params.wheel_radius_error_left)
        r_right = r * (1.0 + self.params.wheel_radius_error_right)
        ticks = (
            ticks_from_travel(self._meas_left_m, r_left, tpr),
            ticks_from_travel(self._meas_right_m, r_right, tpr),
        )
        dt = t_s - self._last_t_s
        v, w = twist_from_ticks(
            ticks[0] - self._last_ticks[0],
            ticks[1] - self._last_ticks[1],
            dt,
            r,
            self.axle_track_m,
            tpr,
        )
        self._last_t_s, self._last_ticks = t_s, ticks
        return EncoderSample(
            t_s=t_s, ticks_left=ticks[0], ticks_right=ticks[1], dt_s=dt, v_mps=v, omega_radps=w
        )


class GyroModel:
    """Biased, noisy yaw-rate gyro with a random-walk bias."""

    def __init__(self, params: GyroParams, rng: np.random.Generator) -> None:
        self.params = params
        self._rng = rng
        self.bias_radps = float(params.bias_initial_radps)
        self._last_t_s = 0.0

    def sample(
        self, t_s: float, omega_true_radps: float, dropped: bool = False
    ) -> GyroSample | None:
        """Gyro tick at t_s: bias random-walk step, then omega_g = omega + b + n."""
        n = self._rng.standard_normal(2).tolist()
        dt = max(t_s - self._last_t_s, 0.0)
        self._last_t_s = t_s
        self.bias_radps += self.params.bias_rw_density_radps_sqrts * math.sqrt(dt) * n[0]
        std = self.params.noise_density_radps_sqrthz * math.sqrt(self.params.rate_hz)
        if dropped:
            return None
        return GyroSample(t_s=t_s, omega_radps=omega_true_radps + self.bias_radps + std * n[1])
