"""The one stamp check of a stream: time running backwards, duplicate stamps, gaps.

Used by ``graphnav import`` on the source's stamps (graphnav/io/streams.py: backwards is
an error there, the rest are notes) and by ``graphnav info`` on a run log's ``t_s``
columns. A gap is an interval over :data:`GAP_FACTOR` times the stream's median
positive interval. Stamps in any unit (integer ns, float s); intervals in that unit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["GAP_FACTOR", "StampIssues", "stamp_issues"]

GAP_FACTOR = 5.0


@dataclass(frozen=True)
class StampIssues:
    """Where a stream's stamps go wrong; each index ``i`` names interval
    ``t[i + 1] - t[i]``, i.e. the step into sample ``i + 1``."""

    intervals: np.ndarray  # (N - 1,) t[i + 1] - t[i]
    backwards: np.ndarray  # indices of negative intervals
    duplicates: np.ndarray  # indices of zero intervals
    gaps: np.ndarray  # indices of intervals over GAP_FACTOR x median_interval
    median_interval: float  # median of the positive intervals (0 if none)

    @property
    def longest_interval(self) -> float:
        return float(self.intervals.max()) if self.intervals.size else 0.0


def stamp_issues(t: np.ndarray) -> StampIssues:
    """The stamp issues of one stream's stamps ``t`` (recorded order, any unit)."""
    t = np.asarray(t)
    d = np.diff(t) if t.size >= 2 else np.zeros(0, dtype=t.dtype)
    pos = d[d > 0]
    med = float(np.median(pos)) if pos.size else 0.0
    gaps = np.flatnonzero(d > GAP_FACTOR * med) if med > 0 else np.zeros(0, dtype=np.intp)
    return StampIssues(
        intervals=d,
        backwards=np.flatnonzero(d < 0),
        duplicates=np.flatnonzero(d == 0),
        gaps=gaps,
        median_interval=med,
    )
