"""Recent true poses of the simulated robot, for rendering past instants.

A rolling-shutter row or a sub-interval of the exposure is imaged BEFORE the frame's
tick time (the tick is the end of the readout of the last row, graphnav.sim.render.camera),
so the renderer needs the pose at past times. :class:`graphnav.sim.world.World` appends
the pose after every integration piece (<= 1 / robot.integration_rate_hz = 2.5 ms) and
:meth:`PoseHistory.pose_at` interpolates linearly between them: the pieces are exact
arcs, and the chord error over 2.5 ms at 0.75 m/s and 1.5 rad/s is
v dt (omega dt) / 8 < 1e-6 m. Times before the first entry give the first pose (the
robot is at rest before t = 0); heading is unwrapped (continuous from entry to entry)
before interpolation.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "PoseHistory",
]

_CAPACITY = 256  # entries of the buffer before it is compacted (~0.6 s at 2.5 ms)


class PoseHistory:
    """(t_s, x_m, y_m, theta_rad) entries kept for ``keep_s`` seconds.

    The entries live in one (4, capacity) array, the heading stored unwrapped as it is
    appended (theta_k = theta_{k-1} + remainder(raw - theta_{k-1}, 2 pi)), so a look-up
    interpolates on array views without building anything; the kept entries are
    [lo, hi), moved to the front when the buffer is full.
    """

    def __init__(self, keep_s: float) -> None:
        self.keep_s = float(keep_s)
        self._buf = np.empty((4, _CAPACITY))
        self._lo = 0
        self._hi = 0
        # (t, unwrapped theta) of the newest entry and of the one before it, as Python
        # floats: append reads them without indexing the buffer
        self._last: tuple[float, float] = (math.nan, math.nan)
        self._before: tuple[float, float] = (math.nan, math.nan)

    def append(self, t_s: float, x_m: float, y_m: float, theta_rad: float) -> None:
        """Add the pose at ``t_s`` [s] (at or after the newest entry; at the same instant
        it replaces that entry)."""
        buf, lo, hi = self._buf, self._lo, self._hi
        last = self._last
        if hi > lo and t_s <= last[0]:
            hi -= 1  # same instant (a zero-length piece): keep the newest pose
            last = self._before
        if hi > lo:
            prev = last[1]
            theta_rad = prev + math.remainder(theta_rad - prev, 2.0 * math.pi)
        if hi == buf.shape[1]:  # full: move the kept entries to the front
            buf[:, : hi - lo] = buf[:, lo:hi]
            lo, hi = 0, hi - lo
        buf[:, hi] = (t_s, x_m, y_m, theta_rad)
        self._before, self._last = last, (t_s, theta_rad)
        hi += 1
        t_keep = t_s - self.keep_s
        while hi - lo > 2 and buf[0, lo + 1] < t_keep:
            lo += 1
        self._lo, self._hi = lo, hi

    def pose_at(self, t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(x, y, theta) arrays at the times ``t_s`` (clamped to the kept interval)."""
        t = np.asarray(t_s, dtype=float)
        lo, hi = self._lo, self._hi
        if hi - lo == 1:
            _, x, y, th = self._buf[:, lo]
            return np.full(t.shape, x), np.full(t.shape, y), np.full(t.shape, th)
        ts, xs, ys, ths = self._buf[:, lo:hi]
        return np.interp(t, ts, xs), np.interp(t, ts, ys), np.interp(t, ts, ths)
