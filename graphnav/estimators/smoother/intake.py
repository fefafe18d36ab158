"""The smoother's sample intake: what :meth:`Smoother.feed` does with a sample before
a keyframe update (a mixin of :class:`graphnav.estimators.smoother.smoother.Smoother`, whose
``__init__`` holds the state).

The stamp offsets and the held vision samples, the out-of-order and late samples,
and the keyframe triggers ("Keyframing" in the docstring of
graphnav/estimators/smoother/smoother.py).
"""

from __future__ import annotations

import contextlib
import dataclasses
import math

from graphnav.core.measurements import (
    EncoderSample,
    GyroSample,
    Sample,
    SampleError,
    VisionSample,
    as_current,
    stream_name,
)
from graphnav.estimators.noise import scaled_encoder
from graphnav.estimators.smoother import samples
from graphnav.estimators.smoother.keyframe import SAME_TIME_S
from graphnav.estimators.smoother.keys import pose_key, velocity_key

__all__ = ["IntakeMixin"]

# Longest hold of a vision sample for the odometry to pass its time (stamp_offsets):
# the realistic lab's odometry stamp offsets (9-12 ms) plus a 50 Hz encoder period, x3.
_HOLD_MAX_S = 0.1


class IntakeMixin:
    """:meth:`feed` and its paths (Smoother's state, Smoother's :meth:`_update`)."""

    # ------------------------------------------------------------------ protocol

    def feed(self, sample: Sample) -> None:
        """Consume one sample.

        Raises SampleError (state unchanged) for a non-finite sample, an implausible
        one (an odometry speed beyond 10 m/s or 100
        rad/s, a vision velocity beyond 100 1/s or 100 rad/s:
        graphnav.estimators.smoother.samples), or one older than the newest by more
        than [estimator] out_of_order_horizon_s (reason counted in ``rejected``).
        A sample more than max_gap_s after the newest restarts the window from the
        last estimate first (:meth:`_restart_after_gap`, counted in ``gap_restarts``).
        If a GTSAM update fails (IndeterminateSystemException), the window is
        re-initialised from its last estimate (:meth:`_reset_window`, counted in
        ``resets``); SmootherError (one line naming the time) if that fails too.
        A late vision sample (older than the newest sample) is counted in
        ``late_vision`` and, by [estimator.smoother] late_vision, inserted at its
        capture time ("insert", :meth:`_insert_late_vision`) or applied as if current
        at the newest time ("as_current", graphnav.core.measurements.as_current, the
        paper's behaviour). A late encoder / gyro sample is added to the pending samples
        of the next keyframe if it is newer than the newest keyframe, else rejected
        (reason "<stream>_before_newest_keyframe"): a keyframe's odometry factors are
        final once made. A vision part that [estimator.fuse] vision does not fuse is
        taken as invalid (samples.fused_vision).
        """
        if not isinstance(sample, EncoderSample | GyroSample | VisionSample):
            samples.validate(sample, None)  # raises SampleError naming the type
        if self._message_counts is not None:
            self._message_counts.add(sample)
        if isinstance(sample, EncoderSample):
            sample = scaled_encoder(self.sensors, sample)
        if isinstance(sample, VisionSample):
            sample = samples.fused_vision(sample, self.sensors.vision)
        if not self._stamp_offsets:  # every stream on its own clock (the default)
            return self._feed_checked(sample)
        shift = self._stamp_offsets.get(type(sample), 0.0)
        if shift:
            sample = dataclasses.replace(sample, t_s=sample.t_s - shift)
            if isinstance(sample, VisionSample):
                sample = dataclasses.replace(sample, anchor_t_s=sample.anchor_t_s - shift)
        # On the capture clock an odometry sample can arrive after a vision sample of a
        # later time (its stamp offset is larger): a vision sample is held until every
        # odometry stream seen has passed its time (or _HOLD_MAX_S), so that its keyframe
        # gets all the odometry before it (else rejected "before the newest keyframe").
        if isinstance(sample, VisionSample):
            samples.validate(sample, None)
            self._held.append(sample)
            self._held.sort(key=lambda v: v.t_s)
        else:
            self._feed_odometry(sample)
        self._release_held()

    def _feed_odometry(self, sample: EncoderSample | GyroSample) -> None:
        """An odometry sample on the capture clock, through the reorder buffer
        (graphnav/estimators/reorder.py) when the odometry offsets differ; the first
        SampleError of the samples it releases is raised after all are fed."""
        if not math.isfinite(sample.t_s):
            return self._feed_checked(sample)  # raises SampleError naming the field
        ready = [sample] if self._reorder is None else self._reorder.push(sample)
        error: SampleError | None = None
        for s in ready:
            try:
                self._feed_checked(s)
            except SampleError as exc:
                error = error or exc
                continue
            key = "encoder" if isinstance(s, EncoderSample) else "gyro"
            self._odometry_newest[key] = max(self._odometry_newest.get(key, -math.inf), s.t_s)
        if error is not None:
            raise error

    def _release_held(self) -> None:
        """Feed the held vision samples whose time every odometry stream has passed."""
        while self._held:
            s = self._held[0]
            newest = max(self._odometry_newest.values(), default=math.inf)
            ready = all(t >= s.t_s for t in self._odometry_newest.values())
            if not ready and newest - s.t_s <= _HOLD_MAX_S:
                return
            self._held.pop(0)
            with contextlib.suppress(SampleError):  # counted in ``rejected`` by _reject
                self._feed_checked(s)

    def _feed_checked(self, sample: Sample) -> None:
        """:meth:`feed` after the stamp offsets."""
        newest = self._last_t
        if newest is None or sample.t_s >= newest:
            samples.validate(sample, newest)
            gap = self._sp.max_gap_s
            if self._kf_t and newest is not None and 0.0 < gap < sample.t_s - newest:
                self._restart_after_gap(sample.t_s)
            return self._feed_in_order(sample)
        samples.validate(sample, None)  # finite fields; the order is handled here
        stream = stream_name(sample)
        age = newest - sample.t_s
        horizon = self._cfg.estimator.out_of_order_horizon_s
        if age > horizon:
            self._reject(
                f"{stream}_older_than_horizon",
                f"{stream} sample at t={sample.t_s:.6f} s is out of order: {age:.3g} s older "
                f"than the "
                f"newest (t={newest:.6f} s), more than out_of_order_horizon_s = {horizon:g} s",
            )
        if isinstance(sample, VisionSample):
            self.late_vision.add(age)
            if self._sp.late_vision == "as_current" or not self._kf_t:
                return self._feed_in_order(as_current(sample, newest))
            self._last_vision_arrival_t = newest
            return self._insert_late_vision(sample)
        if self._kf_t and sample.t_s <= self._kf_t[-1]:
            self._reject(
                f"{stream}_before_newest_keyframe",
                f"{stream} sample at t={sample.t_s:.6f} s is out of order: older than the "
                f"newest keyframe "
                f"(t={self._kf_t[-1]:.6f} s), whose odometry factors are final",
            )
        self.out_of_order[stream] = self.out_of_order.get(stream, 0) + 1
        if isinstance(sample, EncoderSample):
            self._pending_enc.append(sample)
        else:
            self._pending_gyro.append(sample)

    def _reject(self, reason: str, message: str) -> None:
        """Count ``reason`` and raise SampleError(message) (the state is unchanged)."""
        self.rejected[reason] = self.rejected.get(reason, 0) + 1
        raise SampleError(message)

    def _insert_late_vision(self, s: VisionSample) -> None:
        """A late vision sample at its capture time ``s.t_s`` (< the newest sample):
        after the newest keyframe (by >= min_keyframe_interval_s) a new keyframe there,
        with the pending odometry up to it (the rest stays pending); otherwise on the
        nearest live keyframe, moved to its time with that keyframe's twist
        (samples.shift_to_keyframe, second-order error (twist error) x dt)."""
        t = s.t_s
        self._last_vision_t = max(self._last_vision_t, t)
        self._last_vision_ok = s.pose_valid or s.velocity_valid
        if t - self._kf_t[-1] >= self._sp.min_keyframe_interval_s:
            self._update(t, len(self._kf_t), s)
            return
        j = min(range(len(self._kf_t)), key=lambda i: abs(self._kf_t[i] - t))
        if pose_key(j) not in self._stamps or velocity_key(j) not in self._stamps:
            self._reject(
                "vision_keyframe_left_window",
                f"vision sample at t={t:.6f} s: its nearest keyframe (t={self._kf_t[j]:.6f} s)"
                " has left the window",
            )
        self.vision_attached += 1
        self._update(t, None, s, k_target=j)

    def _feed_in_order(self, sample: Sample) -> None:
        """A sample not older than the newest one (the in-order path)."""
        t = sample.t_s
        self._last_t = t
        if isinstance(sample, VisionSample):
            self._last_vision_t = t
            self._last_vision_arrival_t = t
            self._last_vision_ok = sample.pose_valid or sample.velocity_valid
            if self._kf_t and t - self._kf_t[-1] < self._sp.min_keyframe_interval_s:
                self._update(t, None, sample)  # vision factors on the existing keyframe
            else:
                self._update(t, len(self._kf_t), sample)
            return
        if isinstance(sample, EncoderSample):
            self._pending_enc.append(sample)
        else:
            self._pending_gyro.append(sample)
        if not self._kf_t:
            self._update(t, 0, None)
        elif (
            t - self._kf_t[-1] >= self._kf_period_s - SAME_TIME_S
            and t - self._last_vision_arrival_t > self._vision_gap_s
        ):
            self._update(t, len(self._kf_t), None)
