"""Per-stream random generators and sample clocks.

Every random draw of the simulator comes from a Generator derived from the run
seed and a stream NAME, ``np.random.default_rng([seed, crc32(name)])``, so one
stream's noise is unchanged when another stream, the controller or the call
pattern of :meth:`graphnav.sim.world.World.advance` changes. Each stream draws a
fixed number of values per tick of its own fixed time grid (also for dropped
samples), so its noise is a function of (seed, name, tick) only.
"""

from __future__ import annotations

import zlib

import numpy as np

__all__ = [
    "stream_rng",
    "StreamClock",
]


def stream_rng(seed: int, name: str) -> np.random.Generator:
    """The Generator of stream ``name`` for run ``seed``."""
    return np.random.default_rng([int(seed), zlib.crc32(name.encode("utf-8"))])


class StreamClock:
    """Sample times of one stream: tick k >= 1 at ``k / rate_hz + jitter_k``.

    Jitter is Gaussian with ``jitter_std_s``, clipped to +-0.25 / rate_hz so that
    samples stay in order; tick k is dropped with probability ``dropout_prob``.
    Jitter and dropout come from ``rng`` (one normal and one uniform per tick; no
    draw when both are off).
    """

    def __init__(
        self,
        rate_hz: float,
        rng: np.random.Generator,
        jitter_std_s: float = 0.0,
        dropout_prob: float = 0.0,
    ) -> None:
        if not rate_hz > 0:
            raise ValueError(f"rate_hz: must be > 0, got {rate_hz!r}")
        self.rate_hz = float(rate_hz)
        self._rng = rng
        self._jitter_std_s = float(jitter_std_s)
        self._dropout_prob = float(dropout_prob)
        self.tick = 0
        self.next_t_s = 0.0
        self.next_dropped = False
        self._draw_next()

    def _draw_next(self) -> None:
        self.tick += 1
        if self._jitter_std_s == 0.0 and self._dropout_prob == 0.0:
            # no jitter, no dropout: the times the draws would give (the rng is this
            # clock's own, so leaving it undrawn changes no other stream)
            self.next_dropped = False
            self.next_t_s = self.tick / self.rate_hz
            return
        jitter = self._rng.standard_normal() * self._jitter_std_s
        limit = 0.25 / self.rate_hz
        jitter = min(max(jitter, -limit), limit)
        self.next_dropped = bool(self._rng.random() < self._dropout_prob)
        self.next_t_s = self.tick / self.rate_hz + jitter

    def pop(self) -> tuple[int, float, bool]:
        """(tick, t_s, dropped) of the pending tick; advances to the next one."""
        out = (self.tick, self.next_t_s, self.next_dropped)
        self._draw_next()
        return out
