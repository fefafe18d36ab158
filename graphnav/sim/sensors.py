"""Wheel encoders and the yaw-rate gyro of the simulated robot (docs/design/simulator.md).

Encoders: each wheel's true travel is accumulated between encoder ticks; at a tick the
increment is multiplied by (1 + slip_std * n) (per-wheel slip) and added to the measured
cumulative travel; the cumulative tick count is floor(travel / (2 pi r_true) *
ticks_per_rev), r_true = r (1 + wheel_radius_error) the wheel's true radius. Ticks are
converted to v and omega with the CALIBRATED radii and track (graphnav.sim.calibration),
over the interval since the previous DELIVERED sample, with (2a) v = (v_R + v_L)/2 and
(2b) omega = (v_R - v_L)/b (CCW positive, docs/design/paper_errata.md "Sign of omega
[E1]"). The TRUE track enters through the wheel travel the world feeds in.

Slip bursts ([sensors.encoder] slip_burst_*): at each tick a burst starts with
probability rate_per_m * (mean wheel travel of the tick); during a burst one wheel's
measured travel is scaled by (1 + slip_burst_std * n); three draws per tick from the
stream "encoder.slip_burst", also for dropped ticks.

Gyro (docs/design/paper_errata.md [E8]): omega_g = s omega + b + n,
n ~ N(0, (noise_density * sqrt(rate))^2), s = 1 + scale_factor_error; the bias is a
random walk stepped at each gyro tick, b += bias_rw_density * sqrt(dt) * n', from
bias_initial_radps. With
quantisation_lsb_radps > 0 the reading is rounded to a multiple of the LSB. Draws happen
on every tick, also for dropped samples (stream determinism).
"""

from __future__ import annotations

import math

import numpy as np

from graphnav.config.sim import EncoderParams, GyroParams
from graphnav.core.measurements import EncoderSample, GyroSample
from graphnav.sim.unicycle import body_twist

__all__ = [
    "ticks_from_travel",
    "twist_from_ticks",
    "EncoderModel",
    "GyroModel",
]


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
    """(v [m/s], omega [rad/s]) from tick increments over dt_s: (2a), (2b), CCW omega."""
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
        *,
        calibrated_radii_m: tuple[float, float] | None = None,
        calibrated_axle_track_m: float | None = None,
        burst_rng: np.random.Generator | None = None,
    ) -> None:
        """``wheel_radius_m`` is the nominal radius (the true radii are it times
        (1 + wheel_radius_error_*)); the tick -> (v, omega) conversion uses
        ``calibrated_radii_m`` (left, right) and ``calibrated_axle_track_m``, by default
        the nominal ``wheel_radius_m`` and ``axle_track_m``. ``burst_rng`` is required
        when slip bursts are on."""
        self.params = params
        self.wheel_radius_m = wheel_radius_m
        self.axle_track_m = axle_track_m
        self.calibrated_radii_m = (
            (wheel_radius_m, wheel_radius_m)
            if calibrated_radii_m is None
            else (float(calibrated_radii_m[0]), float(calibrated_radii_m[1]))
        )
        self.calibrated_axle_track_m = (
            axle_track_m if calibrated_axle_track_m is None else float(calibrated_axle_track_m)
        )
        if params.slip_burst_rate_per_m > 0.0 and burst_rng is None:
            raise ValueError("EncoderModel: slip bursts are on but no burst_rng was given")
        self._burst_rng = burst_rng
        self._burst_until_s = -math.inf
        self._burst_scale = (1.0, 1.0)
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

    @property
    def travel_since_tick_m(self) -> tuple[float, float]:
        """(left, right) true wheel travel [m] accumulated since the last tick; setting
        it replaces them (a caller that sums the pieces itself, in the same order)."""
        return self._inc_left_m, self._inc_right_m

    @travel_since_tick_m.setter
    def travel_since_tick_m(self, travel: tuple[float, float]) -> None:
        self._inc_left_m, self._inc_right_m = travel

    def sample(
        self, t_s: float, dropped: bool = False, stamp_s: float | None = None
    ) -> EncoderSample | None:
        """Encoder tick at the true time t_s [s]: applies slip, quantises; None when
        ``dropped``. The sample carries the stamp ``stamp_s`` (None: t_s)."""
        n = self._rng.standard_normal(2).tolist()
        k = self.params.slip_std
        slip = (n[0] * k, n[1] * k)  # Python floats: the same products as numpy's
        inc_left, inc_right = self._inc_left_m, self._inc_right_m
        if self._burst_rng is not None and self.params.slip_burst_rate_per_m > 0.0:
            inc_left, inc_right = self._slip_burst(t_s, inc_left, inc_right)
        self._meas_left_m += inc_left * (1.0 + slip[0])
        self._meas_right_m += inc_right * (1.0 + slip[1])
        self._inc_left_m = self._inc_right_m = 0.0
        if dropped:
            return None
        r, tpr = self.wheel_radius_m, self.params.ticks_per_rev
        # Calibration error: the wheels' true radii differ from the radii that the
        # conversion (2a), (2b) uses (UMBmark-style systematic odometry error).
        r_left = r * (1.0 + self.params.wheel_radius_error_left)
        r_right = r * (1.0 + self.params.wheel_radius_error_right)
        ticks = (
            ticks_from_travel(self._meas_left_m, r_left, tpr),
            ticks_from_travel(self._meas_right_m, r_right, tpr),
        )
        dt = t_s - self._last_t_s
        v, w = self._twist(ticks[0] - self._last_ticks[0], ticks[1] - self._last_ticks[1], dt)
        self._last_t_s, self._last_ticks = t_s, ticks
        return EncoderSample(
            t_s=t_s if stamp_s is None else stamp_s, ticks_left=ticks[0], ticks_right=ticks[1],
            dt_s=dt, v_mps=v, omega_radps=w,
        )  # fmt: skip

    def _twist(self, d_left: int, d_right: int, dt_s: float) -> tuple[float, float]:
        """(2a), (2b) from tick increments with the calibrated radii and track."""
        rl, rr = self.calibrated_radii_m
        tpr = self.params.ticks_per_rev
        # the nominal path, operation for operation (tests/sim/test_golden_regression.py)
        if rl == rr:
            return twist_from_ticks(d_left, d_right, dt_s, rl, self.calibrated_axle_track_m, tpr)
        v_left = d_left * (2.0 * math.pi * rl / tpr) / dt_s
        v_right = d_right * (2.0 * math.pi * rr / tpr) / dt_s
        return body_twist(v_left, v_right, self.calibrated_axle_track_m)

    def _slip_burst(self, t_s: float, inc_left: float, inc_right: float) -> tuple[float, float]:
        """Scale the wheel travel of this tick by the current burst (starting one maybe)."""
        p = self.params
        start_u, wheel_u, n = (
            self._burst_rng.random(),
            self._burst_rng.random(),
            (self._burst_rng.standard_normal()),
        )
        if t_s >= self._burst_until_s:
            self._burst_scale = (1.0, 1.0)
            travel_m = 0.5 * (abs(inc_left) + abs(inc_right))
            if start_u < p.slip_burst_rate_per_m * travel_m:
                scale = 1.0 + p.slip_burst_std * float(n)
                self._burst_scale = (scale, 1.0) if wheel_u < 0.5 else (1.0, scale)
                self._burst_until_s = t_s + p.slip_burst_duration_s
        return inc_left * self._burst_scale[0], inc_right * self._burst_scale[1]

    @property
    def in_burst(self) -> bool:
        """True while a slip burst scales one wheel's travel."""
        return self._burst_scale != (1.0, 1.0)


class GyroModel:
    """Biased, noisy yaw-rate gyro with a random-walk bias."""

    def __init__(self, params: GyroParams, rng: np.random.Generator) -> None:
        self.params = params
        self._rng = rng
        self.bias_radps = float(params.bias_initial_radps)
        self._last_t_s = 0.0

    def sample(
        self, t_s: float, omega_true_radps: float, dropped: bool = False,
        stamp_s: float | None = None,
    ) -> GyroSample | None:  # fmt: skip
        """Gyro tick at the true time t_s [s]: bias random-walk step, then omega_g = omega +
        b + n. The sample carries the stamp ``stamp_s`` (None: t_s)."""
        n = self._rng.standard_normal(2).tolist()
        dt = max(t_s - self._last_t_s, 0.0)
        self._last_t_s = t_s
        self.bias_radps += self.params.bias_rw_density_radps_sqrts * math.sqrt(dt) * n[0]
        std = self.params.noise_density_radps_sqrthz * math.sqrt(self.params.rate_hz)
        if dropped:
            return None
        scale = 1.0 + self.params.scale_factor_error  # 1.0 * x == x: the default path is exact
        omega = scale * omega_true_radps + self.bias_radps + std * n[1]
        lsb = self.params.quantisation_lsb_radps
        if lsb > 0.0:
            omega = round(omega / lsb) * lsb
        return GyroSample(t_s=t_s if stamp_s is None else stamp_s, omega_radps=omega)
