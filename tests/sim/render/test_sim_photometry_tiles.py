"""Photometry (graphnav.sim.render.photometry), the tiles texture, and the world's pose history."""

from __future__ import annotations

import dataclasses
import hashlib
import math

import numpy as np
import pytest

from graphnav.config.sim import CameraParams, WorldParams
from graphnav.core.measurements import CameraFrame, ControlCommand, GroundTruthSample
from graphnav.sim.render.camera import CeilingCamera
from graphnav.sim.render.photometry import AutoExposure, apply_gain, flicker_gain
from graphnav.sim.render.sensor_output import GAIN_CACHE, SensorOutput
from graphnav.sim.render.tiles import tiles_texture
from graphnav.sim.world import World
from tests.sim.sim_helpers import make_cfg

CLEAN = CameraParams(pixel_noise_std=0.0, blur_sigma_px=0.0)
FLAT = np.full((1000, 1000), 200, np.uint8)


def test_vignetting_follows_the_cos4_law() -> None:
    cam = CeilingCamera(WorldParams(), dataclasses.replace(CLEAN, vignetting=1.0), texture=FLAT)
    img = cam.render(0.0, 0.0, 0.0).astype(float)
    for u, v in [(319, 239), (0, 0), (639, 479), (100, 300)]:
        tan2 = ((u - 319.5) ** 2 + (v - 239.5) ** 2) / 500.0**2
        assert abs(img[v, u] - 200.0 / (1.0 + tan2) ** 2) <= 0.5 + 1e-9
    half = CeilingCamera(WorldParams(), dataclasses.replace(CLEAN, vignetting=0.5), texture=FLAT)
    corner = half.render(0.0, 0.0, 0.0)[0, 0]
    assert abs(corner - 200.0 * (1.0 - 0.5 * (1.0 - 1.0 / (1.0 + 0.64 * 1.0006) ** 2))) < 1.0


@pytest.mark.parametrize("exposure_s", [0.0, 0.004, 0.010])
def test_flicker_gain_is_the_exposure_integral(exposure_s) -> None:
    t = np.linspace(0.0, 0.05, 17)
    f, m, phase = 120.0, 0.3, 0.7
    got = flicker_gain(t, exposure_s, f, m, phase)
    if exposure_s == 0.0:
        ref = 1.0 + m * np.cos(2 * np.pi * f * t + phase)
    else:
        tau = np.linspace(0.0, exposure_s, 20001)
        lamp = 1.0 + m * np.cos(2 * np.pi * f * (t[:, None] - tau[None, :]) + phase)
        ref = np.trapezoid(lamp, tau, axis=1) / exposure_s
    np.testing.assert_allclose(got, ref, atol=1e-6)


def test_flicker_bands_under_rolling_shutter_and_frames_differ() -> None:
    params = dataclasses.replace(CLEAN, flicker_hz=100.0, flicker_depth=0.3, readout_time_s=0.03)
    cam = CeilingCamera(WorldParams(), params, texture=FLAT, seed=5)
    a = cam.render_clean(0.0, 0.0, 0.0, t_s=1.0)
    assert np.all(a == 200)  # render_clean has no photometry
    img = cam.render(0.0, 0.0, 0.0, t_s=1.0).astype(float)
    rows = img.mean(axis=1)
    t_rows = 1.0 - 0.03 * (479 - np.arange(480)) / 480
    ref = 200.0 * flicker_gain(t_rows, 0.0, 100.0, 0.3, cam._output.flicker_phase)
    np.testing.assert_allclose(rows, np.clip(np.rint(ref), 0, 255), atol=0.51)
    assert rows.max() - rows.min() > 80  # 3 bands of +-30 %
    # global shutter at 30 fps: 100 Hz aliases to 10 Hz, frames differ
    gs = CeilingCamera(WorldParams(), dataclasses.replace(params, readout_time_s=0.0),
                       texture=FLAT, seed=5)  # fmt: skip
    means = [gs.render(0.0, 0.0, 0.0, t_s=k / 30.0).mean() for k in range(1, 4)]
    assert np.ptp(means) > 20
    other = CeilingCamera(WorldParams(), params, texture=FLAT, seed=6)
    assert other._output.flicker_phase != cam._output.flicker_phase
    again = CeilingCamera(WorldParams(), params, texture=FLAT, seed=5)
    np.testing.assert_array_equal(again.render(0.0, 0.0, 0.0, t_s=1.0), img.astype(np.uint8))


def test_cached_gain_images_equal_the_product_of_each_frame() -> None:
    """SensorOutput.photometry with its kept gain images gives, frame after frame, the
    vignette x flicker row gain x AE gain of that frame bit for bit: repeating phases
    (120 Hz at 30 Hz), new phases beyond GAIN_CACHE, and a changed AE gain."""
    cam = dataclasses.replace(
        CLEAN, vignetting=0.3, flicker_hz=120.0, flicker_depth=0.3, readout_time_s=0.03,
        exposure_time_s=0.01, ae_target_grey=200.0, ae_step_db=0.5,
    )  # fmt: skip
    K = np.array([[500.0, 0.0, 319.5], [0.0, 500.0, 239.5], [0.0, 0.0, 1.0]])
    out = SensorOutput(cam, K, np.zeros(5), seed=3)
    img = np.random.default_rng(0).integers(0, 256, (480, 640), dtype=np.uint8)
    V = out._vignette  # the vignette's own (H, W) gain
    row_dt = -(0.03 * (479.0 - np.arange(480)) / 480)
    times = [k / 30.0 for k in range(4)] + [0.001 * k for k in range(GAIN_CACHE + 2)] + [0.0]
    for i, t in enumerate(times):
        if i == len(times) - 1:
            out._ae.gain = 1.25  # a changed gain: a new product
        g = np.float32(out._ae.gain)
        F = flicker_gain(t + row_dt, 0.01, 120.0, 0.3, out.flicker_phase)
        want = apply_gain(img, V * (F * g)[:, None])
        assert np.array_equal(out.photometry(img.copy(), t), want), (i, t)
    assert len(out._gain_cache) <= GAIN_CACHE


def test_auto_exposure_steps_to_the_target() -> None:
    params = dataclasses.replace(CLEAN, ae_target_grey=110.0, ae_step_db=0.5)
    cam = CeilingCamera(WorldParams(), params, texture=FLAT)
    means = [float(cam.render(0.0, 0.0, 0.0).mean()) for _ in range(14)]
    step = 10.0 ** (-0.5 / 20.0)
    assert means[0] == 200.0
    for k in range(1, 11):  # one 0.5 dB step per frame, the first on frame 2
        assert abs(means[k] - 200.0 * step**k) <= 0.5
    # within half a step of the target it stops (dead band)
    assert abs(20 * math.log10(means[-1] / 110.0)) <= 0.25 + 0.05
    assert means[-1] == means[-2]
    ae = AutoExposure(110.0, 0.5, 4.0)
    for _ in range(100):
        ae.update(0.0)  # a black frame: gain up to the limit
    assert ae.gain == 4.0


def test_tiles_texture_repeats_with_a_grid_and_low_contrast_speckle() -> None:
    tex = tiles_texture(4.8, 0.004, 0.6, seed=1)
    assert tex.shape == (1200, 1200)
    pitch = 150
    bars = tex[:, pitch * 2 - 1 : pitch * 2 + 2]
    assert np.all(bars == 235)  # T-bar every 600 mm
    face = tex[20:130, 20:130].astype(float)
    assert 185 < face.mean() < 200 and 2.0 < face.std() < 15.0
    faces = [tex[20 + pitch * i : 130 + pitch * i, 20:130].astype(float) for i in range(4)]
    assert abs(faces[0].mean() - faces[1].mean()) < 8.0  # the same look every tile
    assert np.abs(faces[0] - faces[1]).mean() > 1.0  # but not a copy
    cam = CeilingCamera(WorldParams(texture="tiles", texture_size_m=4.8), CLEAN)
    assert cam.ceiling.texture.shape == (1200, 1200)


def _realistic_cfg(**camera):
    cam = dict(
        pixel_noise_std=1.5,
        distortion_k1=-0.3376,
        distortion_k2=0.1116,
        mount_yaw_rad=0.0131,
        lever_arm_x_m=0.04,
        lever_arm_y_m=0.01,
        readout_time_s=0.03,
        exposure_time_s=0.01,
        vignetting=1.0,
        flicker_hz=120.0,
        flicker_depth=0.3,
        ae_target_grey=110.0,
    )
    cam.update(camera)
    return make_cfg({
        "world": {"texture_size_m": 6.0, "relief_random_count": 20, "relief_area_m": 6.0},
        "sensors": {"camera": cam},
    })  # fmt: skip


def _drive(cfg, seed: int, duration_s: float = 0.5):
    world = World(cfg, seed=seed)
    h = hashlib.sha256()
    gts: list[GroundTruthSample] = []
    t, k = 0.0, 0
    while t < duration_s:
        k += 1
        t = k / 30.0
        for s in world.advance(t, ControlCommand(t, 0.3, 0.4, 0.0)):
            if isinstance(s, CameraFrame):
                h.update(np.ascontiguousarray(s.image).tobytes())
            elif isinstance(s, GroundTruthSample):
                gts.append(s)
    return world, h.hexdigest(), gts


def test_world_with_all_sources_is_reproducible_and_keeps_past_poses() -> None:
    cfg = _realistic_cfg()
    world, d1, gts = _drive(cfg, seed=2)
    _, d2, _ = _drive(cfg, seed=2)
    _, d3, _ = _drive(cfg, seed=3)
    assert d1 == d2 and d1 != d3
    assert world.camera.needs_pose_history
    recent = [g for g in gts if g.t_s >= world.t_s - 0.1]
    assert len(recent) >= 5
    x, y, th = world._pose_history.pose_at(np.array([g.t_s for g in recent]))
    np.testing.assert_allclose(x, [g.x_m for g in recent], atol=1e-9)
    np.testing.assert_allclose(y, [g.y_m for g in recent], atol=1e-9)
    wrapped = np.angle(np.exp(1j * (th - np.array([g.theta_rad for g in recent]))))
    np.testing.assert_allclose(wrapped, 0.0, atol=1e-9)


def test_world_renders_rows_from_past_poses() -> None:
    """A World frame equals the camera rendering of its history at the frame time."""
    cfg = _realistic_cfg(pixel_noise_std=0.0, flicker_depth=0.0, ae_target_grey=0.0)
    world = World(cfg, seed=1)
    frames = []
    for k in range(1, 10):
        out = world.advance(k / 30.0, ControlCommand(k / 30.0, 0.5, 0.6, 0.0))
        frames += [s for s in out if isinstance(s, CameraFrame)]
    last = frames[-1]
    hist = world._pose_history
    x, y, th = (float(v[0]) for v in hist.pose_at(np.array([last.t_s])))
    roll, pitch = world.camera_tilt
    ref = world.camera.render(x, y, th, roll_rad=roll, pitch_rad=pitch, t_s=last.t_s,
                              pose_at=hist.pose_at)  # fmt: skip
    np.testing.assert_array_equal(last.image, ref)
    # and differs from a global-shutter rendering at the tick pose
    gs = world.camera.render(x, y, th, roll_rad=roll, pitch_rad=pitch, t_s=last.t_s)
    assert np.abs(gs.astype(float) - ref).mean() > 2.0
