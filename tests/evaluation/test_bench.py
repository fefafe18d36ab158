"""`graphnav bench`: the table's structure on a tiny run (no timing is asserted)."""

from __future__ import annotations

import math

import cv2

from graphnav import config as config_mod
from graphnav.evaluation.bench import Floors, floor_rtf, run_bench
from tests.conftest import CONFIGS


def test_bench_table_has_every_stage_and_backend():
    cfg = config_mod.load(CONFIGS / "default.toml")
    cfg = config_mod.apply_overrides(
        cfg, ["vision.max_features=60", "vision.refresh_min_features=20"]
    )
    threads = cv2.getNumThreads()  # the bench's second closed-loop table runs with these
    text = run_bench(cfg, duration_s=1.0, backends=["ekf", "smoother"])
    assert cv2.getNumThreads() == threads  # restored
    lines = text.splitlines()
    for stage in ("render [frames/s]", "render, realistic lab [frames/s]", "front-end [frames/s]"):
        row = next(ln for ln in lines if ln.startswith(stage))
        measured, floor = (float(v) for v in row[len(stage) :].split()[:2])
        assert measured > 0 and floor > 0
    for backend in ("ekf", "smoother"):
        rows = [ln.split() for ln in lines if ln.startswith(backend)]
        kinds = {r[1] for r in rows if len(r) == 8}
        assert {"all", "EncoderSample", "GyroSample", "VisionSample"} <= kinds
        closed = [r for r in rows if len(r) == 10 and r[1].replace(".", "").isdigit()]
        # one OpenCV thread, then (on a multi-core machine) OpenCV's default threads
        assert len(closed) == (2 if threads > 1 else 1)
        rms = set()
        for row in closed:
            # sim s, wall s, setup s, cpu s, RTF loop, RTF wall, RTF cpu, RTF floor, rms
            sim_s, wall_s, setup_s, _, rtf_loop, rtf_wall, _, rtf_floor, rms_mm = (
                float(v) for v in row[1:]
            )
            assert math.isclose(sim_s, 1.0, abs_tol=0.05) and rtf_floor > 0
            # set-up apart; it can round to 0.000 s when the texture is cached earlier
            assert 0.0 <= setup_s < wall_s and rtf_loop >= rtf_wall > 0.0
            rms.add(rms_mm)
        assert len(rms) == 1  # the same run whatever the threads
    assert any(ln.startswith("floors [µs]") for ln in lines)
    assert ("as `graphnav run` runs it" in text) == (threads > 1)


def test_floor_rtf_adds_per_second_costs():
    cfg = config_mod.load(CONFIGS / "default.toml")
    f = Floors(warp_s=1e-3, klt_s=1e-3, ransac_s=0.0, ekf_update_s=1e-5, smoother_update_s=1e-3)
    cam, s = cfg.sensors.camera.rate_hz, cfg.sensors
    rate = s.camera.rate_hz + s.encoder.rate_hz + s.gyro.rate_hz
    ekf_cost = cam * 3e-3 + rate * 1e-5
    assert math.isclose(floor_rtf(cfg, f, "ekf"), 1.0 / ekf_cost)
    kf = cfg.estimator.smoother.keyframe_rate_hz
    assert math.isclose(floor_rtf(cfg, f, "smoother"), 1.0 / (ekf_cost + kf * 1e-3))
