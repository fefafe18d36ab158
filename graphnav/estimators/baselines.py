"""Two baseline back-ends that bracket the estimators.

* ``oracle``: returns ground truth (the control-only upper bound). It is the only
  back-end fed :class:`GroundTruthSample`; the pipeline feeds truth to any back-end
  whose ``wants_truth`` is True.
* ``deadreckoning``: encoder forward speed plus the raw gyro yaw rate, midpoint heading,
  with the unicycle model (1a)-(1c), no filter and no bias compensation, so its heading
  drifts with the gyro bias, which is the point of the baseline.
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque

import numpy as np

from graphnav.core.measurements import (
    EncoderSample,
    GroundTruthSample,
    GyroSample,
    OrientationSample,
    Sample,
    SampleError,
    StateEstimate,
    VisionSample,
    check_finite,
    wrap_angle,
)

__all__ = ["DeadReckoningEstimator", "OracleEstimator", "arc_step"]

# How long dead reckoning keeps its gyro heading track [s]: an encoder interval's
# midpoint is at most half an interval back.
_TRACK_S = 10.0
_TRUTH_FIELDS = ("x_m", "y_m", "theta_rad", "v_mps", "omega_radps", "gyro_bias_radps")


class OracleEstimator:
    """Ground truth as the estimate; zero covariance."""

    name = "oracle"
    wants_truth = True

    def __init__(self, d_star_m: float) -> None:
        self._d_star_m = d_star_m
        self._truth: GroundTruthSample | None = None
        self._history: list[StateEstimate] = []

    def feed(self, sample: Sample | GroundTruthSample) -> None:
        if isinstance(sample, OrientationSample):
            return  # the oracle reads the truth
        if not isinstance(sample, GroundTruthSample | EncoderSample | GyroSample | VisionSample):
            raise SampleError(f"oracle: unknown sample type {type(sample).__name__}")
        if isinstance(sample, GroundTruthSample):
            fields = {n: getattr(sample, n) for n in _TRUTH_FIELDS}
            check_finite("groundtruth", sample.t_s, **fields)
            if self._truth is not None and sample.t_s < self._truth.t_s:
                raise SampleError(
                    f"groundtruth sample at t={sample.t_s:.6f} s is older than the last "
                    f"(t={self._truth.t_s:.6f} s)"
                )
            self._truth = sample
            self._history.append(self._from_truth(sample))

    def _from_truth(self, s: GroundTruthSample) -> StateEstimate:
        return StateEstimate(
            t_s=s.t_s,
            x_m=s.x_m,
            y_m=s.y_m,
            theta_rad=s.theta_rad,
            v_mps=s.v_mps,
            omega_radps=s.omega_radps,
            gyro_bias_radps=s.gyro_bias_radps,
            d_star_m=self._d_star_m,
            P_pose=np.zeros((3, 3)),
        )

    def estimate(self, t_s: float | None = None) -> StateEstimate:
        if self._truth is None:
            return StateEstimate(
                0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, self._d_star_m, np.zeros((3, 3))
            )
        est = self._from_truth(self._truth)
        return _extrapolate(est, t_s)

    def smoothed(self) -> list[StateEstimate]:
        return list(self._history)


class DeadReckoningEstimator:
    """Encoder v plus the raw gyro z, midpoint heading: no filter, no bias compensation.

    The heading is the gyro's rate integrated from 0 at its first sample (trapezoid
    between samples, held at the last rate beyond the newest). An encoder sample (mean
    forward speed v over its interval (t - dt, t], EncoderSample) moves the position
    by v dt along the heading at the interval's midpoint t - dt / 2, (1a)-(1b); its
    omega is not used. The heading drifts with the gyro bias, which is the point.
    """

    name = "deadreckoning"
    wants_truth = False

    def __init__(self, d_star_m: float) -> None:
        self._d_star_m = d_star_m
        self._t_s = 0.0  # newest sample
        self._t_pos = 0.0  # newest encoder sample: the position's time
        self._x = self._y = 0.0
        self._v = 0.0
        self._omega = 0.0  # newest gyro rate
        # (t_s, heading) at the gyro samples of the last _TRACK_S, oldest first
        self._track: deque[tuple[float, float]] = deque()
        self._history: list[StateEstimate] = []

    def feed(self, sample: Sample | GroundTruthSample) -> None:
        if isinstance(sample, GroundTruthSample | VisionSample | OrientationSample):
            return  # dead reckoning integrates the encoder's v and the raw gyro only
        if not isinstance(sample, EncoderSample | GyroSample):
            raise SampleError(f"deadreckoning: unknown sample type {type(sample).__name__}")
        if sample.t_s < self._t_s:
            raise SampleError(
                f"{type(sample).__name__} at t={sample.t_s:.6f} s is older than the last "
                f"sample (t={self._t_s:.6f} s)"
            )
        if isinstance(sample, EncoderSample):
            check_finite("encoder", sample.t_s, v_mps=sample.v_mps, dt_s=sample.dt_s)
            th = self._heading_at(sample.t_s - 0.5 * sample.dt_s)
            self._x += sample.v_mps * sample.dt_s * math.cos(th)  # (1a)
            self._y += sample.v_mps * sample.dt_s * math.sin(th)  # (1b)
            self._t_pos, self._v = sample.t_s, sample.v_mps
        else:
            check_finite("gyro", sample.t_s, omega_radps=sample.omega_radps)
            th = 0.0
            if self._track:  # (1c), trapezoid
                t0, th0 = self._track[-1]
                th = th0 + 0.5 * (self._omega + sample.omega_radps) * (sample.t_s - t0)
            self._track.append((sample.t_s, th))
            self._omega = sample.omega_radps
            while self._track[0][0] < sample.t_s - _TRACK_S:
                self._track.popleft()
        self._t_s = sample.t_s
        self._history.append(self.estimate())

    def _heading_at(self, t_s: float) -> float:
        """The integrated gyro heading at ``t_s`` (unwrapped): interpolated between
        gyro samples, extrapolated with the last rate after the newest, the oldest
        kept value before it (0 before the first gyro sample)."""
        track = self._track
        if not track:
            return 0.0
        t1, th1 = track[-1]
        if t_s >= t1:
            return th1 + self._omega * (t_s - t1)
        for i in range(len(track) - 2, -1, -1):
            t0, th0 = track[i]
            if t0 <= t_s:
                return th0 + (th1 - th0) * (t_s - t0) / (t1 - t0)
            t1, th1 = t0, th0
        return track[0][1]

    def estimate(self, t_s: float | None = None) -> StateEstimate:
        t = self._t_s if t_s is None or t_s <= self._t_s else t_s
        x, y = self._x, self._y
        if t > self._t_pos:  # on at the last speed, the heading at the step's middle
            th_mid = self._heading_at(0.5 * (self._t_pos + t))
            x += self._v * (t - self._t_pos) * math.cos(th_mid)
            y += self._v * (t - self._t_pos) * math.sin(th_mid)
        return StateEstimate(
            t_s=t,
            x_m=x,
            y_m=y,
            theta_rad=wrap_angle(self._heading_at(t)),
            v_mps=self._v,
            omega_radps=self._omega,
            gyro_bias_radps=0.0,
            d_star_m=self._d_star_m,
            P_pose=np.full((3, 3), np.nan),
        )

    def smoothed(self) -> list[StateEstimate]:
        return list(self._history)


def arc_step(
    x_m: float, y_m: float, theta_rad: float, v_mps: float, omega_radps: float, dt_s: float
) -> tuple[float, float, float]:
    """Exact integration of (1a)-(1c) over ``dt_s`` at constant (v, omega)."""
    dtheta = omega_radps * dt_s
    if abs(dtheta) < 1e-9:
        x_m += v_mps * dt_s * math.cos(theta_rad + 0.5 * dtheta)
        y_m += v_mps * dt_s * math.sin(theta_rad + 0.5 * dtheta)
    else:
        r = v_mps / omega_radps
        x_m += r * (math.sin(theta_rad + dtheta) - math.sin(theta_rad))
        y_m -= r * (math.cos(theta_rad + dtheta) - math.cos(theta_rad))
    return x_m, y_m, wrap_angle(theta_rad + dtheta)


def _extrapolate(est: StateEstimate, t_s: float | None) -> StateEstimate:
    if t_s is None or t_s <= est.t_s:
        return est
    x, y, th = arc_step(est.x_m, est.y_m, est.theta_rad, est.v_mps, est.omega_radps, t_s - est.t_s)
    return dataclasses.replace(est, t_s=t_s, x_m=x, y_m=y, theta_rad=th)
