"""The stamp lag between an imported log's encoder and gyro streams, from their yaw rates.

Both streams measure the body's yaw rate: the gyro directly, the wheel odometry through
the wheels (a skid-steer's odometry overstates it by its slip, a scale that correlation
ignores). The lag L at which the odometry's yaw rate best correlates with the gyro's,
interpolated at its stamps minus L, is how late the odometry's stamps are relative to
the gyro's: a delay in the odometry's own filter (ros_controllers' diff_drive_controller
averages its velocities over a rolling window) or in its stamping. The same lag applies
to its forward speed, computed from the same wheel readings over the same window.
Identified only when the log's segments agree (:func:`yaw_rate_lag`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from graphnav.core.measurements import EncoderSample, GyroSample

__all__ = ["LAG_SEGMENTS", "LAG_STEP_S", "MAX_LAG_S", "StreamLag", "yaw_rate_lag"]

# The search: lags within +-MAX_LAG_S on a LAG_STEP_S grid, the standard error from the
# spread of the lags of LAG_SEGMENTS equal segments (eight: a standard error from fewer
# than about eight values is itself too uncertain to test against).
MAX_LAG_S = 1.0
LAG_STEP_S = 0.005
LAG_SEGMENTS = 8


class StreamLag(NamedTuple):
    """``lag_s``: the encoder stamps' lag behind the gyro's [s] (negative: the gyro's
    are late); ``se_s``: its standard error over the segments; ``r``: the peak
    correlation; ``identified``: se_s below half the encoder's median interval (the
    stream's own time resolution) and the lag not at the search's edge."""

    lag_s: float
    se_s: float
    r: float
    encoder_dt_s: float
    identified: bool


def _peak(
    t_e: np.ndarray, w_e: np.ndarray, t_g: np.ndarray, w_g: np.ndarray
) -> tuple[float, float]:
    """(lag [s], correlation) maximising corr(w_e, w_g(t_e - lag)) over the grid."""
    lags = np.arange(-MAX_LAG_S, MAX_LAG_S + 0.5 * LAG_STEP_S, LAG_STEP_S)
    best = (0.0, -math.inf)
    for lag in lags:
        g = np.interp(t_e - lag, t_g, w_g)
        if np.std(g) == 0.0 or np.std(w_e) == 0.0:
            continue
        r = float(np.corrcoef(g, w_e)[0, 1])
        if r > best[1]:
            best = (float(lag), r)
    return best


def yaw_rate_lag(encoder: Sequence[EncoderSample], gyro: Sequence[GyroSample]) -> StreamLag | None:
    """The encoder stream's stamp lag behind the gyro's (module docstring); None when
    either stream has fewer than 4 x LAG_SEGMENTS samples or no yaw-rate variation."""
    if len(encoder) < 4 * LAG_SEGMENTS or len(gyro) < 4 * LAG_SEGMENTS:
        return None
    t_e = np.array([s.t_s for s in encoder])
    w_e = np.array([s.omega_radps for s in encoder])
    t_g = np.array([s.t_s for s in gyro])
    w_g = np.array([s.omega_radps for s in gyro])
    lag, r = _peak(t_e, w_e, t_g, w_g)
    if not math.isfinite(r):
        return None
    seg = [
        _peak(t_e[i], w_e[i], t_g, w_g)[0]
        for i in np.array_split(np.arange(t_e.size), LAG_SEGMENTS)
    ]
    se = float(np.std(seg, ddof=1) / math.sqrt(LAG_SEGMENTS))
    dt = float(np.median(np.diff(t_e)))
    inside = abs(lag) < MAX_LAG_S - LAG_STEP_S
    return StreamLag(lag, se, r, dt, bool(inside and se < 0.5 * dt))
