"""Recent true poses of the simulated robot, for rendering past instants.

A rolling-shutter row or a sub-interval of the exposure is imaged BEFORE the frame's
tick time (the tick is the end of the readout of the last row, graphnav.sim.render.camera),
so the renderer needs the pose at past times. :class:`graphnav.sim.world.World` appends
the pose after every integration piece (<= 1 / robot.integration_rate_hz = 2.5 ms) and
:meth:`PoseHistory.pose_at` interpolates linearly between them: the pieces are exact
arcs, and the chord error over 2.5 ms at 0.75 m/s and 1.5 rad/s is
v dt (omega dt) / 8 < 1e-6 m. Times before the first entry give the first pose (the
robot is at rest before t = 0); heading is unwrapped before interpolation.
"""

from __future__ import annotations

from collections import deque

import numpy as np

__all__ = [
    "PoseHistory",
]


class PoseHistory:
    """(t_s, x_m, y_m, theta_rad) entries kept for ``keep_s`` seconds."""

    def __init__(self, keep_s: float) -> None:
        self.keep_s = float(keep_s)
        self._buf: deque[tuple[float, float, float, float]] = deque()
        # (t, x, y, unwrapped theta) arrays of the buffer, built at the first look-up
        # after a change (a frame's renderer looks up 3-5 times between two appends)
        self._arrays: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None

    def append(self, t_s: float, x_m: float, y_m: float, theta_rad: float) -> None:
        self._arrays = None
        buf = self._buf
        if buf and t_s <= buf[-1][0]:
            buf.pop()  # same instant (a zero-length piece): keep the newest pose
        buf.append((t_s, x_m, y_m, theta_rad))
        while len(buf) > 2 and buf[1][0] < t_s - self.keep_s:
            buf.popleft()

    def pose_at(self, t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(x, y, theta) arrays at the times ``t_s`` (clamped to the kept interval)."""
        t = np.asarray(t_s, dtype=float)
        if len(self._buf) == 1:
            _, x, y, th = self._buf[0]
            return np.full(t.shape, x), np.full(t.shape, y), np.full(t.shape, th)
        if self._arrays is None:
            arr = np.array(self._buf)
            self._arrays = (arr[:, 0], arr[:, 1], arr[:, 2], np.unwrap(arr[:, 3]))
        ts, xs, ys, ths = self._arrays
        return np.interp(t, ts, xs), np.interp(t, ts, ys), np.interp(t, ts, ths)
