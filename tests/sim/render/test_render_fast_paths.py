"""Fast paths of the renderer equal their reference paths bit for bit.

Each fast path of graphnav.sim.render.camera is compared with the straightforward computation
it replaces, on inputs that reach its special cases (window rebuilds, tile wrap-around,
relief blocks fully inside a patch, constant-grey interiors).
"""

from __future__ import annotations

import numpy as np
import pytest

from graphnav.config.sim import CameraParams, ReliefPatch, WorldParams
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


def _patch_field(n: int) -> tuple[ReliefPatch, ...]:
    """Patches of every kind around the origin, some just outside a 2.8 m x 2.1 m view."""
    rng = np.random.default_rng(5)
    out = []
    for i in range(n):
        x, y = rng.uniform(-2.6, 2.6, size=2)
        half = rng.uniform(0.05, 0.4)
        dz = rng.uniform(0.03, 0.09) if i % 2 else -rng.uniform(0.01, 0.05)
        out.append(ReliefPatch(x - half, y - half / 2, x + half, y + half / 2, dz,
                               ("light", "vent", "texture", "fixture")[i % 4]))  # fmt: skip
    return tuple(out)


def test_heading_frame_culling_of_relief_patches_changes_no_pixel() -> None:
    # rolling shutter + exposure, turning drives, barrel distortion: the culled render
    # equals the render with the heading-frame test disabled (every candidate of the
    # world-frame test painted), and the test does cull some patches
    params = CameraParams(
        pixel_noise_std=0.0, blur_sigma_px=0.0, readout_time_s=0.03, exposure_time_s=0.01,
        distortion_k1=-0.34, distortion_k2=0.11,
    )  # fmt: skip
    world = WorldParams(texture_size_m=8.0, relief_patches=_patch_field(80))
    cam = CeilingCamera(world, params)
    ref = CeilingCamera(world, params, texture=cam.ceiling.texture)
    counts = {"in": 0, "kept": 0}
    heading_test = cam._relief._heading_frame_visible

    def counting(cand, *args):
        kept = heading_test(cand, *args)
        counts["in"] += len(cand)
        counts["kept"] += len(kept)
        return kept

    cam._relief._heading_frame_visible = counting
    ref._relief._heading_frame_visible = lambda cand, *args: cand
    for k, (v, w) in enumerate([(0.15, 0.3), (0.5, -1.0), (0.0, 2.0)]):

        def pose_at(t, v=v, w=w, k=k):
            t = np.asarray(t, dtype=float)
            th = 0.7 * k + w * t
            return 0.3 * k + v * t * np.cos(th), -0.2 * k + v * t * np.sin(th), th

        for t_s in (0.5, 0.9, 1.3):
            x, y, th = (float(q[0]) for q in pose_at(np.array([t_s])))
            np.testing.assert_array_equal(
                cam.render(x, y, th, t_s=t_s, pose_at=pose_at),
                ref.render(x, y, th, t_s=t_s, pose_at=pose_at),
            )
    assert counts["kept"] < counts["in"]


def test_motion_blur_mid_is_the_unblurred_render_at_mid_exposure() -> None:
    # motion_blur = "mid": the frame of a zero-exposure camera whose pose history is
    # shifted by half an exposure, bit for bit (rolling shutter, lens and relief on)
    e = 0.01
    base = dict(pixel_noise_std=0.0, blur_sigma_px=0.0, readout_time_s=0.03,
                distortion_k1=-0.34, distortion_k2=0.11)  # fmt: skip
    world = WorldParams(texture_size_m=8.0, relief_patches=_patch_field(40))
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


def _realistic_camera(n_patches: int) -> CeilingCamera:
    """Rolling shutter, exposure, barrel distortion, mount yaw and lever arm, relief."""
    params = CameraParams(
        pixel_noise_std=0.0, blur_sigma_px=0.0, readout_time_s=0.03, exposure_time_s=0.01,
        distortion_k1=-0.34, distortion_k2=0.11, mount_yaw_rad=0.013, lever_arm_x_m=0.04,
        lever_arm_y_m=0.01,
    )  # fmt: skip
    world = WorldParams(texture_size_m=8.0, relief_patches=_patch_field(n_patches))
    return CeilingCamera(world, params)


def _row_pose_sets(cam: CeilingCamera, n: int) -> list:
    """n row-pose sets (theta, cx, cy) of a turning drive, as the renderer looks them up."""
    H = cam.params.height_px
    t_rows = 0.9 - 0.03 * (H - 1.0 - np.minimum(cam._grid.v_out, H - 1.0)) / H

    def pose_at(t):
        t = np.asarray(t, dtype=float)
        th = 0.4 + 1.5 * t
        return 0.3 + 0.5 * t * np.cos(th), -0.2 + 0.5 * t * np.sin(th), th

    return cam._row_poses_batch(pose_at, (0.0, 0.0, 0.0), [t_rows - 0.004 * j for j in range(n)])


def test_relief_blocks_equal_the_full_grid_reference() -> None:
    # the in-place node maps and the argmax ends of the near nodes against one-expression
    # maps and flatnonzero, for every patch that passes the culling
    from graphnav.sim.render.camera import R_world_camera

    cam = _realistic_camera(80)
    rays_M = cam._grid.rays @ R_world_camera(0.0, cam.R_robot_tilt(0.003, -0.002), 0.013).T
    s, g, f_px = cam.ceiling.metres_per_texel, cam._grid.g, cam.params.fx_px
    lam = 1.0 / rays_M[..., 2]
    n_blocks = n_none = 0
    for th, cx, cy in _row_pose_sets(cam, 3):
        ox = lam * (np.cos(th) * rays_M[..., 0] - np.sin(th) * rays_M[..., 1])
        oy = lam * (np.sin(th) * rays_M[..., 0] + np.cos(th) * rays_M[..., 1])
        cand = np.arange(len(cam.surfaces))
        ta, tb, blocks = cam._relief._relief_blocks(cand, ox, oy, cx, cy)
        prm = cam._relief._surface_params[cand]
        d = prm[:, 0, None, None]
        ta_ref = (cx[None] + d * ox[None] - prm[:, 1, None, None]) * (1.0 / s)
        tb_ref = (cy[None] + d * oy[None] - prm[:, 2, None, None]) * (1.0 / s)
        np.testing.assert_array_equal(ta, ta_ref)
        np.testing.assert_array_equal(tb, tb_ref)
        m = 1.5 * g * d / (f_px * s)
        near = (ta_ref >= prm[:, 3, None, None] - m) & (ta_ref <= prm[:, 4, None, None] + m)
        near &= (tb_ref >= prm[:, 5, None, None] - m) & (tb_ref <= prm[:, 6, None, None] + m)
        for n_c in range(len(cand)):
            cols = np.flatnonzero(near[n_c].any(axis=0))
            rows = np.flatnonzero(near[n_c].any(axis=1))
            if len(cols) == 0:
                assert blocks[n_c] is None
                n_none += 1
                continue
            ext = g // 2 + 1
            want = (max(0, int(np.floor(cam._grid.u[cols[0]])) - ext),
                    min(640, int(np.ceil(cam._grid.u[cols[-1]])) + ext + 1),
                    max(0, int(np.floor(cam._grid.v[rows[0]])) - ext),
                    min(480, int(np.ceil(cam._grid.v[rows[-1]])) + ext + 1))  # fmt: skip
            assert blocks[n_c] == want
            n_blocks += 1
    assert n_blocks >= 3 and n_none >= 3  # patches in view and out of it


def test_batched_base_maps_equal_the_plane_intersection_of_each_sub_exposure() -> None:
    # the base plane's node maps of n sub-exposures in one set of array operations (from
    # the rays' texel offsets per unit heading): the ray-plane intersection of
    # graphnav.sim.render.maps for each sub-exposure, to float64 rounding (1e-13 relative)
    from graphnav.sim.render.maps import plane_points

    cam = _realistic_camera(0)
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
