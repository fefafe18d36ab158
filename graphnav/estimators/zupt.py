"""Zero-velocity updates (OpenVINS's ZUPT) for both back-ends: the encoders' standstill
detector and the EKF's zero-velocity rows. Pure functions over immutable state.

Standstill: every encoder sample since ``standstill_s`` ago has |v| < v_threshold and
|omega| < omega_threshold ([estimator.zupt]), and the newest one is recent (at most two
of its intervals old). During standstill the body twist is observed as zero with tight
stds, so the gyro reading omega_g = omega + b (erratum 8) then measures the bias b: in
the EKF two rows (omega = 0, v = 0) before each gyro row, in the smoother a prior
v_k = 0 on each keyframe's twist (graphnav/estimators/smoother/yaw_factor.py). Why and
the figures' sources: docs/design/absolute_heading.md "Zero-velocity updates".
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ekf_reference.model import Row, V, W
from graphnav.config.absolute import ZuptParams
from graphnav.core.measurements import EncoderSample

__all__ = ["MOVING", "Standstill", "at_standstill", "standstill_after", "zupt_metrics", "zupt_rows"]


class Standstill(NamedTuple):
    """The detector's state: ``since_s`` the start of the current run of still encoder
    samples (the interval start of its first; None: moving), ``last_s`` / ``last_dt_s``
    the newest encoder sample's time and interval [s]."""

    since_s: float | None
    last_s: float
    last_dt_s: float


MOVING = Standstill(None, -math.inf, 0.0)


def standstill_after(state: Standstill, enc: EncoderSample, params: ZuptParams) -> Standstill:
    """The detector after the encoder sample ``enc``: a still sample (|v_mps| and
    |omega_radps| below the thresholds) extends or starts a run, any other ends it."""
    still = abs(enc.v_mps) < params.v_threshold_mps and (
        abs(enc.omega_radps) < params.omega_threshold_radps
    )
    if not still:
        return Standstill(None, enc.t_s, enc.dt_s)
    since = state.since_s if state.since_s is not None else enc.t_s - enc.dt_s
    return Standstill(since, enc.t_s, enc.dt_s)


def at_standstill(state: Standstill, t_s: float, params: ZuptParams) -> bool:
    """Whether the robot stands still at ``t_s``: a still run at least ``standstill_s``
    long, whose newest sample is at most two of its intervals before ``t_s``."""
    return (
        state.since_s is not None
        and t_s - state.since_s >= params.standstill_s
        and t_s - state.last_s <= 2.0 * state.last_dt_s
    )


def zupt_rows(x: np.ndarray, params: ZuptParams) -> list[Row]:
    """The EKF's zero-velocity rows (graphnav's, not the paper's): omega_z = 0 and
    v_x = 0 observed with the stds ``omega_std_radps`` and ``v_std_mps``."""
    return [
        Row("zupt_omega", 0.0, float(x[W]), ((W, 1.0),), params.omega_std_radps**2),
        Row("zupt_v", 0.0, float(x[V]), ((V, 1.0),), params.v_std_mps**2),
    ]


def zupt_metrics(params: ZuptParams, updates: int, per: str) -> dict[str, object]:
    """metrics.json's ``zupt``: enabled, the number of updates and what one is (``per``:
    "gyro sample" in the EKF, "keyframe" in the smoother)."""
    return {"enabled": params.enabled, "updates": updates, "update_per": per}
