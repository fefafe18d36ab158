"""Vision samples delivered after a processing time; back-ends that accept them late."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from graphnav import config
from graphnav.config.packaged import CONFIG_DIR
from graphnav.core.measurements import (
    ControlCommand,
    EncoderSample,
    GroundTruthSample,
    SampleError,
    VisionSample,
)
from graphnav.estimators.registry import build_estimator
from graphnav.logs.runlog import read_npz
from graphnav.runtime.closed_loop import run_closed_loop
from graphnav.runtime.delivery import VisionDelivery
from graphnav.sim.world import World

DEFAULT = CONFIG_DIR / "default.toml"


def _cfg(*overrides: str) -> config.Config:
    base = ['vision.mode="ideal"', "run.closed_loop_max_s=4"]
    return config.apply_overrides(config.load(DEFAULT), base + list(overrides))


def _ideal_samples(duration_s: float) -> list:
    world = World(_cfg(), seed=0, render=False)
    out = []
    for k in range(1, int(duration_s * 30) + 1):
        out += world.advance(k / 30.0, ControlCommand(k / 30.0, 0.15, 0.2, 0.0))
    return [s for s in out if not isinstance(s, GroundTruthSample)]


def test_queue_releases_at_stamp_plus_latency_in_order() -> None:
    q = VisionDelivery(0.05)
    s = _ideal_samples(0.2)
    vis = [x for x in s if isinstance(x, VisionSample)][:3]
    for v in vis:
        q.push(v)
    assert not q.pending(vis[0].t_s + 0.0499)  # the peek agrees with due
    assert q.due(vis[0].t_s + 0.0499) == []
    assert q.pending(vis[1].t_s + 0.05)
    first = q.due(vis[1].t_s + 0.05)
    assert first == vis[:2]
    assert q.due(10.0) == vis[2:]
    assert not q.pending(math.inf)  # empty
    np.testing.assert_allclose(q.delays_s(), 0.05, atol=1e-12)
    with pytest.raises(ValueError):
        VisionDelivery(-0.01)


@pytest.mark.parametrize("backend", ["ekf", "smoother"])
def test_backends_apply_late_vision_as_current_and_count_it(backend: str) -> None:
    est = build_estimator(_cfg(), backend)
    samples = _ideal_samples(2.0)
    held: list[VisionSample] = []
    lateness = []
    last = 0.0
    for s in samples:
        if isinstance(s, VisionSample):
            held.append(s)
            continue
        for v in [v for v in held if v.t_s + 0.04 <= s.t_s]:  # 40 ms late
            est.feed(v)
            lateness.append(last - v.t_s)
            held.remove(v)
        est.feed(s)
        last = s.t_s
    counter = est.late_vision
    assert counter.count == len(lateness) > 40
    np.testing.assert_allclose(counter.lateness_s, lateness, atol=1e-12)
    summary = counter.summary()
    assert summary["vision_lateness_ms_max"] <= 40.0 + 1e-9
    assert summary["vision_lateness_ms_mean"] > 30.0
    e = est.estimate(last)
    assert np.isfinite([e.x_m, e.y_m, e.theta_rad]).all()
    # late encoder / gyro samples are still out of order
    old = next(s for s in samples if isinstance(s, EncoderSample))
    with pytest.raises(SampleError):
        est.feed(old)


def test_closed_loop_delivers_vision_at_capture_plus_latency(tmp_path: Path) -> None:
    cfg = _cfg("vision.processing_latency_s=0.05", 'estimator.backend="ekf"')
    m = run_closed_loop(cfg, tmp_path / "run", progress=False)
    d = read_npz(tmp_path / "run" / "vision_delivery.npz")
    assert d["t_s"].size > 100
    np.testing.assert_allclose(d["delivered_t_s"] - d["t_s"], 0.05, atol=1e-9)
    assert m["vision_delivery_delay_ms_mean"] == pytest.approx(50.0)
    # Fed at its delivery time: the EKF's newest sample is then at most one gyro period
    # (10 ms) older than the delivery time, never newer.
    assert m["late_vision_samples"] == d["t_s"].size
    assert 40.0 <= m["vision_lateness_ms_mean"] <= m["vision_lateness_ms_max"] <= 50.0 + 1e-9
    # the run log keeps every vision sample with its stamp, in stamp order
    log = read_npz(tmp_path / "run" / "vision.npz")
    assert np.all(np.diff(log["t_s"]) > 0)
    assert set(np.round(d["t_s"], 9)) <= set(np.round(log["t_s"], 9))


def test_zero_latency_delivers_nothing_late(tmp_path: Path) -> None:
    m = run_closed_loop(_cfg('estimator.backend="smoother"'), tmp_path / "run", progress=False)
    assert m["late_vision_samples"] == 0
    assert m["vision_lateness_ms_mean"] is None
    assert not (tmp_path / "run" / "vision_delivery.npz").exists()
    saved = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert saved["late_vision_samples"] == 0 and saved["rejected_samples"] == 0


def test_replay_delivers_vision_as_the_run_did(tmp_path: Path) -> None:
    from graphnav.runtime.replay import replay

    cfg = _cfg(
        "vision.processing_latency_s=0.04",
        "sensors.camera.time_offset_s=0.02",
        "sensors.camera.stamp_jitter_std_s=0.002",
        'estimator.backend="ekf"',
    )
    run = run_closed_loop(cfg, tmp_path / "run", progress=False)
    rep = replay(tmp_path / "run", "ekf", tmp_path / "replay", progress=False)
    assert rep["late_vision_samples"] == run["late_vision_samples"] > 50
    assert rep["vision_lateness_ms_mean"] == pytest.approx(run["vision_lateness_ms_mean"], abs=1e-9)
    assert rep["rms_l2_m"] == pytest.approx(run["rms_l2_m"], rel=1e-9)
    assert rep["rms_theta_deg"] == pytest.approx(run["rms_theta_deg"], rel=1e-9)
