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

_CAPACITY = 256  # entries dropped before the lists are compacted (~0.6 s at 2.5 ms)


class PoseHistory:
    """(t_s, x_m, y_m, theta_rad) entries kept for ``keep_s`` seconds.

    The entries live in four lists of Python floats (an append is four list appends, no
    array write), the heading stored unwrapped as it is appended (theta_k = theta_{k-1}
    + remainder(raw - theta_{k-1}, 2 pi)); the kept entries are [lo, len), and the
    dropped ones are deleted once there are ``_CAPACITY`` of them. A look-up builds the
    arrays of the kept entries and interpolates on them.
    """

    def __init__(self, keep_s: float) -> None:
        self.keep_s = float(keep_s)
        self._t: list[float] = []
        self._x: list[float] = []
        self._y: list[float] = []
        self._th: list[float] = []
        self._lo = 0

    def append(self, t_s: float, x_m: float, y_m: float, theta_rad: float) -> None:
        """Add the pose at ``t_s`` [s] (at or after the newest entry; at the same instant
        it replaces that entry)."""
        ts, xs, ys, ths, lo = self._t, self._x, self._y, self._th, self._lo
        n = len(ts)
        if n > lo and t_s <= ts[-1]:
            n -= 1  # same instant (a zero-length piece): keep the newest pose
            ts.pop()
            xs.pop()
            ys.pop()
            ths.pop()
        if n > lo:
            prev = ths[-1]
            theta_rad = prev + math.remainder(theta_rad - prev, 2.0 * math.pi)
        ts.append(t_s)
        xs.append(x_m)
        ys.append(y_m)
        ths.append(theta_rad)
        n += 1
        t_keep = t_s - self.keep_s
        while n - lo > 2 and ts[lo + 1] < t_keep:
            lo += 1
        if lo >= _CAPACITY:
            del ts[:lo], xs[:lo], ys[:lo], ths[:lo]
            lo = 0
        self._lo = lo

    def pose_at(self, t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(x, y, theta) arrays at the times ``t_s`` (clamped to the kept interval)."""
        t = np.asarray(t_s, dtype=float)
        lo = self._lo
        if len(self._t) - lo == 1:
            x, y, th = self._x[lo], self._y[lo], self._th[lo]
            return np.full(t.shape, x), np.full(t.shape, y), np.full(t.shape, th)
        ts = np.array(self._t[lo:])
        return (
            np.interp(t, ts, np.array(self._x[lo:])),
            np.interp(t, ts, np.array(self._y[lo:])),
            np.interp(t, ts, np.array(self._th[lo:])),
        )
