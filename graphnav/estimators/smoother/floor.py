"""The cheapest GTSAM fixed-lag update, for the latency budget's floor (evaluation/bench)."""

from __future__ import annotations

import math
from collections.abc import Callable

import gtsam
import numpy as np

__all__ = ["minimal_update_step"]


def minimal_update_step(lag_s: float, keyframe_rate_hz: float) -> Callable[[], None]:
    """A callable that adds one Pose2 keyframe (a between factor on the previous one) to
    an ``IncrementalFixedLagSmoother`` of lag ``lag_s`` [s], keyframes 1 /
    ``keyframe_rate_hz`` apart; the window is filled first, so that every call also
    marginalises. Timing it gives the floor of a smoother update with that lag and rate."""
    dt = 1.0 / keyframe_rate_hz
    fls = gtsam.IncrementalFixedLagSmoother(lag_s, gtsam.ISAM2Params())
    noise = gtsam.noiseModel.Diagonal.Sigmas(np.array([0.01, 0.01, 0.01]))
    step = gtsam.Pose2(0.005, 0.0, 0.003)
    state = {"k": 0, "pose": gtsam.Pose2()}

    def add() -> None:
        k = state["k"]
        graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
        if k == 0:
            graph.add(gtsam.PriorFactorPose2(0, gtsam.Pose2(), noise))
        else:
            graph.add(gtsam.BetweenFactorPose2(k - 1, k, step, noise))
        state["pose"] = state["pose"].compose(step)
        values.insert(k, state["pose"])
        fls.update(graph, values, {k: k * dt})
        state["k"] = k + 1

    for _ in range(int(math.ceil(lag_s / dt)) + 5):  # fill the window first
        add()
    return add
