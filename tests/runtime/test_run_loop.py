"""The closed loop end to end, replay, determinism, blackouts, and the evo cross-check."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from graphnav import config
from graphnav.runtime.closed_loop import run_closed_loop
from graphnav.runtime.replay import replay
from tests.conftest import CONFIGS

METRIC_KEYS = (
    "backend",
    "seed",
    "duration_s",
    "distance_m",
    "rotation_deg",
    "rms_x_m",
    "rms_y_m",
    "rms_l2_m",
    "rms_theta_deg",
    "path_rms_lateral_m",
    "latency_us",
    "depth_final_m",
    "depth_true_m",
    "nees_pose_mean",
    "nees_x_mean",
    "nees_y_mean",
    "nees_theta_mean",
)


def _cfg(**overrides):
    cfg = config.load(CONFIGS / "default.toml")
    for key, value in overrides.items():
        cfg = config.override(cfg, key.replace("__", "."), value)
    return cfg


@pytest.fixture(scope="module")
def real_runs(tmp_path_factory):
    """Short closed-loop runs of both back-ends with the REAL front-end (rendered images)."""
    out = {}
    for backend in ("ekf", "smoother"):
        d = tmp_path_factory.mktemp(f"run_{backend}")
        cfg = _cfg(estimator__backend=backend, run__closed_loop_max_s=12.0)
        out[backend] = (d, run_closed_loop(cfg, d, progress=False))
    return out


@pytest.mark.parametrize("backend", ["ekf", "smoother"])
def test_closed_loop_with_real_front_end(real_runs, backend):
    d, m = real_runs[backend]
    for key in METRIC_KEYS:
        assert key in m, key
    assert m["backend"] == backend
    assert m["duration_s"] == pytest.approx(12.0, abs=0.05)
    assert m["distance_m"] > 1.0  # the robot drove towards the path
    assert m["chain_events"] >= 1
    assert m["vision_valid_fraction"] > 0.9
    # The estimate follows the truth closely and the files exist.
    assert m["rms_l2_m"] < 0.05 and m["rms_theta_deg"] < 2.0
    for name in ("estimate.tum", "smoothed.tum", "groundtruth.tum", "metrics.json", "vision.npz"):
        assert (d / name).exists(), name
    assert all(math.isfinite(m["latency_us"][k]) for k in ("median", "p95", "p99", "max"))


def test_replay_runs_any_backend_on_recorded_samples(real_runs, tmp_path):
    src, m_src = real_runs["ekf"]
    m_ekf = replay(src, "ekf", tmp_path / "ekf", progress=False)
    m_sm = replay(src, "smoother", tmp_path / "sm", progress=False)
    # Replaying the EKF's own log through the EKF reproduces its closed-loop figures.
    assert m_ekf["rms_l2_m"] == pytest.approx(m_src["rms_l2_m"], rel=1e-9)
    assert m_sm["backend"] == "smoother" and math.isfinite(m_sm["rms_l2_m"])
    assert m_sm["rms_l2_m"] < 0.05


def test_replay_applies_overrides_to_the_logged_config(real_runs, tmp_path):
    """--set on replay without --config changes the log's own config (it was ignored)."""
    import subprocess
    import sys

    src, m_src = real_runs["ekf"]
    m = replay(
        src, "ekf", tmp_path / "tight", overrides=["vision.sigma_xy_d_over_d=0.01"], progress=False
    )
    assert m["rms_l2_m"] != pytest.approx(m_src["rms_l2_m"], rel=1e-6)
    cmd = [sys.executable, "-m", "graphnav.cli", "replay", str(src), "--backend", "ekf"]
    cmd += ["--out", str(tmp_path / "bad"), "--quiet", "--set", "vision.no_such_key=1"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2 and "vision.no_such_key" in proc.stderr


@pytest.mark.parametrize("mode", ["ideal", "real"])
def test_same_seed_same_metrics(tmp_path, mode):
    cfg = _cfg(vision__mode=mode, run__closed_loop_max_s=5.0, estimator__backend="smoother")
    a = run_closed_loop(cfg, tmp_path / "a", seed=5, progress=False)
    b = run_closed_loop(cfg, tmp_path / "b", seed=5, progress=False)
    c = run_closed_loop(cfg, tmp_path / "c", seed=6, progress=False)
    volatile = {"latency_us", "latency_us_by_kind", "wall_time_s", "realtime_factor", "cpu_time_s",
                "setup_wall_s", "realtime_factor_loop"}  # fmt: skip
    strip = lambda m: {k: v for k, v in m.items() if k not in volatile}  # noqa: E731
    assert strip(a) == strip(b)
    assert a["rms_l2_m"] != c["rms_l2_m"]
    assert (tmp_path / "a" / "estimate.tum").read_bytes() == (
        tmp_path / "b" / "estimate.tum"
    ).read_bytes()


@pytest.mark.parametrize("mode", ["ideal", "real"])
@pytest.mark.parametrize("backend", ["ekf", "smoother"])
def test_vision_blackout_recovers(tmp_path, backend, mode):
    """A 10 s camera blackout: no exception, no NaN, reduced mode exactly then, and the
    error afterwards returns to the level of the same run without a blackout."""
    if mode == "real" and backend == "smoother":
        pytest.skip("real-vision blackout covered for the EKF; smoother in ideal mode")
    base = _cfg(vision__mode=mode, run__closed_loop_max_s=32.0, estimator__backend=backend)
    blind = config.override(base, "world.camera_blackouts_s", [[10.0, 20.0]])
    run_closed_loop(blind, tmp_path / "blind", progress=False)
    run_closed_loop(base, tmp_path / "ok", progress=False)
    err = {}
    for name in ("blind", "ok"):
        est = np.load(tmp_path / name / "estimate.npz")
        tru = np.load(tmp_path / name / "truth_at_control.npz")
        assert np.all(np.isfinite(est["x_m"])) and np.all(np.isfinite(est["theta_rad"]))
        err[name] = (est["t_s"], np.hypot(est["x_m"] - tru["x_m"], est["y_m"] - tru["y_m"]))
    t, e_blind = err["blind"]
    _, e_ok = err["ok"]
    inside = (t > 10.5) & (t < 19.5)
    blind_est = np.load(tmp_path / "blind" / "estimate.npz")
    assert blind_est["reduced"][inside].all()
    assert not blind_est["reduced"][(t > 24.0)].any()
    # Odometry alone drifts during the blackout (error grows from its start to its end);
    # 2 s after vision returns the error is back near that of the run without blackout.
    assert e_blind[inside][-1] > e_blind[inside][0]
    after = t > 22.0
    assert e_blind[after].max() < max(3.0 * e_ok[after].max(), 0.02)


def test_metrics_agree_with_evo(real_runs):
    """Our RMS L2 from the TUM files equals evo's APE translation RMSE (no alignment)."""
    from evo.core import metrics as evo_metrics
    from evo.core import sync
    from evo.tools import file_interface

    d, m = real_runs["smoother"]
    ref = file_interface.read_tum_trajectory_file(str(d / "truth_at_control.tum"))
    est = file_interface.read_tum_trajectory_file(str(d / "estimate.tum"))
    ref, est = sync.associate_trajectories(ref, est, max_diff=1e-6)
    ape = evo_metrics.APE(evo_metrics.PoseRelation.translation_part)
    ape.process_data((ref, est))
    evo_rmse = ape.get_statistic(evo_metrics.StatisticsType.rmse)
    assert evo_rmse == pytest.approx(m["rms_l2_m"], abs=1e-6)
    assert ape.error.size == m["n_associated"]
    # The smoothed trajectory against the 100 Hz ground truth, nearest-stamp association.
    ref = file_interface.read_tum_trajectory_file(str(d / "groundtruth.tum"))
    sm = file_interface.read_tum_trajectory_file(str(d / "smoothed.tum"))
    cfg = json.loads((d / "meta.json").read_text())["config"]
    max_diff = 0.5 / cfg["sensors"]["groundtruth"]["rate_hz"] + 1e-9
    ref, sm = sync.associate_trajectories(ref, sm, max_diff=max_diff)
    ape = evo_metrics.APE(evo_metrics.PoseRelation.translation_part)
    ape.process_data((ref, sm))
    assert ape.get_statistic(evo_metrics.StatisticsType.rmse) == pytest.approx(
        m["smoothed_rms_l2_m"], abs=1e-6
    )


def test_closed_loop_rerun_recording_holds_every_view(tmp_path):
    from graphnav.recording.recorder import list_entity_paths, read_component, verify_rrd

    cfg = _cfg(estimator__backend="smoother", run__closed_loop_max_s=6.0)
    rrd = tmp_path / "run.rrd"
    run_closed_loop(cfg, tmp_path, rerun_path=rrd, progress=False)
    verify_rrd(rrd)
    paths = list_entity_paths(rrd)
    for entity in (
        "/world/path",
        "/world/truth/trail",
        "/world/target/trail",
        "/world/estimate/smoother/trail",
        "/world/estimate/smoother/ellipse",
        "/camera/image",
        "/camera/features",
        "/camera/roi/inner",
        "/camera/roi/outer",
        "/graph/window",
        "/series/position_error_m/smoother",
        "/series/depth_m/truth",
        "/series/gyro_bias_radps/smoother",
        "/events",
    ):
        assert entity in paths, entity
    labels = {str(x) for x in read_component(rrd, "/graph/window", "GraphNodes:node_ids")}
    joined = " ".join(labels)
    for factor in ("motion", "encoder", "gyro", "discrete", "continuous"):
        assert factor in joined, factor


@pytest.mark.parametrize("seed", [0, 1])
def test_smoother_estimated_depth_start_does_not_diverge(tmp_path, seed):
    """Regression: with d* unknown (Table II protocol, 3.33 m for 2.22 m) and ideal
    vision, the smoother's depth variable in metres took d* to -0.22 m at the second
    keyframe (one Gauss-Newton step through the 1/d curvature) and it never recovered
    (seeds 0 and 1). With the inverse-depth variable the first step lands near 1.6 m.
    On the realistic lab (timing offsets, processing latency) seed 1's first vision
    sample, captured at rest but applied late as if current at 0.15 m/s, drove the
    inverse depth itself below zero (d* = -101 m at the third tick); the depth variable
    is now log(1/d*) (smoother/factors.py). d* must stay positive (> 1 m) and be within
    2 % after 3 s."""
    cfg = config.load(CONFIGS / "paper_estimated_depth.toml")
    for key, value in (
        ("vision.mode", "ideal"),
        ("estimator.backend", "smoother"),
        ("run.closed_loop_max_s", 4.0),
    ):
        cfg = config.override(cfg, key, value)
    assert cfg.estimator.smoother.optimizer == "gauss_newton"
    run_closed_loop(cfg, tmp_path, seed=seed, progress=False)
    est = np.load(tmp_path / "estimate.npz")
    d = est["d_star_m"]
    assert np.all(d > 1.0), float(d.min())
    late = est["t_s"] > 3.0
    assert np.all(np.abs(d[late] - 2.22) < 0.02 * 2.22), d[late][[0, -1]]
