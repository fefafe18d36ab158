"""The step the closed loop and the replay share (graphnav/runtime/session.py)."""

from __future__ import annotations

import numpy as np

from control.path import Path
from graphnav import config
from graphnav.config.packaged import CONFIG_DIR
from graphnav.core.measurements import EncoderSample, GroundTruthSample, GyroSample, VisionSample
from graphnav.runtime.session import RunSession


class _Recording:
    """An estimator that records what it is fed."""

    wants_truth = False

    def __init__(self) -> None:
        self.fed: list = []

    def feed(self, sample) -> None:
        self.fed.append(sample)


def _session(est, **kw) -> RunSession:
    cfg = config.load(CONFIG_DIR / "default.toml")
    path = Path(np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]]), closed=False)
    return RunSession(cfg, est, lambda s: [(s, 0.0)], path=path, scene=None, **kw)


def _vision(t_s: float) -> VisionSample:
    return VisionSample.invalid(t_s, 0, 0.0, "test")


def test_vision_is_fed_at_its_delivery_time_after_the_sensors_before_it() -> None:
    est = _Recording()
    with _session(est, latency_s=0.05) as s:
        for sample in (_vision(0.0), GyroSample(0.01, 0.1), GyroSample(0.06, 0.1)):
            s.step(sample)
    kinds = [(type(x).__name__, x.t_s) for x in est.fed]
    assert kinds == [("GyroSample", 0.01), ("VisionSample", 0.0), ("GyroSample", 0.06)]
    assert s.delivery.delivered == [(0.0, 0.05)]


def test_closed_loop_clamp_refuses_a_sample_stamped_after_the_tick() -> None:
    est, outcomes = _Recording(), []
    with _session(est, clamp=True, on_outcome=outcomes.append) as s:
        s.step(EncoderSample(0.02, 1, 1, 0.02, 0.1, 0.0), t_now_s=0.033)
        s.step(GyroSample(0.5, 0.1), t_now_s=0.033)  # a clock running ahead
        s.step(_vision(0.9), t_now_s=0.033)  # refused now, never queued
        s.step(GroundTruthSample(0.03, 0, 0, 0, 0, 0, 0), t_now_s=0.033)  # not counted
    assert [type(x).__name__ for x in est.fed] == ["EncoderSample"]
    assert outcomes == [True, False, False]
    assert s.stats.rejected == 2 and len(s.delivery) == 0


def test_replay_delivers_only_the_recorded_samples_at_their_recorded_times() -> None:
    est = _Recording()
    with _session(est, recorded_delivery={0.0: 0.02}) as s:
        for sample in (_vision(0.0), _vision(0.01), GyroSample(0.03, 0.1)):
            s.step(sample)
    assert [(type(x).__name__, x.t_s) for x in est.fed] == [
        ("VisionSample", 0.0),
        ("GyroSample", 0.03),
    ]
