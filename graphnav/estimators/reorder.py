"""Time order for odometry streams whose stamps were moved back by different offsets.

With stamp offsets (``[estimator.ekf] correct_time_offsets``, ``[estimator.smoother.
calibration] stamp_offsets``) a sample's time is its stamp minus its stream's calibrated
offset. A stream with a larger offset then delivers, on that clock, samples older than
the other stream's newest: up to ``spread_s``, the difference between the largest and
the smallest offset. Without a buffer the first of them precede the back-end's first
state and are rejected (at the start and after a gap restart), and the smoother rejects
every one older than its newest keyframe. :class:`ReorderBuffer` holds each sample
until no sample older than it can still arrive, and releases them in time order (the
smoother's odometry; the EKF inserts late samples through its history instead). The
price: the newest ``spread_s`` of samples wait, so the last of a log are not fed.
"""

from __future__ import annotations

import heapq
import itertools
import math
from typing import Generic, Protocol, TypeVar

__all__ = ["ReorderBuffer"]


class _Stamped(Protocol):
    @property
    def t_s(self) -> float: ...


S = TypeVar("S", bound=_Stamped)


class ReorderBuffer(Generic[S]):
    """Holds samples (already on the capture clock) and releases, in time order, those
    older than the newest pushed by more than ``spread_s`` [s]: by then every stream
    whose offset is at most ``spread_s`` larger has delivered its samples before them."""

    def __init__(self, spread_s: float) -> None:
        if not (math.isfinite(spread_s) and spread_s >= 0.0):
            raise ValueError(f"spread_s: a finite span >= 0 s, got {spread_s}")
        self.spread_s = spread_s
        self._heap: list[tuple[float, int, S]] = []
        self._seq = itertools.count()
        self._newest = -math.inf

    def __len__(self) -> int:
        return len(self._heap)

    def push(self, sample: S) -> list[S]:
        """Hold ``sample``; return the samples now final, oldest first (ties in the
        order they were pushed)."""
        heapq.heappush(self._heap, (sample.t_s, next(self._seq), sample))
        self._newest = max(self._newest, sample.t_s)
        out: list[S] = []
        while self._heap and self._heap[0][0] < self._newest - self.spread_s:
            out.append(heapq.heappop(self._heap)[2])
        return out
