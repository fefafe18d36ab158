"""World streams and the run log: rates, determinism, round trips."""

from __future__ import annotations

import math
from collections import Counter

import numpy as np
import pytest
from sim_helpers import make_cfg

from graphnav.core.measurements import CameraFrame, ControlCommand, GroundTruthSample, VisionSample
from graphnav.logs import runlog
from graphnav.sim.runner import command_at, simulate
from graphnav.sim.world import World

SHORT = {
    "run": {
        "duration_s": 6.0,
        "script": [{"duration_s": 1.0}, {"duration_s": 3.0, "v_mps": 0.2, "omega_radps": 0.3}],
    }
}


def test_streams_at_their_rates_in_time_order() -> None:
    cfg = make_cfg({"sensors": {"gyro": {"jitter_std_s": 0.001}, "camera": {"rate_hz": 20.0}}})
    world = World(cfg, 1, render=False)
    samples = []
    t = 0.0
    while t < 20.0 - 1e-9:  # uneven control steps: streams must not care
        t = min(20.0, t + 0.037)
        samples += world.advance(t, ControlCommand(t, 0.1, 0.1))
    counts = Counter(type(s).__name__ for s in samples)
    expect = {"GroundTruthSample": 100, "EncoderSample": 50, "GyroSample": 100, "CameraFrame": 20}
    for name, rate in expect.items():
        assert abs(counts[name] / 20.0 / rate - 1) < 0.02, name
    times = [s.t_s for s in samples]
    assert times == sorted(times)
    frames = [s for s in samples if isinstance(s, CameraFrame)]
    assert [f.index for f in frames] == list(range(1, 401)) and frames[0].image.shape == (0, 0)


def test_advance_rejects_going_back() -> None:
    world = World(make_cfg({}), 0, render=False)
    world.advance(1.0, ControlCommand(0.0, 0.1, 0.0))
    with pytest.raises(ValueError, match="until_t_s"):
        world.advance(0.5, ControlCommand(0.0, 0.1, 0.0))
    with pytest.raises(ValueError, match="not finite"):
        world.advance(2.0, ControlCommand(1.0, math.nan, 0.0))


def test_rendered_frames_from_true_pose() -> None:
    cfg = make_cfg({"world": {"texture_size_m": 8.0}})
    world = World(cfg, 0)
    samples = world.advance(0.2, ControlCommand(0.0, 0.1, 0.0))
    frames = [s for s in samples if isinstance(s, CameraFrame)]
    gt = [s for s in samples if isinstance(s, GroundTruthSample)][-1]
    assert frames[-1].image.shape == (480, 640) and frames[-1].image.dtype == np.uint8
    clean = world.camera.render_clean(gt.x_m, gt.y_m, gt.theta_rad)
    assert np.abs(frames[-1].image.astype(float) - clean).mean() < 10


def test_rendered_frames_deterministic_per_seed() -> None:
    cfg = make_cfg({"world": {"texture_size_m": 8.0}})

    def frames(seed):
        world = World(cfg, seed)
        out = world.advance(0.1, ControlCommand(0.0, 0.1, 0.2))
        return [s.image for s in out if isinstance(s, CameraFrame)]

    a, b, c = frames(1), frames(1), frames(2)
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    assert not np.array_equal(a[-1], c[-1])


def test_command_at_script_and_after() -> None:
    cfg = make_cfg(SHORT)
    assert command_at(cfg.run.script, 0.5) == (0.0, 0.0, 1.0)
    assert command_at(cfg.run.script, 1.0) == (0.2, 0.3, 4.0)
    assert command_at(cfg.run.script, 5.0) == (0.0, 0.0, math.inf)
    assert command_at(cfg.run.script, 5.0, "hold")[:2] == (0.2, 0.3)


def _files(d):
    return {p.name: p.read_bytes() for p in sorted(d.iterdir()) if p.is_file()}


@pytest.mark.parametrize("mode", ["real", "ideal"])
def test_same_seed_byte_identical_other_seed_different(tmp_path, mode) -> None:
    cfg = make_cfg(SHORT, {"vision": {"mode": mode}})
    a = _files(simulate(cfg, tmp_path / "a", seed=5, progress=False))
    b = _files(simulate(cfg, tmp_path / "b", seed=5, progress=False))
    c = _files(simulate(cfg, tmp_path / "c", seed=6, progress=False))
    assert a.keys() == b.keys() and all(a[k] == b[k] for k in a)
    assert {"meta.json", "groundtruth.npz", "encoder.npz", "gyro.npz", "command.npz"} <= a.keys()
    assert ("vision.npz" if mode == "ideal" else "camera.npz") in a
    assert a["gyro.npz"] != c["gyro.npz"] and a["groundtruth.npz"] != c["groundtruth.npz"]


def test_runlog_round_trip_and_replay_order(tmp_path) -> None:
    cfg = make_cfg(SHORT, {"vision": {"mode": "ideal"}})
    world = World(cfg, 2, render=False)
    writer = runlog.RunLogWriter(runlog_config := {"note": "test"}, seed=2)
    samples = world.advance(3.0, ControlCommand(0.0, 0.2, 0.1))
    writer.extend(samples)
    writer.add(ControlCommand(0.0, 0.2, 0.1))
    writer.write(tmp_path)
    data = runlog.read_runlog(tmp_path)
    assert set(data["gyro"]) == {"t_s", "omega_radps"}
    assert data["vision"]["chain_event"].dtype == bool
    assert runlog.read_meta(tmp_path)["config"] == runlog_config
    replay = runlog.samples_from_runlog(tmp_path, ["groundtruth", "encoder", "gyro", "vision"])
    assert replay == samples  # dataclass equality, same order
    vis = [s for s in replay if isinstance(s, VisionSample)]
    assert all(type(v.anchor_id) is int and type(v.pose_valid) is bool for v in vis)
    inf = runlog.info(tmp_path)
    assert inf["gyro"]["count"] == 300 and abs(inf["gyro"]["rate_hz"] - 100) < 1e-6


def test_tum_round_trip(tmp_path) -> None:
    rng = np.random.default_rng(0)
    t = np.arange(10) * 0.1
    x, y, th = rng.normal(size=(3, 10))
    th = np.arctan2(np.sin(th), np.cos(th))
    runlog.write_tum(tmp_path / "a.tum", t, x, y, th)
    back = runlog.read_tum(tmp_path / "a.tum")
    assert back.shape == (10, 4)
    np.testing.assert_allclose(back[:, :3], np.column_stack([t, x, y]), atol=1e-9)
    np.testing.assert_allclose(back[:, 3], th, atol=1e-8)
    text = (tmp_path / "a.tum").read_text().splitlines()[0].split()
    q = np.array(text[4:], dtype=float)
    np.testing.assert_allclose([q[0], q[1], np.linalg.norm(q)], [0, 0, 1], atol=1e-8)


def test_simulate_writes_tum_and_images(tmp_path) -> None:
    cfg = make_cfg(SHORT, {"run": {"duration_s": 1.0}, "world": {"texture_size_m": 8.0}})
    out = simulate(cfg, tmp_path, save_images_every=10, progress=False)
    from graphnav.logs.images import open_images

    with open_images(out) as images:
        assert images.indices == [10, 20, 30]
        assert images.get(10).shape == (480, 640) and images.get(10).dtype == np.uint8
    assert runlog.read_meta(out)["extra"]["images"]["count"] == 3
    tum = runlog.read_tum(out / "groundtruth.tum")
    assert tum.shape == (101, 4) and tum[0, 0] == 0.0
    with pytest.raises(runlog.RunLogError, match="meta.json"):
        runlog.read_runlog(tmp_path / "nothing")


def test_meta_config_rebuilds_the_config_and_commands_sort_last(tmp_path) -> None:
    from graphnav import config

    cfg = make_cfg(SHORT, {"vision": {"mode": "ideal"}, "world": {"d_star_m": 3.1}})
    world = World(cfg, 4, render=False)
    writer = runlog.RunLogWriter()  # the pipeline's usage: config and seed given to write()
    for k in range(1, 4):
        writer.extend(world.advance(k / 30, ControlCommand(0.0, 0.1, 0.0)))
        writer.add(ControlCommand(k / 30, 0.1, 0.0))
    writer.write(tmp_path, cfg=cfg, seed=4)
    meta = runlog.read_meta(tmp_path)
    assert meta["seed"] == 4 and meta["base_dir"] == cfg.base_dir
    assert config.from_dict(meta["config"]) == cfg
    replay = runlog.samples_from_runlog(tmp_path)
    at = [type(s).__name__ for s in replay if abs(s.t_s - 2 / 30) < 1e-12]
    assert at[-1] == "ControlCommand" and "VisionSample" in at
    dst = tmp_path / "copy"
    runlog.copy_streams(tmp_path, dst)
    assert (dst / "groundtruth.tum").read_bytes() == (tmp_path / "groundtruth.tum").read_bytes()
    np.testing.assert_array_equal(
        runlog.read_npz(dst / "groundtruth.npz")["x_m"],
        runlog.read_npz(tmp_path / "groundtruth.npz")["x_m"],
    )
    with pytest.raises(FileNotFoundError, match="nope.npz"):
        runlog.read_npz(tmp_path / "nope.npz")
