"""Absolute yaw and zero-velocity updates in the smoother (a mixin of
:class:`graphnav.estimators.smoother.smoother.Smoother`, first in its bases, so that its
``feed``, ``estimate``, ``smoothed``, ``_new_keyframe`` and ``extra_metrics`` wrap the
other mixins'; ``_absolute_init`` is called from ``Smoother.__init__``).

* An OrientationSample is ignored and counted with [estimator.orientation] off. On, the
  first sets the reference offset (absolute_yaw.py); each later one waits for the next
  keyframe k (t_k >= its time) and becomes a yaw factor on (x_k, v_k) (yaw_factor.py),
  through the Mahalanobis gate when it is on. With ``project_speed_by_pitch`` each
  encoder speed is multiplied by cos(pitch) of the newest orientation sample.
* [estimator.zupt]: every accepted encoder sample moves the standstill detector
  (zupt.py); a keyframe made at standstill gets the zero-velocity prior.
* ``start_at_first_yaw``: ``estimate`` and ``smoothed`` are reported rotated by the
  offset. Design: docs/design/absolute_heading.md.
"""

from __future__ import annotations

import dataclasses
import math

import gtsam

from graphnav.core.measurements import (
    EncoderSample,
    GyroSample,
    OrientationSample,
    Sample,
    StateEstimate,
)
from graphnav.estimators import absolute_yaw as ay
from graphnav.estimators import zupt
from graphnav.estimators.smoother import samples
from graphnav.estimators.smoother.keyframe import SAME_TIME_S
from graphnav.estimators.smoother.keys import pose_key, velocity_key
from graphnav.estimators.smoother.yaw_factor import yaw_factor, zero_velocity_prior

__all__ = ["AbsoluteMixin"]


class AbsoluteMixin:
    """Absolute yaw and ZUPT for the smoother (module docstring)."""

    def _absolute_init(self, cfg) -> None:
        """The state of this mixin, from [estimator.orientation] and [estimator.zupt]."""
        self._orient = cfg.estimator.orientation
        self._zupt = cfg.estimator.zupt
        k = self._orient.yaw_rejection_threshold
        self._yaw_k = k if k > 0.0 else math.inf
        self._yaw = ay.YAW_START
        self._yaw_received = 0
        self._yaw_ignored = 0
        self._pending_yaw: list[tuple[float, float, float]] = []  # (t_s, theta, var)
        self._pitch_rad = 0.0  # of the newest orientation sample
        self._standstill = zupt.MOVING
        self.zupt_updates = 0  # keyframes with the zero-velocity prior

    # ------------------------------------------------------------------ protocol

    def feed(self, sample: Sample | OrientationSample) -> None:
        """An orientation sample here; an encoder sample through the pitch projection
        and the standstill detector (undone if the smoother rejects it); then the
        smoother's feed (graphnav.estimators.smoother.intake)."""
        if isinstance(sample, OrientationSample):
            return self._feed_orientation(sample)
        if not isinstance(sample, EncoderSample):
            return super().feed(sample)
        if self._orient.enabled and self._orient.project_speed_by_pitch:
            sample = ay.project_speed(sample, self._pitch_rad)
        before = self._standstill
        if self._zupt.enabled:
            shift = self._stamp_offsets.get(EncoderSample, 0.0)
            at = dataclasses.replace(sample, t_s=sample.t_s - shift) if shift else sample
            self._standstill = zupt.standstill_after(before, at, self._zupt)
        try:
            super().feed(sample)
        except Exception:
            self._standstill = before
            raise

    def estimate(self, t_s: float | None = None) -> StateEstimate:
        """The smoother's estimate in the reported frame (``start_at_first_yaw``)."""
        return ay.rotate_estimate(super().estimate(t_s), self._yaw_angle())

    def smoothed(self) -> list[StateEstimate]:
        """The smoothed keyframes in the reported frame (``start_at_first_yaw``)."""
        angle = self._yaw_angle()
        return [ay.rotate_estimate(e, angle) for e in super().smoothed()]

    def extra_metrics(self) -> dict:
        """The smoother's metrics plus ``absolute_yaw`` and ``zupt`` (one update: one
        keyframe with the zero-velocity prior)."""
        out = super().extra_metrics()
        out["absolute_yaw"] = ay.yaw_metrics(
            self._orient, self._yaw, self._yaw_received, self._yaw_ignored
        )
        out["zupt"] = zupt.zupt_metrics(self._zupt, self.zupt_updates, "keyframe")
        return out

    # ------------------------------------------------------------------ internals

    def _yaw_angle(self) -> float:
        return ay.output_angle(self._orient, self._yaw)

    def _feed_orientation(self, s: OrientationSample) -> None:
        """Count, validate, place at the gyro's capture time (one IMU message), then
        set the offset or hold the sample for the next keyframe; one older than the
        newest keyframe is rejected (its keyframe's factors are final)."""
        samples.validate(s, None)
        self._yaw_received += 1
        if not self._orient.enabled:
            self._yaw_ignored += 1
            return
        t = s.t_s - self._stamp_offsets.get(GyroSample, 0.0)
        if self._kf_t and t < self._kf_t[-1] - SAME_TIME_S:
            self._reject(
                "orientation_before_newest_keyframe",
                f"orientation sample at t={t:.6f} s is older than the newest keyframe "
                f"(t={self._kf_t[-1]:.6f} s), whose factors are final",
            )
        self._pitch_rad = s.pitch_rad
        if self._yaw.offset_rad is None:
            t_kf = self._kf_t[-1] if self._kf_t else t
            theta_hat = self._pose.theta() + float(self._twist[2]) * (t - t_kf)
            offset = ay.reference_offset(s.yaw_rad, theta_hat)
            self._yaw = self._yaw._replace(offset_rad=offset)
            return
        z = ay.measured_theta(s, self._yaw.offset_rad)
        self._pending_yaw.append((t, z, ay.yaw_variance(s, self._orient.yaw_std_floor_rad)))

    def _new_keyframe(
        self,
        t: float,
        k: int,
        graph: gtsam.NonlinearFactorGraph,
        values: gtsam.Values,
        stamps: dict[int, float],
    ) -> None:
        """The keyframe's own factors, then the held yaw samples up to ``t`` as yaw
        factors (gated against the initial guess) and, at standstill, the prior v_k = 0."""
        super()._new_keyframe(t, k, graph, values, stamps)
        xk, vk = pose_key(k), velocity_key(k)
        if self._pending_yaw:
            due = [y for y in self._pending_yaw if y[0] <= t + SAME_TIME_S]
            self._pending_yaw = [y for y in self._pending_yaw if y[0] > t + SAME_TIME_S]
            theta0 = values.atPose2(xk).theta()
            omega0 = float(values.atVector(vk)[2])
            var_prev = self._theta_variance(k) if due and self._yaw_k != math.inf else 0.0
            for t_s, z, var in due:
                self._add_yaw(graph, xk, vk, t - t_s, z, var, theta0, omega0, var_prev)
        if self._zupt.enabled and zupt.at_standstill(self._standstill, t, self._zupt):
            prior = zero_velocity_prior(vk, self._zupt.v_std_mps, self._zupt.omega_std_radps)
            self._add(graph, prior, "prior", (vk,))
            self.zupt_updates += 1

    def _add_yaw(self, graph, xk, vk, dt, z, var, theta0, omega0, var_prev) -> None:
        """One yaw factor, unless the gate (on) rejects it: innovation against the
        keyframe's initial guess, S = var(theta_{k-1}) + var (counted)."""
        y = self._yaw
        if self._yaw_k != math.inf:
            passes = ay.gate_passes(z - (theta0 - omega0 * dt), var_prev + var, self._yaw_k)
            self._yaw = y = y._replace(tested=y.tested + 1, rejected=y.rejected + (not passes))
            if not passes:
                return
        self._add(graph, yaw_factor(xk, vk, z, dt, math.sqrt(var)), "yaw", (xk, vk))
        self._yaw = y._replace(used=y.used + 1)

    def _theta_variance(self, k: int) -> float:
        """var(theta) of keyframe k - 1's marginal [rad^2] (the start-up prior's for
        k = 0, or when GTSAM cannot marginalise)."""
        start = self._sp.initial_pose_std_rad**2
        if k == 0 or not isinstance(self._fls, gtsam.IncrementalFixedLagSmoother):
            return start
        try:
            return float(self._fls.marginalCovariance(pose_key(k - 1))[2, 2])
        except RuntimeError:
            return start
