"""Ceiling renderer: pinhole consistency, homography between views, texture sources."""

from __future__ import annotations

import dataclasses
import math

import cv2
import numpy as np
import pytest

from graphnav.config.sim import CameraParams, Patch, WorldParams
from graphnav.sim.render.camera import CeilingCamera

CLEAN = CameraParams(pixel_noise_std=0.0, blur_sigma_px=0.0)


def dot_texture(
    size: int = 2000, pitch: int = 40, radius: int = 4
) -> tuple[np.ndarray, np.ndarray]:
    """Bright discs centred on integer texels (a, b) on a dark background; returns (tex, ab)."""
    tex = np.full((size, size), 30, np.uint8)
    ab = []
    for b in range(pitch // 2, size, pitch):
        for a in range(pitch // 2, size, pitch):
            cv2.circle(tex, (a, b), radius, 230, thickness=-1)
            ab.append((a, b))
    return tex, np.array(ab, dtype=float)


def blob_centroids(img: np.ndarray) -> np.ndarray:
    """Intensity-weighted centroids (N, 2) px of the bright blobs not touching the border."""
    n, labels, stats, _ = cv2.connectedComponentsWithStats((img > 130).astype(np.uint8))
    h, w = img.shape
    out = []
    weight = np.clip(img.astype(float) - 30.0, 0, None)
    for i in range(1, n):
        x, y, bw, bh, _ = stats[i]
        x0, y0, x1, y1 = x - 2, y - 2, x + bw + 2, y + bh + 2
        if x0 < 0 or y0 < 0 or x1 > w or y1 > h:
            continue
        win = weight[y0:y1, x0:x1]
        yy, xx = np.mgrid[y0:y1, x0:x1]
        out.append(((win * xx).sum() / win.sum(), (win * yy).sum() / win.sum()))
    return np.array(out)


@pytest.mark.parametrize(
    ("pose", "antialias", "supersample"),
    [
        ((0.0, 0.0, 0.0), "supersample", 2),
        ((0.31, -0.27, 0.7), "supersample", 2),
        ((-0.45, 0.12, -2.4), "supersample", 2),
        ((0.05, 0.4, math.pi), "supersample", 2),
        ((0.31, -0.27, 0.7), "supersample", 1),
        ((-0.45, 0.12, -2.4), "supersample", 3),
        ((0.0, 0.0, 0.0), "prefilter", 2),
        ((0.31, -0.27, 0.7), "prefilter", 2),
        ((0.05, 0.4, math.pi), "prefilter", 2),
    ],
)
def test_dots_appear_where_the_pinhole_model_projects_them(pose, antialias, supersample) -> None:
    tex, ab = dot_texture()
    world = WorldParams(metres_per_texel=0.004)
    params = dataclasses.replace(CLEAN, antialias=antialias, supersample=supersample)
    cam = CeilingCamera(world, params, texture=tex)
    img = cam.render(*pose)
    assert img.shape == (480, 640) and img.dtype == np.uint8
    xy = cam.ceiling.texel_to_world(ab)
    P = np.column_stack([xy, np.full(len(xy), world.d_star_m)])
    uv = cam.project_world_points(*pose, P)
    found = blob_centroids(img)
    assert len(found) > 150
    d = np.linalg.norm(found[:, None, :] - uv[None, :, :], axis=2)
    err = d.min(axis=1)
    assert err.max() < 0.5, f"max error {err.max():.3f} px"
    assert np.median(err) < 0.1


def predicted_homography(cam: CeilingCamera, p1, p2, d_star_m: float) -> np.ndarray:
    """G ~ K (R + T n^T / d) K^-1 with X_c2 = R X_c1 + T (docs/design/vision.md "Discrete
    homography"), from the true poses."""
    from graphnav.sim.render.camera import R_world_camera

    R_c2w = R_world_camera(p2[2]).T
    R = R_c2w @ R_world_camera(p1[2])
    T = R_c2w @ (np.array([p1[0], p1[1], 0.0]) - np.array([p2[0], p2[1], 0.0]))
    n = np.array([0.0, 0.0, 1.0])
    K = cam.K
    G = K @ (R + np.outer(T, n) / d_star_m) @ np.linalg.inv(K)
    return G / G[2, 2]


def test_homography_between_rendered_views_matches_true_poses() -> None:
    world = WorldParams(texture_size_m=8.0)
    # A level camera: the prediction below is the planar (no tilt) homography.
    cam = CeilingCamera(world, CameraParams(mount_roll_rad=0.0, mount_pitch_rad=0.0))
    rng = np.random.default_rng(3)
    # Small motion (4.5 cm, 1.7 deg): KLT is a translation model and biased under rotation.
    p1, p2 = (0.1, -0.05, 0.2), (0.14, -0.03, 0.23)
    img1, img2 = cam.render(*p1, rng), cam.render(*p2, rng)
    pts1 = cv2.goodFeaturesToTrack(img1, 400, 0.01, 8)
    assert pts1 is not None and len(pts1) > 300
    pts2, status, _ = cv2.calcOpticalFlowPyrLK(img1, img2, pts1, None, winSize=(21, 21), maxLevel=3)
    ok = status.ravel() == 1
    G_meas, _ = cv2.findHomography(pts1[ok], pts2[ok], cv2.RANSAC, 1.0)
    G_true = predicted_homography(cam, p1, p2, world.d_star_m)
    # Same as composing the renderer's texel->pixel maps:
    G_tex = cam.homography_texel_to_pixel(*p2) @ np.linalg.inv(cam.homography_texel_to_pixel(*p1))
    np.testing.assert_allclose(G_tex / G_tex[2, 2], G_true, atol=1e-9)
    grid = np.stack(np.meshgrid(np.linspace(40, 600, 8), np.linspace(40, 440, 6)), -1).reshape(
        -1, 1, 2
    )
    a = cv2.perspectiveTransform(grid, G_meas).reshape(-1, 2)
    b = cv2.perspectiveTransform(grid, G_true).reshape(-1, 2)
    assert np.abs(a - b).max() < 0.25


def test_procedural_texture_is_corner_rich_everywhere() -> None:
    cam = CeilingCamera(WorldParams(texture_size_m=8.0), CameraParams())
    rng = np.random.default_rng(0)
    for pose in [(0.0, 0.0, 0.0), (3.9, -3.9, 1.0), (-2.0, 1.5, -0.5)]:  # incl. the tile seam
        img = cam.render(*pose, rng)
        for cell_rows in np.array_split(img, 4, axis=0):
            for cell in np.array_split(cell_rows, 4, axis=1):
                c = cv2.goodFeaturesToTrack(np.ascontiguousarray(cell), 50, 0.01, 8)
                assert c is not None and len(c) >= 10


def test_textureless_patch_is_flat_and_noise_is_added() -> None:
    world = WorldParams(texture_size_m=8.0, textureless_patches=(Patch(-1.0, -1.0, 1.0, 1.0),))
    cam = CeilingCamera(world, CameraParams(blur_sigma_px=0.0))
    img = cam.render(0.0, 0.0, 0.0, np.random.default_rng(0))
    centre = img[140:340, 220:420].astype(float)
    assert abs(centre.mean() - 128) < 0.5 and 1.2 < centre.std() < 1.8
    clean = cam.render(0.0, 0.0, 0.0)
    assert np.all(clean[140:340, 220:420] == 128)
    fresh = CeilingCamera(world, dataclasses.replace(CameraParams(), pixel_noise_bank=False))
    img2 = fresh.render(0.0, 0.0, 0.0, np.random.default_rng(0)).astype(float)
    assert 1.2 < img2[140:340, 220:420].std() < 1.8


def test_image_texture_from_file(tmp_path) -> None:
    tex, _ = dot_texture(size=1200)
    cv2.imwrite(str(tmp_path / "ceiling.png"), tex)
    world = WorldParams(texture="image", texture_image="ceiling.png")
    cam = CeilingCamera(world, CLEAN, str(tmp_path))
    np.testing.assert_array_equal(cam.ceiling.texture, tex)
    assert cam.render(0.2, 0.1, 0.3).shape == (480, 640)
    with pytest.raises(FileNotFoundError, match="texture_image"):
        CeilingCamera(dataclasses.replace(world, texture_image="nope.png"), CLEAN, str(tmp_path))


@pytest.mark.parametrize("tile", [200, 2000])  # smaller and larger than the footprint
def test_texture_tiles_periodically(tile) -> None:
    from graphnav.sim.render.ceiling import procedural_texture

    tex = procedural_texture(tile, 0.004, 1)
    cam = CeilingCamera(WorldParams(), CLEAN, texture=tex)
    period_m = tile * 0.004
    a = cam.render(0.1, 0.05, 0.3)
    b = cam.render(0.1 + period_m, 0.05 - 2 * period_m, 0.3)
    np.testing.assert_array_equal(a, b)
    assert a.std() > 30
