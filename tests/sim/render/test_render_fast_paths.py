"""Fast paths of the renderer equal their reference paths bit for bit.

Each fast path of graphnav.sim.render.camera is compared with the straightforward computation
it replaces, on inputs that reach its special cases (window rebuilds, tile wrap-around,
constant-grey interiors). The relief compositing: tests/sim/render/test_relief_paint.py.
"""

from __future__ import annotations

import numpy as np
import pytest
from relief_cases import patch_field, realistic_camera

from graphnav.config.sim import CameraParams, WorldParams
from graphnav.sim.render.camera import WINDOW_SLACK_TEXELS, CeilingCamera
from graphnav.sim.render.maps import grid_nodes, upsample_block, upsample_channels, upsample_xy

WORLD = WorldParams(texture_size_m=4.0)  # a small tile: crops wrap around it


@pytest.mark.parametrize("folded", [False, True])
def test_cached_texture_window_gives_the_crop_of_the_tile(folded: bool) -> None:
    # folded: the tile with the optics blur in its pre-filter (the plain path's render)
    cam = CeilingCamera(WORLD, CameraParams(pixel_noise_std=0.0))
    assert cam._fold_blur
    n = cam.ceiling.texture.shape[0]
    k = WINDOW_SLACK_TEXELS
    # drifts inside one window, a turn (the crop's box changes shape), jumps that rebuild
    # it, crops across the tile's edge (negative and beyond-the-tile origins: the
    # periodic tile), sizes up to the tile
    requests = [(100, 80, 700, 500), (110, 85, 700, 500), (100 + k, 80 + k, 690, 490),
                (40, 20, 820, 760), (100 + 4 * k, 80, 700, 500), (-300, -250, 800, 600),
                (n - 50, n - 20, 400, 300), (3 * n + 7, -2 * n + 3, n, n - 1),
                (-300, -250, 800, 600)]  # fmt: skip
    reused = rebuilt = 0
    for a0, b0, w, h in requests:
        before = cam._windows.get(folded)
        got = cam._sample_crop(a0, b0, w, h, folded)
        want = cam._crop(a0, b0, w, h, *cam._textures(folded))
        assert got.shape == (h, w)
        np.testing.assert_array_equal(got, want)
        window = cam._windows[folded][2]
        assert got.base is window or got.base is window.base
        if before is not None and cam._windows[folded] is before:
            reused += 1
        else:
            rebuilt += 1
    assert reused >= 3 and rebuilt >= 4  # reused while the crops stay inside, else rebuilt
    assert not np.array_equal(cam._textures(True)[0], cam._textures(False)[0])


def test_upsample_channels_equals_upsample_block() -> None:
    rng = np.random.default_rng(3)
    for g in (8, 6):
        shape = (len(grid_nodes(480, g)), len(grid_nodes(640, g)))
        a, b = rng.uniform(-500.0, 900.0, size=(2, *shape))  # float64, like the node maps
        coarse = np.stack([a, b], axis=-1)
        for x0, x1, y0, y1 in [(0, 640, 0, 480), (13, 77, 5, 300), (600, 640, 470, 480)]:
            np.testing.assert_array_equal(
                upsample_channels((a, b), g, x0, x1, y0, y1),
                upsample_block(coarse, g, x0, x1, y0, y1),
            )


def test_upsample_xy_is_upsample_channels_per_channel() -> None:
    # the x / y maps of cv2.remap(src, map_x, map_y): the same bilinear enlargement one
    # channel at a time, equal to the 2-channel form up to a few float32 ulps (1.2e-4 at
    # the coordinates ~1000-2000 here)
    rng = np.random.default_rng(4)
    g = 8
    shape = (len(grid_nodes(480, g)), len(grid_nodes(640, g)))
    a, b = rng.uniform(-500.0, 900.0, size=(2, *shape))
    for x0, x1, y0, y1 in [(0, 640, 0, 480), (13, 77, 5, 300)]:
        for off in [(0.0, 0.0), (-431.0, 187.0)]:
            mx, my = upsample_xy((a, b), g, x0, x1, y0, y1, offsets=off)
            want = upsample_channels((a, b), g, x0, x1, y0, y1, offsets=off)
            assert mx.shape == my.shape == (y1 - y0, x1 - x0)
            np.testing.assert_allclose(mx, want[..., 0], rtol=0, atol=5e-4)
            np.testing.assert_allclose(my, want[..., 1], rtol=0, atol=5e-4)


def test_rays_follow_the_tilt_from_frame_to_frame() -> None:
    # the grid's rotated rays are kept while the tilt is unchanged: a tilted frame between
    # two level ones renders as on fresh cameras
    world = WorldParams(texture_size_m=8.0)
    cam = CameraParams(pixel_noise_std=0.0, distortion_k1=-0.34, distortion_k2=0.11)
    a = CeilingCamera(world, cam)
    fresh = CeilingCamera(world, cam, texture=a.ceiling.texture)
    level = a.render_clean(0.3, 0.2, 0.1)
    tilted = a.render_clean(0.3, 0.2, 0.1, roll_rad=0.02)
    np.testing.assert_array_equal(tilted, fresh.render_clean(0.3, 0.2, 0.1, roll_rad=0.02))
    np.testing.assert_array_equal(a.render_clean(0.3, 0.2, 0.1), level)
    assert not np.array_equal(tilted, level)


def test_motion_blur_mid_is_the_unblurred_render_at_mid_exposure() -> None:
    # motion_blur = "mid": the frame of a zero-exposure camera whose pose history is
    # shifted by half an exposure, bit for bit (rolling shutter, lens and relief on)
    e = 0.01
    base = dict(pixel_noise_std=0.0, blur_sigma_px=0.0, readout_time_s=0.03,
                distortion_k1=-0.34, distortion_k2=0.11)  # fmt: skip
    world = WorldParams(texture_size_m=8.0, relief_patches=patch_field(40))
    mid = CeilingCamera(world, CameraParams(**base, exposure_time_s=e, motion_blur="mid"))
    sharp = CeilingCamera(world, CameraParams(**base), texture=mid.ceiling.texture)
    exact = CeilingCamera(world, CameraParams(**base, exposure_time_s=e, motion_blur="exact"),
                          texture=mid.ceiling.texture)  # fmt: skip

    def pose_at(t):
        t = np.asarray(t, dtype=float)
        return 0.5 * t, 0.1 * t, 0.8 * t

    def shifted(t):
        return pose_at(np.asarray(t, dtype=float) - e / 2)

    t_s = 0.7
    x, y, th = (float(q[0]) for q in pose_at(np.array([t_s])))
    img = mid.render_clean(x, y, th, t_s=t_s, pose_at=pose_at)
    np.testing.assert_array_equal(img, sharp.render_clean(x, y, th, t_s=t_s, pose_at=shifted))
    # and it is not the blurred one (0.5 m/s: ~2.3 px of motion over the exposure)
    assert not np.array_equal(img, exact.render_clean(x, y, th, t_s=t_s, pose_at=pose_at))


def test_upsample_channels_with_offsets_equals_upsample_block_of_the_difference() -> None:
    # the base plane's map relative to its crop: float64 difference, float32 block
    rng = np.random.default_rng(4)
    g = 8
    shape = (len(grid_nodes(480, g)), len(grid_nodes(640, g)))
    a, b = rng.uniform(-3000.0, 9000.0, size=(2, *shape))
    off = (int(np.floor(a.min())) - 2, int(np.floor(b.min())) - 2)
    for x0, x1, y0, y1 in [(0, 640, 0, 480), (13, 77, 5, 300)]:
        np.testing.assert_array_equal(
            upsample_channels((a, b), g, x0, x1, y0, y1, offsets=off),
            upsample_block(np.stack([a, b], axis=-1) - np.array(off, float), g, x0, x1, y0, y1),
        )


def _row_pose_sets(cam: CeilingCamera, n: int) -> list:
    """n row-pose sets (theta, cx, cy) of a turning drive, as the renderer looks them up."""
    H = cam.params.height_px
    t_rows = 0.9 - 0.03 * (H - 1.0 - np.minimum(cam._grid.v_out, H - 1.0)) / H

    def pose_at(t):
        t = np.asarray(t, dtype=float)
        th = 0.4 + 1.5 * t
        return 0.3 + 0.5 * t * np.cos(th), -0.2 + 0.5 * t * np.sin(th), th

    return cam._row_poses_batch(pose_at, (0.0, 0.0, 0.0), [t_rows - 0.004 * j for j in range(n)])


def test_batched_base_maps_equal_the_plane_intersection_of_each_sub_exposure() -> None:
    # the base plane's node maps of n sub-exposures in one set of array operations (from
    # the rays' texel offsets per unit heading): the ray-plane intersection of
    # graphnav.sim.render.maps for each sub-exposure, to float64 rounding (1e-13 relative)
    from graphnav.sim.render.maps import plane_points

    cam = realistic_camera(0)
    rays_M = cam._rays_M(cam.R_robot_tilt(-0.001, 0.002))
    c_a, c_b = cam.ceiling.centre_texel
    s = cam.ceiling.metres_per_texel
    for n in (1, 2, 5):
        poses = _row_pose_sets(cam, n)
        got = cam._base_coarse(poses)
        assert len(got) == n
        for (a, b), (th, cx, cy) in zip(got, poses, strict=True):
            X, Y = plane_points(rays_M, th, cx, cy, cam.ceiling.d_star_m)
            np.testing.assert_allclose(a, X / s + c_a, rtol=0, atol=1e-8)
            np.testing.assert_allclose(b, Y / s + c_b, rtol=0, atol=1e-8)


def test_emitter_saturation_equals_the_masked_copy() -> None:
    cam = CeilingCamera(WORLD, CameraParams(pixel_noise_std=0.0))
    rng = np.random.default_rng(6)
    img = rng.integers(0, 256, size=(480, 640), dtype=np.uint8)
    light = rng.random((480, 640)) < 0.1
    want = img.copy()
    np.copyto(want, 255, where=light)
    out = cam._output.saturate_emitters(img, light)
    np.testing.assert_array_equal(out, want)
    assert out is img or np.shares_memory(out, img)  # in place
