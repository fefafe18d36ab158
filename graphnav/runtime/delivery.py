"""Delivery of vision samples after their processing time.

A camera frame arrives at its stamp; the front-end needs a processing time before
its vision sample exists. :class:`VisionDelivery` holds each vision sample until its
delivery time ``t_deliver = stamp + processing_latency_s (+ measured front-end wall
time)`` and releases it to the back-end once the run's clock (the stamp of the
next sensor sample, or the control tick) reaches that time. The sample keeps its
stamp (capture time), so a back-end receives it after samples with later stamps: it
is LATE. Order rules: samples released by one call come in (delivery time, push
order); a sample whose delivery time equals the clock is released at once (so with
zero latency every vision sample is fed exactly where it was before).
"""

from __future__ import annotations

import heapq
import math

from graphnav.core.measurements import VisionSample

__all__ = ["VisionDelivery"]


class VisionDelivery:
    """The queue of processed vision samples waiting for their delivery time."""

    def __init__(self, latency_s: float = 0.0) -> None:
        if not (math.isfinite(latency_s) and latency_s >= 0.0):
            raise ValueError(f"processing_latency_s: must be >= 0, got {latency_s!r}")
        self.latency_s = float(latency_s)
        self._heap: list[tuple[float, int, VisionSample]] = []
        self._seq = 0
        #: The earliest delivery time queued [s], what :meth:`pending` compares; NaN when
        #: none is (NaN <= t is false for every t, inf included).
        self.next_due_s = math.nan
        #: (stamp, delivery time) of every released sample, in release order.
        self.delivered: list[tuple[float, float]] = []

    def __len__(self) -> int:
        return len(self._heap)

    def push(
        self, sample: VisionSample, extra_s: float = 0.0, *, t_deliver_s: float | None = None
    ) -> float:
        """Queue ``sample`` for ``stamp + latency_s + extra_s`` (or for ``t_deliver_s``
        when given: a replay's recorded delivery time); returns that time."""
        if t_deliver_s is not None:
            t_deliver = float(t_deliver_s)
        else:
            t_deliver = sample.t_s + self.latency_s + max(float(extra_s), 0.0)
        heapq.heappush(self._heap, (t_deliver, self._seq, sample))
        self._seq += 1
        self.next_due_s = self._heap[0][0]
        return t_deliver

    def pending(self, now_s: float) -> bool:
        """Whether a sample is due by ``now_s`` (what :meth:`due` would release)."""
        return self.next_due_s <= now_s

    def due(self, now_s: float) -> list[VisionSample]:
        """Pop every sample whose delivery time is <= ``now_s``, in delivery order."""
        out = []
        while self._heap and self._heap[0][0] <= now_s:
            t_deliver, _, sample = heapq.heappop(self._heap)
            self.delivered.append((sample.t_s, t_deliver))
            out.append(sample)
        self.next_due_s = self._heap[0][0] if self._heap else math.nan
        return out

    def delays_s(self) -> list[float]:
        """Delivery time minus stamp of every released sample."""
        return [t_d - t_s for t_s, t_d in self.delivered]
