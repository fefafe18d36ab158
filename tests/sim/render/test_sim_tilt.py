"""Camera tilt: tilted rendering vs the pinhole model, Gauss-Markov statistics, stream isolation."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_sim_camera import blob_centroids, dot_texture

from graphnav.config.sim import CameraParams, WorldParams
from graphnav.core.measurements import (
    CameraFrame,
    ControlCommand,
    EncoderSample,
    GroundTruthSample,
    GyroSample,
)
from graphnav.logs import runlog
from graphnav.sim.render.camera import CeilingCamera, R_world_camera, project_points
from graphnav.sim.render.tilt import R_tilt, TiltProcess, camera_tilt_rotation
from graphnav.sim.runner import simulate
from graphnav.sim.streams import stream_rng
from graphnav.sim.world import World
from tests.sim.sim_helpers import make_cfg

CLEAN = CameraParams(pixel_noise_std=0.0, blur_sigma_px=0.0)
SMALL_WORLD = {"world": {"texture_size_m": 8.0}}


def test_R_tilt_convention() -> None:
    """Roll about robot x lifts robot +y's z; pitch about robot y lowers robot +x's z."""
    a = 0.01
    np.testing.assert_allclose(R_tilt(a, 0.0) @ [0, 1, 0], [0, math.cos(a), math.sin(a)])
    np.testing.assert_allclose(R_tilt(0.0, a) @ [1, 0, 0], [math.cos(a), 0, -math.sin(a)])
    R = R_tilt(0.03, -0.02)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-15)
    assert camera_tilt_rotation(0.0, 0.0) is None
    np.testing.assert_allclose(
        camera_tilt_rotation(0.01, 0.0, 0.0, 0.02), R_tilt(0.01, 0) @ R_tilt(0, 0.02)
    )


@pytest.mark.parametrize(
    ("pose", "tilt", "mount"),
    [
        ((0.31, -0.27, 0.7), (0.0035, -0.0035), (0.0, 0.0)),
        ((-0.45, 0.12, -2.4), (-0.01, 0.006), (0.0, 0.0)),
        ((0.05, 0.4, math.pi), (0.004, 0.002), (0.009, -0.009)),
    ],
)
def test_tilted_dots_appear_where_the_pinhole_model_projects_them(pose, tilt, mount) -> None:
    tex, ab = dot_texture()
    world = WorldParams(metres_per_texel=0.004)
    params = dataclasses.replace(CLEAN, mount_roll_rad=mount[0], mount_pitch_rad=mount[1])
    cam = CeilingCamera(world, params, texture=tex)
    img = cam.render(*pose, roll_rad=tilt[0], pitch_rad=tilt[1])
    xy = cam.ceiling.texel_to_world(ab)
    P = np.column_stack([xy, np.full(len(xy), world.d_star_m)])
    uv = cam.project_world_points(*pose, P, roll_rad=tilt[0], pitch_rad=tilt[1])
    found = blob_centroids(img)
    assert len(found) > 150
    err = np.linalg.norm(found[:, None, :] - uv[None, :, :], axis=2).min(axis=1)
    assert err.max() < 0.5, f"max error {err.max():.3f} px"
    assert np.median(err) < 0.1
    # The tilt really moves the image (~ f x tilt px), so the check above can fail.
    uv_level = project_points(cam.K, *pose, P)
    inside = (np.abs(uv_level - [319.5, 239.5]) < [320, 240]).all(axis=1)
    shift = np.linalg.norm(uv[inside] - uv_level[inside], axis=1)
    expected = 500.0 * math.hypot(tilt[0] + mount[0], tilt[1] + mount[1])  # f x tilt at centre
    assert expected * 0.95 < shift.min() and shift.max() < expected * 1.7


@settings(max_examples=50, deadline=None)
@given(
    x=st.floats(-5, 5),
    y=st.floats(-5, 5),
    th=st.floats(-math.pi, math.pi),
    roll=st.floats(-0.05, 0.05),
    pitch=st.floats(-0.05, 0.05),
)
def test_texel_homography_equals_pinhole_projection(x, y, th, roll, pitch) -> None:
    cam = _dot_camera()
    ab = np.array([[100.0, 200.0], [1500.0, 30.0], [777.0, 1234.0]]) + [x, y]
    G = cam.homography_texel_to_pixel(x, y, th, roll_rad=roll, pitch_rad=pitch)
    abh = np.column_stack([ab, np.ones(len(ab))]) @ G.T
    xy = cam.ceiling.texel_to_world(ab)
    P = np.column_stack([xy, np.full(len(xy), cam.ceiling.d_star_m)])
    uv = cam.project_world_points(x, y, th, P, roll_rad=roll, pitch_rad=pitch)
    np.testing.assert_allclose(abh[:, :2] / abh[:, 2:], uv, rtol=1e-9, atol=1e-6)
    # the optical axis is the tilted robot z
    z_cam = R_world_camera(th, R_tilt(roll, pitch)) @ [0, 0, 1]
    assert math.acos(min(1.0, z_cam[2])) == pytest.approx(
        math.acos(math.cos(roll) * math.cos(pitch)), abs=1e-7
    )


_CAM_CACHE: dict[str, CeilingCamera] = {}


def _dot_camera() -> CeilingCamera:
    if "dots" not in _CAM_CACHE:
        _CAM_CACHE["dots"] = CeilingCamera(WorldParams(), CLEAN, texture=dot_texture(400)[0])
    return _CAM_CACHE["dots"]


def _stats(x: np.ndarray) -> tuple[float, float]:
    x = x - x.mean()
    return float(x.std()), float((x[1:] * x[:-1]).mean() / (x * x).mean())


@pytest.mark.parametrize(("std", "tau", "rate"), [(0.0035, 0.5, 30.0), (0.01, 0.1, 100.0)])
def test_tilt_process_std_and_autocorrelation(std, tau, rate) -> None:
    proc = TiltProcess(std, tau, 1.0 / rate, np.random.default_rng(5))
    x = np.array([proc.step() for _ in range(60000)])
    a = math.exp(-1.0 / rate / tau)
    for col in x.T:
        s, rho = _stats(col)
        assert abs(s / std - 1) < 0.15, s
        assert rho == pytest.approx(a, abs=0.01)
    assert abs(np.corrcoef(x.T)[0, 1]) < 0.05  # roll and pitch independent


def test_tilt_process_starts_stationary() -> None:
    first = np.array(
        [TiltProcess(0.002, 0.5, 1 / 30, np.random.default_rng(i)).step() for i in range(3000)]
    )
    assert np.abs(first.std(axis=0) / 0.002 - 1).max() < 0.1


def test_world_tilt_stream_statistics_and_frames() -> None:
    cfg = make_cfg(SMALL_WORLD)
    cam = cfg.sensors.camera
    world = World(cfg, 4, render=False)
    world.advance(120.0, ControlCommand(0.0, 0.15, 0.1))
    log = np.array(world.tilt_log)
    assert [int(i) for i in log[:, 0]] == list(range(1, len(log) + 1))
    for col in log[:, 2:].T:
        s, rho = _stats(col)
        assert abs(s / cam.tilt_std_rad - 1) < 0.15, s
        assert rho == pytest.approx(math.exp(-1 / cam.rate_hz / cam.tilt_tau_s), abs=0.02)
    # The World's tilt is the "camera.tilt" stream of its seed.
    ref = TiltProcess(
        cam.tilt_std_rad, cam.tilt_tau_s, 1 / cam.rate_hz, stream_rng(4, "camera.tilt")
    )
    np.testing.assert_array_equal(log[:50, 2:], [ref.step() for _ in range(50)])


def _run(cfg, seed: int, until_s: float, render: bool = True) -> list:
    world = World(cfg, seed, render=render)
    return world.advance(until_s, ControlCommand(0.0, 0.15, 0.3)), world


def _rerender(cfg, seed: int, samples: list, tilt_log: list) -> list[np.ndarray]:
    """Frames re-rendered by a fresh camera at the true pose and logged tilt of each frame."""
    gt = {s.t_s: s for s in samples if isinstance(s, GroundTruthSample)}
    tilt = {int(i): (r, p) for i, _, r, p in tilt_log}
    cam = CeilingCamera(cfg.world, cfg.sensors.camera, cfg.base_dir)
    rng = stream_rng(seed, "camera.pixels")
    out = []
    for f in (s for s in samples if isinstance(s, CameraFrame)):
        g = gt[f.t_s]  # camera 20 Hz, ground truth 100 Hz: every frame time is a GT time
        r, p = tilt[f.index]
        out.append(cam.render(g.x_m, g.y_m, g.theta_rad, rng, roll_rad=r, pitch_rad=p))
    return out


def test_zero_tilt_frames_byte_identical_to_level_render_and_tilt_changes_them() -> None:
    base = {"world": {"texture_size_m": 8.0}, "sensors": {"camera": {"rate_hz": 20.0}}}
    level_cfg = make_cfg(base, {"sensors": {"camera": {"tilt_std_rad": 0.0}}})
    tilt_cfg = make_cfg(base)
    s0, w0 = _run(level_cfg, 2, 0.3)
    s1, w1 = _run(tilt_cfg, 2, 0.3)
    f0 = [s.image for s in s0 if isinstance(s, CameraFrame)]
    f1 = [s.image for s in s1 if isinstance(s, CameraFrame)]
    assert len(f0) == 6 and all(r == 0.0 and p == 0.0 for _, _, r, p in w0.tilt_log)
    # tilt 0: exactly the level renderer (the pre-tilt code path) at the true pose
    level = _rerender(level_cfg, 2, s0, [(i, t, 0.0, 0.0) for i, t, _, _ in w0.tilt_log])
    assert all(np.array_equal(a, b) for a, b in zip(f0, level, strict=True))
    # default tilt: the frames are rendered with the logged tilt, and differ from level ones
    tilted = _rerender(tilt_cfg, 2, s1, w1.tilt_log)
    assert all(np.array_equal(a, b) for a, b in zip(f1, tilted, strict=True))
    assert all(np.abs(a.astype(float) - b).mean() > 3 for a, b in zip(f0, f1, strict=True))


def test_tilt_does_not_change_other_streams() -> None:
    kinds = (GroundTruthSample, EncoderSample, GyroSample)
    out = []
    for std in (0.0, 0.0035, 0.02):
        cfg = make_cfg(
            {"sensors": {"camera": {"tilt_std_rad": std}, "gyro": {"jitter_std_s": 0.002}}}
        )
        samples, _ = _run(cfg, 7, 5.0, render=False)
        out.append(
            (
                [s for s in samples if isinstance(s, kinds)],
                [(s.t_s, s.index) for s in samples if isinstance(s, CameraFrame)],
            )
        )
    assert len(out[0][0]) > 1000
    assert out[0] == out[1] == out[2]


def test_simulate_writes_tilt_diagnostics(tmp_path) -> None:
    cfg = make_cfg({"run": {"duration_s": 2.0}, "sensors": {"camera": {"dropout_prob": 0.2}}})
    simulate(cfg, tmp_path, progress=False)
    tilt = runlog.read_npz(tmp_path / "camera_tilt.npz")
    cam = runlog.read_npz(tmp_path / "camera.npz")
    assert list(tilt["index"]) == list(range(1, 61))  # every tick, also dropped frames
    assert set(cam["index"]) < set(tilt["index"])
    ref = TiltProcess(0.0035, 0.5, 1 / 30, stream_rng(cfg.run.seed, "camera.tilt"))
    np.testing.assert_array_equal(
        np.column_stack([tilt["roll_rad"], tilt["pitch_rad"]]), [ref.step() for _ in range(60)]
    )


@pytest.mark.parametrize(
    ("key", "value"), [("tilt_std_rad", -0.001), ("tilt_tau_s", 0.0), ("mount_roll_rad", 1.0)]
)
def test_bad_tilt_params_rejected(key, value) -> None:
    with pytest.raises(ValueError, match=key):
        make_cfg({"sensors": {"camera": {key: value}}})
