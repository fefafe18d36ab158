"""Synthetic drives with known truth for the absolute-yaw and ZUPT tests: a unicycle
integrated finely, encoders (50 Hz), a yaw-rate gyro (100 Hz) and an absolute-yaw
source (50 Hz) sampled from it with configurable errors."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from graphnav import config as config_mod
from graphnav.core.measurements import (
    EncoderSample,
    GyroSample,
    OrientationSample,
    StateEstimate,
    wrap_angle,
)
from graphnav.estimators.ekf import build_ekf
from graphnav.estimators.smoother import build_smoother
from graphnav.sim.calibration import calibrated_copy

__all__ = ["Drive", "heading_errors", "make_drive", "run_backend"]

Profile = Callable[[float], float]


@dataclass(frozen=True)
class Drive:
    """Samples in time order and the truth (t, x, y, theta) at every fine step."""

    samples: list
    truth: np.ndarray  # (n, 4)

    def truth_at(self, t_s: float) -> np.ndarray:
        i = min(int(round(t_s / (self.truth[1, 0] - self.truth[0, 0]))), len(self.truth) - 1)
        return self.truth[i]


def make_drive(
    duration_s: float,
    v: Profile,
    omega: Profile,
    *,
    gyro_bias_radps: float = 0.0,
    gyro_std_radps: float = 0.0,
    enc_omega_scale: float = 1.0,
    enc_omega_offset_radps: float = 0.0,
    yaw_offset_rad: float | None = None,
    yaw_std_rad: float = 0.0,
    yaw_var_given: bool = True,
    pitch_rad: float = 0.0,
    seed: int = 0,
) -> Drive:
    """A drive of ``duration_s`` whose ground track moves at ``v(t)``, ``omega(t)``:
    the encoders report the body speed v / cos(pitch) (a slope) and scale * omega +
    offset; the gyro omega + bias + noise; the yaw source theta + offset + noise, at
    pitch ``pitch_rad`` (``yaw_offset_rad`` None: no yaw stream)."""
    rng = np.random.default_rng(seed)
    dt = 1e-3
    n = int(round(duration_s / dt)) + 1
    truth = np.zeros((n, 4))
    x = y = th = 0.0
    for i in range(n):
        t = i * dt
        truth[i] = (t, x, y, th)
        w, vv = omega(t + 0.5 * dt), v(t + 0.5 * dt)
        thm = th + 0.5 * w * dt
        x, y, th = x + vv * dt * math.cos(thm), y + vv * dt * math.sin(thm), th + w * dt
    samples: list = []
    body = 1.0 / math.cos(pitch_rad)
    for k in range(1, int(duration_s * 50) + 1):
        t = k / 50
        w_enc = enc_omega_scale * omega(t) + enc_omega_offset_radps
        samples.append(EncoderSample(t, 0, 0, 0.02, v(t) * body, w_enc))
    for k in range(int(duration_s * 100) + 1):
        t = k / 100
        samples.append(GyroSample(t, omega(t) + gyro_bias_radps + gyro_std_radps * rng.normal()))
    if yaw_offset_rad is not None:
        var = yaw_std_rad**2 if yaw_var_given else math.nan
        for k in range(int(duration_s * 50) + 1):
            t = k / 50 + 0.005
            th_t = truth[min(int(round(t / dt)), n - 1), 3]
            yaw = wrap_angle(th_t + yaw_offset_rad + yaw_std_rad * rng.normal())
            samples.append(OrientationSample(t, yaw, 0.0, pitch_rad, var))
    samples.sort(key=lambda s: s.t_s)
    return Drive(samples, truth)


def run_backend(
    backend: str, drive: Drive, overrides: list[tuple[str, object]], every_s: float = 0.5
) -> tuple[object, list[StateEstimate]]:
    """Feed ``drive`` to ``backend`` ("ekf" | "smoother") configured with ``overrides``;
    returns the back-end and its estimate after the first sample at or after each
    multiple of ``every_s``."""
    cfg = config_mod.override_many(config_mod.from_dict({}), overrides)
    calib = calibrated_copy(cfg)
    est = build_ekf(cfg, calib) if backend == "ekf" else build_smoother(cfg, calib)
    out: list[StateEstimate] = []
    next_t = every_s
    for s in drive.samples:
        est.feed(s)
        if s.t_s >= next_t:
            out.append(est.estimate(s.t_s))
            next_t += every_s
    return est, out


def heading_errors(drive: Drive, estimates: list[StateEstimate], offset_rad: float = 0.0):
    """|wrap(theta_hat - theta_true - offset)| at each estimate's time [rad]."""
    return np.array(
        [abs(wrap_angle(e.theta_rad - drive.truth_at(e.t_s)[3] - offset_rad)) for e in estimates]
    )
