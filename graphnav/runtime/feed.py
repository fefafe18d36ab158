"""Feeding samples to an estimator: the step the closed loop and the replay share.

:func:`feed_sample` feeds one sample, timing it, and counts its outcome in
:class:`FeedStats`; in front of it, the vision-pose gate (:func:`make_gate`,
:func:`gate_vision`), the revisit re-chaining (:func:`make_rechain`), the camera
blackouts (:func:`apply_blackouts`), and :func:`estimate_at`, the estimate query that
never fails.

Nothing is dropped: a sample the estimator rejects (:class:`SampleError`) is
counted, logged as an event and kept in the run log.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field

import numpy as np

from graphnav.config import Config
from graphnav.core.errors import UserError
from graphnav.core.measurements import (
    CameraFrame,
    Estimator,
    GroundTruthSample,
    SampleError,
    StateEstimate,
    VisionSample,
)

__all__ = [
    "FeedStats",
    "apply_blackouts",
    "estimate_at",
    "feed_sample",
    "gate_vision",
    "make_gate",
    "make_rechain",
]


@dataclass
class FeedStats:
    """Per-sample outcome counters and latencies [s] collected while feeding an estimator."""

    latencies_s: list[float] = field(default_factory=list)
    kinds: list[str] = field(default_factory=list)
    rejected: int = 0
    chain_events: int = 0
    revisits: int = 0  # chain events that matched an older anchor (vision/revisit.py)
    vision_valid: int = 0
    vision_total: int = 0
    delivery: object = None  # graphnav.runtime.delivery.VisionDelivery of a closed-loop run
    rechain: object = None  # graphnav.estimators.rechain.Rechainer (its counts go to metrics.json)


def feed_sample(
    estimator: Estimator,
    sample,
    stats: FeedStats,
    recorder,
    *,
    log_chain_events: bool = True,
    t_max_s: float | None = None,
) -> bool:
    """Feed one sample, timing it; a rejected sample is counted and logged.

    ``t_max_s`` (closed loop: the control time the sample is delivered at): a sample
    stamped later than that, or with a non-finite stamp, is rejected here, before the
    estimator (a sensor clock that jumps ahead would otherwise move the estimator's
    time past the controller's). Returns False when the sample was rejected.
    """
    if isinstance(sample, GroundTruthSample) and not getattr(estimator, "wants_truth", False):
        return True
    if t_max_s is not None and not (sample.t_s <= t_max_s + 1e-9):
        stats.rejected += 1
        recorder.log_event(
            t_max_s,
            f"rejected sample: {type(sample).__name__} stamped t={sample.t_s!r} s, "
            f"after its delivery at t={t_max_s:.6f} s",
            "WARN",
        )
        return False
    if isinstance(sample, VisionSample):
        stats.vision_total += 1
        stats.vision_valid += int(sample.pose_valid)
        if sample.chain_event:
            stats.chain_events += 1
            stats.revisits += int(sample.has_revisit)
            if log_chain_events:  # with real vision the camera view logs them
                recorder.log_event(sample.t_s, f"chain event: anchor {sample.anchor_id}", "INFO")
    t0 = time.perf_counter()
    try:
        estimator.feed(sample)
    except SampleError as exc:
        stats.rejected += 1
        recorder.log_event(sample.t_s, f"rejected sample: {exc}", "WARN")
        return False
    dt = time.perf_counter() - t0
    if not isinstance(sample, GroundTruthSample):
        stats.latencies_s.append(dt)
        stats.kinds.append(type(sample).__name__)
    return True


def make_gate(cfg: Config):
    """The vision-pose gate of ``[estimator.gate]`` (graphnav/runtime/vision_gate.py)."""
    from graphnav.runtime.vision_gate import VisionGate

    g = cfg.estimator.gate
    return VisionGate(
        g.vision_chi2, g.reaccept_after, cfg.vision.sigma_xy_d_over_d, cfg.vision.sigma_theta_d_rad
    )


def make_rechain(cfg: Config):
    """The revisit re-chaining of ``[estimator] rechain_at_revisits``
    (graphnav/estimators/rechain.py);
    a configuration that cannot use it is refused, naming the key."""
    from graphnav.estimators.rechain import Rechainer

    on = cfg.estimator.rechain_at_revisits
    if on and not cfg.vision.revisit.enabled:
        raise UserError(
            "estimator.rechain_at_revisits = true needs vision.revisit.enabled = true "
            "(it acts on the front-end's revisits)"
        )
    if on and cfg.estimator.backend == "smoother":
        raise UserError(
            "estimator.rechain_at_revisits: the smoother takes revisits as factors between "
            "anchor keys and reads the chained pose as the chain's own; use it with ekf"
        )
    return Rechainer(on)


def gate_vision(gate, estimator: Estimator, sample):
    """``sample``, with its vision pose invalidated when it fails the gate (closed loop and
    replay alike; the run log keeps the sample as delivered)."""
    if (
        not gate.enabled
        or not isinstance(sample, VisionSample)
        or not sample.pose_valid
        or not math.isfinite(sample.t_s)
    ):
        return sample
    return gate.apply(sample, estimate_at(estimator, sample.t_s))


def estimate_at(estimator: Estimator, t_s: float) -> StateEstimate:
    """The estimate at ``t_s``; the latest one if the estimator's time is past ``t_s``
    (it cannot be with the closed loop's stamp check, but a back-end must never crash the
    loop by refusing a query)."""
    try:
        return estimator.estimate(t_s)
    except SampleError:
        return estimator.estimate(None)


def apply_blackouts(sample, windows: tuple[tuple[float, float], ...]):
    """Camera covered during ``windows``: a black frame, or an invalid ideal sample."""
    if not windows or not isinstance(sample, CameraFrame | VisionSample):
        return sample
    if not any(t0 <= sample.t_s <= t1 for t0, t1 in windows):
        return sample
    if isinstance(sample, CameraFrame):
        return CameraFrame(sample.t_s, sample.index, np.zeros_like(sample.image))
    return dataclasses.replace(
        sample, pose_valid=False, velocity_valid=False, reason="camera blackout", n_features=0
    )
