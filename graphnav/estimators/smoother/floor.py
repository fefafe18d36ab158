"""The cheapest fixed-lag update GTSAM does with the smoother's lag and keyframe rate:
the floor that ``graphnav bench`` sets beside the smoother's update latency."""

from __future__ import annotations

import math
from collections.abc import Callable

import gtsam
import numpy as np

__all__ = ["cheapest_update"]


def cheapest_update(lag_s: float, keyframe_rate_hz: float) -> Callable[[], None]:
    """A function whose every call adds one keyframe, one Pose2 and one
    BetweenFactorPose2, to an IncrementalFixedLagSmoother of lag ``lag_s`` [s] with
    keyframes ``1 / keyframe_rate_hz`` [s] apart. The window is full before it is
    returned, so every call also marginalises the oldest keyframe."""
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

    for _ in range(int(math.ceil(lag_s / dt)) + 5):
        add()
    return add
