"""The relief compositing (graphnav.sim.render.relief_paint) against a plain reference form.

The plain form paints every patch, far to near, over the whole image: the node maps of
the whole grid as one expression, upsampled over the whole image
(graphnav.sim.render.maps.upsample_channels), one remap, the inside test with
cv2.inRange. The painter's culling, pixel blocks and inside test must give its pixels
and its emitter mask (up to float32 ties of the inside test, a pixel or two a frame).
"""

from __future__ import annotations

import cv2
import numpy as np
from relief_cases import realistic_camera

from graphnav.config.sim import CameraParams, ReliefPatch, WorldParams
from graphnav.sim.render.camera import CeilingCamera, R_world_camera
from graphnav.sim.render.maps import upsample_channels
from graphnav.sim.render.relief import EMITTER_MIN_GREY
from graphnav.sim.render.relief_paint import ATLAS_GAP_TEXELS, ReliefPainter, pack_atlas


def _frames(cam: CeilingCamera, n: int) -> list:
    """n (rays_M, theta, cx, cy) of turning drives, row poses as the renderer looks them up."""
    H = cam.params.height_px
    t_rows = 0.9 - 0.03 * (H - 1.0 - np.minimum(cam._grid.v_out, H - 1.0)) / H
    rng = np.random.default_rng(11)
    out = []
    for _ in range(n):
        x0, y0, th0 = rng.uniform(-0.6, 0.6), rng.uniform(-0.6, 0.6), rng.uniform(-3.1, 3.1)
        v, w = rng.uniform(0.0, 0.6), rng.uniform(-2.0, 2.0)

        def pose_at(t, x0=x0, y0=y0, th0=th0, v=v, w=w):
            t = np.asarray(t, dtype=float)
            th = th0 + w * t
            return x0 + v * t * np.cos(th), y0 + v * t * np.sin(th), th

        roll, pitch = rng.normal(0.0, 0.01, size=2)
        M = R_world_camera(0.0, cam.R_robot_tilt(roll, pitch), cam.params.mount_yaw_rad)
        (th, cx, cy), = cam._row_poses_batch(pose_at, (0.0, 0.0, 0.0), [t_rows])  # fmt: skip
        out.append((cam._grid.rays @ M.T, th, cx, cy))
    return out


def _plain_maps(painter: ReliefPainter, rays_M, th, cx, cy) -> list[np.ndarray]:
    """Dense texel map (H, W, 2) of every patch over the whole image (the plain form)."""
    grid, (w, h), s = painter._grid, painter._size, painter._s
    lam = 1.0 / rays_M[..., 2]
    ox = lam * (np.cos(th) * rays_M[..., 0] - np.sin(th) * rays_M[..., 1])
    oy = lam * (np.sin(th) * rays_M[..., 0] + np.cos(th) * rays_M[..., 1])
    out = []
    for ps in painter.surfaces:
        ta = (cx + ps.depth_m * ox - ps.origin_x_m) * (1.0 / s)
        tb = (cy + ps.depth_m * oy - ps.origin_y_m) * (1.0 / s)
        out.append(upsample_channels((ta, tb), grid.g, 0, w, 0, h))
    return out


def _plain_paint(painter: ReliefPainter, img: np.ndarray, frame) -> np.ndarray:
    """The plain form of ReliefPainter.paint: (image, emitter mask bool)."""
    light = np.zeros(img.shape, bool)
    for k, dense in enumerate(_plain_maps(painter, *frame)):
        tex = painter._surface_tex[k]
        grey = cv2.remap(tex, dense, None, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
        a_lo, a_hi, b_lo, b_hi = painter.surfaces[k].bounds_texels
        inside = cv2.inRange(dense, (a_lo, b_lo), (a_hi, b_hi)) > 0
        img[inside] = grey[inside]
        light[inside] = False  # a nearer patch hides the emitters behind it
        if painter.surfaces[k].saturates:
            light |= inside & (grey >= EMITTER_MIN_GREY)
    return light


def test_paint_equals_the_plain_form() -> None:
    # culled, blocked painting against every patch over the whole image: the same
    # pixels and emitter mask up to float32 ties of the inside test
    cam = realistic_camera(80)
    painter = cam._relief
    rng = np.random.default_rng(3)
    n_painted = n_light = 0
    for frame in _frames(cam, 12):
        base = rng.integers(0, 256, size=(480, 640), dtype=np.uint8)
        got, want = base.copy(), base.copy()
        light = painter.paint(got, *frame)
        want_light = _plain_paint(painter, want, frame)
        assert np.count_nonzero(got != want) <= 3
        got_light = np.zeros_like(want_light) if light is None else light
        assert np.count_nonzero(got_light != want_light) <= 3
        n_painted += int(np.count_nonzero(want != base) > 1000)
        n_light += int(np.count_nonzero(want_light) > 100)
    assert n_painted >= 8 and n_light >= 3  # patches and emitters in view


def test_blocks_hold_every_pixel_of_their_patch_and_little_more() -> None:
    # every pixel whose whole-image map lies in the rectangle is in the patch's block
    # (None: no such pixel); the block ends within a super-cell and a node of them
    cam = realistic_camera(80)
    painter = cam._relief
    g = cam._grid.g
    slack = (2 * 2 + 1) * g  # a super-cell of 2 cells each side, plus the hull's cell
    n_blocks = n_none = 0
    for rays_M, th, cx, cy in _frames(cam, 6):
        lam = 1.0 / rays_M[..., 2]
        o = np.stack([lam * (np.cos(th) * rays_M[..., 0] - np.sin(th) * rays_M[..., 1]),
                      lam * (np.sin(th) * rays_M[..., 0] + np.cos(th) * rays_M[..., 1])],
                     axis=-1)  # fmt: skip
        cand = np.arange(len(painter.surfaces))
        blocks = painter._blocks(cand, o, np.concatenate([cx, cy], axis=1))
        for k, dense in enumerate(_plain_maps(painter, rays_M, th, cx, cy)):
            a_lo, a_hi, b_lo, b_hi = painter.surfaces[k].bounds_texels
            ys, xs = np.nonzero(cv2.inRange(dense, (a_lo, b_lo), (a_hi, b_hi)))
            if blocks[k] is None:
                assert len(xs) == 0
                n_none += 1
                continue
            x0, x1, y0, y1 = blocks[k]
            if len(xs) == 0:
                continue
            assert x0 <= xs.min() and xs.max() < x1 and y0 <= ys.min() and ys.max() < y1
            assert xs.min() - x0 <= slack and x1 - 1 - xs.max() <= slack
            assert ys.min() - y0 <= slack and y1 - 1 - ys.max() <= slack
            n_blocks += 1
    assert n_blocks >= 10 and n_none >= 10  # patches in view and out of it


def test_emitters_are_the_bright_pixels_of_light_panels_not_hidden() -> None:
    # a light panel under a nearer fixture: emitters where the panel shows >= the
    # emitter grey, none under the fixture, none on the (90 grey) frame
    light = ReliefPatch(-0.6, -0.3, 0.6, 0.3, 0.08, "light")
    fixture = ReliefPatch(-0.1, -0.1, 0.1, 0.1, -0.03, "fixture")
    params = CameraParams(pixel_noise_std=0.0, blur_sigma_px=0.0, readout_time_s=0.03,
                          distortion_k1=-0.34, distortion_k2=0.11)  # fmt: skip
    world = WorldParams(texture_size_m=8.0, relief_patches=(light, fixture))
    cam = CeilingCamera(world, params)
    frame = _frames(cam, 1)[0]
    rays_M = frame[0]
    frame = (rays_M, np.zeros_like(frame[1]), np.zeros_like(frame[2]), np.zeros_like(frame[3]))
    img = np.zeros((480, 640), np.uint8)
    mask = cam._relief.paint(img, *frame)
    assert mask is not None and mask.dtype == np.bool_
    np.testing.assert_array_equal(mask, _plain_paint(cam._relief, img.copy(), frame))
    assert np.all(img[mask] >= EMITTER_MIN_GREY)
    assert np.count_nonzero(mask) > 10000
    assert not mask[240, 320]  # the fixture hides the panel's centre
    assert np.count_nonzero((img == 90) & mask) == 0


def test_atlas_holds_every_surface_apart() -> None:
    # each surface at its place, ATLAS_GAP_TEXELS of zeros around it (no overlap, no
    # texel of a neighbour within a bilinear sample's reach)
    rng = np.random.default_rng(2)
    surfaces = [rng.integers(1, 256, size=rng.integers(2, 60, size=2), dtype=np.uint8)
                for _ in range(40)]  # fmt: skip
    atlas, pos = pack_atlas(surfaces, 150)
    assert atlas.shape[1] == 150 and atlas.shape[0] < 40 * 64
    gap = ATLAS_GAP_TEXELS
    covered = np.zeros(atlas.shape, np.int32)
    for t, (c, r) in zip(surfaces, pos, strict=True):
        np.testing.assert_array_equal(atlas[r : r + t.shape[0], c : c + t.shape[1]], t)
        assert r >= gap and c >= gap
        covered[r - gap : r + t.shape[0] + gap, c - gap : c + t.shape[1] + gap] += 1
        assert r + t.shape[0] + gap <= atlas.shape[0] and c + t.shape[1] + gap <= 150
    # the surfaces' areas with their gaps overlap only in gap texels (zero)
    assert np.count_nonzero(atlas) == sum(int(np.count_nonzero(t)) for t in surfaces)
    assert np.all(atlas[covered == 0] == 0)


def test_relief_in_the_base_remap_equals_the_painted_relief() -> None:
    # the single remap of the base window and the atlas with the patches' maps written
    # in (the map path of "fold") against the base remap then the painter: the same
    # pixels and emitter mask up to the rounding of the maps' float32 coordinates (taken
    # from the source's origin, not the crop's): one grey level at some 0.05 % of the
    # pixels, a tie of the inside test at a pixel or two
    cam = realistic_camera(80)
    assert cam._relief_in_maps
    cam._source_cap = 100  # a source too small for the window: grown on the first frame
    n_painted = n_light = 0
    for rays_M, th, cx, cy in _frames(cam, 12):
        # the base plane's texel offsets per unit heading of these rays (_rays_M)
        k = (cam.ceiling.d_star_m / cam.ceiling.metres_per_texel) / rays_M[..., 2]
        cam._rays_cache = (b"frame", rays_M, (rays_M[..., 0] * k, rays_M[..., 1] * k))
        ab = cam._base_coarse([(th, cx, cy)])[0]
        got, got_light = cam._remap_relief(ab, rays_M, (th, cx, cy))
        want = cam._remap_base(ab)
        base = want.copy()
        want_light = cam._relief.paint(want, rays_M, th, cx, cy)
        diff = np.abs(got.astype(np.int16) - want)
        assert np.count_nonzero(diff) <= 300 and np.count_nonzero(diff > 1) <= 3
        want_light = np.zeros(got.shape, bool) if want_light is None else want_light
        got_light = np.zeros(got.shape, bool) if got_light is None else got_light
        assert np.count_nonzero(got_light != want_light) <= 3
        n_painted += int(np.count_nonzero(want != base) > 1000)
        n_light += int(np.count_nonzero(want_light) > 100)
    assert n_painted >= 8 and n_light >= 3  # patches and emitters in view
    cap = cam._source_cap
    assert cap > 100 and np.array_equal(cam._source[cap:, : cam._relief.atlas.shape[1]],
                                        cam._relief.atlas)  # fmt: skip
