"""Samples at the smoother's boundary: validation, and moving a late frame onto a
keyframe. Pure functions (no smoother state)."""

from __future__ import annotations

import dataclasses

import gtsam
import numpy as np

from graphnav.core.measurements import (
    MAX_ABS_TIME_S,
    MAX_ABS_VALUE,
    EncoderSample,
    GyroSample,
    Sample,
    SampleError,
    VisionSample,
    check_finite,
)

# Plausibility bounds of the smoother's boundary, beyond the finite-and-1e6 check of
# graphnav.core.measurements.check_finite. Found by the slow fuzz profile
# (tests/estimators/test_fuzz_backends.py, test_fuzz_backend_long): with d* estimated, a "valid"
# velocity of |v/d*| ~ 2000 1/s drives the depth variable and the twist to a system GTSAM
# cannot solve (IndeterminateSystem, or exp overflow of the depth), and so does a gyro
# rate of 82477 rad/s. Neither is a measurement: the bounds are far outside any indoor
# robot, so no real sample meets them.
# |v/d*| <= 100 1/s: 10 m/s (beyond any indoor wheeled robot; default.toml's Pioneer
# 3-DX is limited to v_max_mps = 0.75) under a ceiling 0.1 m above the camera.
MAX_VISION_V_OVER_D_PER_S = 100.0
# |omega| <= 100 rad/s: 16 turns per second, 67x default.toml's omega_max_radps = 1.5
# and above the +-2000 deg/s = 35 rad/s top range of consumer MEMS gyros (e.g. the
# InvenSense MPU-6050 datasheet's largest full-scale setting).
MAX_VISION_OMEGA_RADPS = 100.0
# The same bounds for the odometry: |v| <= 10 m/s (encoder) and |omega| <= 100 rad/s
# (encoder, gyro: a MEMS gyro cannot report more than its full scale, 35 rad/s at most).
MAX_ODOMETRY_V_MPS = 10.0
MAX_ODOMETRY_OMEGA_RADPS = MAX_VISION_OMEGA_RADPS


def _bound(stream: str, t_s: float, name: str, value: float, limit: float, unit: str) -> None:
    """SampleError naming the field when |value| > limit (a finite value: not a motion)."""
    if not -limit <= value <= limit:
        raise SampleError(
            f"{stream} sample at t={t_s:.6f} s: {name} = {value:.4g} {unit} is beyond "
            f"+-{limit:g} {unit} (not a robot's motion)"
        )


def stream_name(s: Sample) -> str:
    """ "encoder" | "gyro" | "vision" (counter and message names)."""
    if isinstance(s, EncoderSample):
        return "encoder"
    if isinstance(s, GyroSample):
        return "gyro"
    return "vision"


def _plain(t_s: float, *values: float) -> bool:
    """True if ``t_s`` and ``values`` are plain floats within check_finite's bounds,
    i.e. check_finite would pass them: its fast path without its keyword dict and
    generator (issue 16: ~6 odometry samples per camera frame). False: let
    check_finite decide (and name the field)."""
    if type(t_s) is not float or not -MAX_ABS_TIME_S <= t_s <= MAX_ABS_TIME_S:
        return False
    for v in values:
        if type(v) is not float or not -MAX_ABS_VALUE <= v <= MAX_ABS_VALUE:
            return False
    return True


def validate(s: Sample, last_t_s: float | None, max_gap_s: float = 0.0) -> None:
    """Raise SampleError naming stream and time for a non-finite field (vision: only the
    fields flagged valid), a non-positive encoder dt, a valid vision velocity beyond
    :data:`MAX_VISION_V_OVER_D_PER_S` / :data:`MAX_VISION_OMEGA_RADPS`, an odometry speed
    beyond :data:`MAX_ODOMETRY_V_MPS` / :data:`MAX_ODOMETRY_OMEGA_RADPS`, an unknown type, a sample
    older than ``last_t_s`` (samples must come in non-decreasing time order), or one more
    than ``max_gap_s`` (> 0) after ``last_t_s``."""
    if isinstance(s, EncoderSample):
        stream = "encoder"
        if not _plain(s.t_s, s.v_mps, s.omega_radps, s.dt_s):
            check_finite(stream, s.t_s, v_mps=s.v_mps, omega_radps=s.omega_radps, dt_s=s.dt_s)
        if s.dt_s <= 0.0:
            raise SampleError(f"encoder sample at t={s.t_s:.6f} s: dt_s = {s.dt_s} must be > 0")
        _bound(stream, s.t_s, "v_mps", s.v_mps, MAX_ODOMETRY_V_MPS, "m/s")
        _bound(stream, s.t_s, "omega_radps", s.omega_radps, MAX_ODOMETRY_OMEGA_RADPS, "rad/s")
    elif isinstance(s, GyroSample):
        stream = "gyro"
        if not _plain(s.t_s, s.omega_radps):
            check_finite(stream, s.t_s, omega_radps=s.omega_radps)
        _bound(stream, s.t_s, "omega_radps", s.omega_radps, MAX_ODOMETRY_OMEGA_RADPS, "rad/s")
    elif isinstance(s, VisionSample):
        stream = "vision"
        check_finite(stream, s.t_s)
        if s.pose_valid:
            check_finite(
                stream,
                s.t_s,
                anchor_t_s=s.anchor_t_s,
                rel_x_over_d=s.rel_x_over_d,
                rel_y_over_d=s.rel_y_over_d,
                rel_theta_rad=s.rel_theta_rad,
                world_x_over_d=s.world_x_over_d,
                world_y_over_d=s.world_y_over_d,
                world_theta_rad=s.world_theta_rad,
            )
        if s.velocity_valid:
            check_finite(stream, s.t_s, omega_radps=s.omega_radps, v_over_d_per_s=s.v_over_d_per_s)
            v_d, limit = s.v_over_d_per_s, MAX_VISION_V_OVER_D_PER_S
            _bound(stream, s.t_s, "v_over_d_per_s", v_d, limit, "1/s")
            _bound(stream, s.t_s, "omega_radps", s.omega_radps, MAX_VISION_OMEGA_RADPS, "rad/s")
    else:
        raise SampleError(f"smoother: unknown sample type {type(s).__name__}")
    if last_t_s is not None and s.t_s < last_t_s:
        raise SampleError(
            f"{stream} sample at t={s.t_s:.6f} s is out of order "
            f"(last sample at t={last_t_s:.6f} s)"
        )
    if max_gap_s > 0 and last_t_s is not None and s.t_s - last_t_s > max_gap_s:
        raise SampleError(
            f"{stream} sample at t={s.t_s:.6f} s is {s.t_s - last_t_s:.3g} s after the last "
            f"(t={last_t_s:.6f} s), more than max_gap_s = {max_gap_s:g} s (a clock jump?)"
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
