"""Samples at the smoother's boundary: the order checks after the shared validation
(:func:`graphnav.core.measurements.validate_sample`), and moving a late frame onto a
keyframe. Pure functions (no smoother state)."""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

import gtsam
import numpy as np

from graphnav.core.measurements import (
    Sample,
    SampleError,
    VisionSample,
    stream_name,
    validate_sample,
)

if TYPE_CHECKING:
    from graphnav.estimators.noise import VisionModel

__all__ = ["fused_vision", "shift_to_keyframe", "validate"]


def validate(s: Sample, last_t_s: float | None, max_gap_s: float = 0.0) -> None:
    """:func:`~graphnav.core.measurements.validate_sample`, then raise SampleError
    naming stream and time for a sample older than ``last_t_s`` (samples must come in
    non-decreasing time order) or more than ``max_gap_s`` (> 0) after it."""
    validate_sample(s)
    if last_t_s is None:
        return
    if s.t_s < last_t_s:
        raise SampleError(
            f"{stream_name(s)} sample at t={s.t_s:.6f} s is out of order "
            f"(last sample at t={last_t_s:.6f} s)"
        )
    if max_gap_s > 0 and s.t_s - last_t_s > max_gap_s:
        raise SampleError(
            f"{stream_name(s)} sample at t={s.t_s:.6f} s is {s.t_s - last_t_s:.3g} s after "
            f"the last (t={last_t_s:.6f} s), more than max_gap_s = {max_gap_s:g} s "
            "(a clock jump?)"
        )


def shift_to_keyframe(
    s: VisionSample, dt_s: float, twist: np.ndarray, d_star_m: float
) -> VisionSample:
    """A vision sample ``dt_s`` (< min_keyframe_interval_s; < 0: before it, a late
    sample attached to a keyframe, Smoother._insert_late_vision) after a keyframe,
    moved back to the keyframe's time with the newest twist estimate ``twist``
    ([v_x, v_y, omega], robot frame).

    Two keyframes a few ms apart make the motion prior's information ~1/dt^3 and the
    system numerically indeterminate (seen with camera dropouts + jitter, when a timer
    keyframe precedes a late frame). Instead the frame's poses (rel_* and world_*) are
    mapped back: X(t_kf) = X(t_vis) Exp(-V dt) (the WNOA mean), converted with the
    current d* estimate ``d_star_m``; velocities are kept (they change by O(accel dt)).
    The error is second order: (twist error) x dt.
    """
    if dt_s == 0.0 or not s.pose_valid:
        return s
    d = d_star_m
    back = gtsam.Pose2.Expmap(-np.asarray(twist, dtype=float) * dt_s)

    def shift(x_over_d: float, y_over_d: float, th: float) -> tuple[float, float, float]:
        p = gtsam.Pose2(x_over_d * d, y_over_d * d, th).compose(back)
        return p.x() / d, p.y() / d, p.theta()

    rx, ry, rth = shift(s.rel_x_over_d, s.rel_y_over_d, s.rel_theta_rad)
    wx, wy, wth = shift(s.world_x_over_d, s.world_y_over_d, s.world_theta_rad)
    return dataclasses.replace(
        s,
        rel_x_over_d=rx,
        rel_y_over_d=ry,
        rel_theta_rad=rth,
        world_x_over_d=wx,
        world_y_over_d=wy,
        world_theta_rad=wth,
    )


def fused_vision(s: VisionSample, model: VisionModel) -> VisionSample:
    """``s`` with the parts that the sensor model does not fuse ([estimator.fuse]
    vision) marked invalid, so that no factor is made of them (``s`` itself when
    both are fused)."""
    pose = s.pose_valid and model.fuse_pose
    velocity = s.velocity_valid and model.fuse_velocity
    if (pose, velocity) == (s.pose_valid, s.velocity_valid):
        return s
    return dataclasses.replace(s, pose_valid=pose, velocity_valid=velocity)
