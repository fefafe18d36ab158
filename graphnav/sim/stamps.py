"""Timestamp errors of the simulated sensors, the sim's truth (docs/design/simulator.md).

A host stamps a sample when it ARRIVES, late by a transport delay:
``stamp = t_true + delay``, with

    delay = clip(time_offset_s + stamp_jitter_std_s * n, offset - P/4, offset + P/4),
    delay = max(delay, 0),                               P = 1 / rate_hz,

n ~ N(0, 1) one draw per tick (also for dropped ticks) from the stream
"<sensor>.stamp". Only the stamp moves: the measurement is the one of the true time.
The World releases a sample when simulated time reaches its stamp, so samples come out
in stamp order. With offset and jitter 0, stamp = t_true exactly.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "stamp_delay_s",
    "StampModel",
]


def stamp_delay_s(offset_s: float, jitter_std_s: float, n: float, rate_hz: float) -> float:
    """The stamp delay of one tick for the standard normal draw ``n`` (module doc)."""
    quarter = 0.25 / rate_hz
    jitter = min(max(jitter_std_s * n, -quarter), quarter)
    return max(offset_s + jitter, 0.0)


class StampModel:
    """Per-stream stamp delays: one normal draw per tick from ``rng`` (none when not
    :attr:`active`)."""

    def __init__(
        self, offset_s: float, jitter_std_s: float, rate_hz: float, rng: np.random.Generator
    ) -> None:
        self.offset_s = float(offset_s)
        self.jitter_std_s = float(jitter_std_s)
        self.rate_hz = float(rate_hz)
        self._rng = rng

    @property
    def active(self) -> bool:
        return self.offset_s > 0.0 or self.jitter_std_s > 0.0

    def stamp(self, t_true_s: float) -> float:
        """The stamp of a tick measured at ``t_true_s`` (draws one normal when active)."""
        if not self.active:  # the rng is this stream's own: undrawn, no other moves
            return t_true_s
        n = float(self._rng.standard_normal())
        return t_true_s + stamp_delay_s(self.offset_s, self.jitter_std_s, n, self.rate_hz)
