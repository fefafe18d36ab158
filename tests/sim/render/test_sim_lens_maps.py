"""Lens model (graphnav.sim.render.lens) and coarse-grid render maps (graphnav.sim.render.maps)."""

from __future__ import annotations

import cv2
import numpy as np

from graphnav.sim.render.lens import distort_normalized, undistort_pixels
from graphnav.sim.render.maps import grid_nodes, make_grid, upsample_block

K = np.array([[500.0, 0.0, 319.5], [0.0, 500.0, 239.5], [0.0, 0.0, 1.0]])
# ROS camera_calibration tutorial output (graphnav/configs/lab_realistic.toml)
D = np.array([-0.33758562758914146, 0.11161239414304096, -0.00021819272592442094,
              -3.029195446330518e-05, 0.0])  # fmt: skip


def test_distortion_matches_cv2_project_points() -> None:
    rng = np.random.default_rng(0)
    P = np.column_stack([rng.uniform(-1.0, 1.0, (200, 2)), np.ones(200)])
    uv_cv, _ = cv2.projectPoints(P, np.zeros(3), np.zeros(3), K, D)
    uv = distort_normalized(P[:, :2], D) * 500.0 + K[:2, 2]
    np.testing.assert_allclose(uv, uv_cv.reshape(-1, 2), atol=1e-9)


def test_undistort_inverts_the_model_over_the_image() -> None:
    uu, vv = np.meshgrid(np.linspace(-8, 648, 41), np.linspace(-8, 488, 31))
    uv = np.column_stack([uu.ravel(), vv.ravel()])
    xy = undistort_pixels(uv, K, D)
    back = distort_normalized(xy, D) * 500.0 + K[:2, 2]
    np.testing.assert_allclose(back, uv, atol=1e-7)
    # and agrees with OpenCV's own (iterative) inverse where that converges well
    ref = cv2.undistortPoints(uv.reshape(-1, 1, 2), K, D).reshape(-1, 2)
    centre = np.linalg.norm(uv - K[:2, 2], axis=1) < 200
    np.testing.assert_allclose(xy[centre], ref[centre], atol=1e-4)


def test_upsampling_reproduces_an_affine_map_exactly() -> None:
    g = 16
    u, v = grid_nodes(640, g), grid_nodes(480, g)
    uu, vv = np.meshgrid(u, v)
    coarse = np.stack([0.9 * uu + 0.2 * vv + 5.0, -0.3 * uu + 1.1 * vv - 2.0], axis=-1)
    for x0, x1, y0, y1 in [(0, 640, 0, 480), (100, 237, 33, 301), (600, 640, 470, 480)]:
        dense = upsample_block(coarse, g, x0, x1, y0, y1)
        X, Y = np.meshgrid(np.arange(x0, x1), np.arange(y0, y1))
        np.testing.assert_allclose(dense[..., 0], 0.9 * X + 0.2 * Y + 5.0, atol=2e-3)
        np.testing.assert_allclose(dense[..., 1], -0.3 * X + 1.1 * Y - 2.0, atol=2e-3)


def test_coarse_distortion_map_is_accurate() -> None:
    g = 8  # the default map_grid_px
    grid = make_grid(640, 480, g, lambda uv: undistort_pixels(uv, K, D))
    dense = upsample_block(np.ascontiguousarray(grid.rays[..., :2]), g, 0, 640, 0, 480)
    uu, vv = np.meshgrid(np.arange(640), np.arange(480))
    exact = undistort_pixels(np.column_stack([uu.ravel(), vv.ravel()]), K, D).reshape(480, 640, 2)
    err_px = np.abs(dense - exact).max() * 500.0  # normalised -> pinhole px
    assert err_px < 0.06, f"coarse-grid map error {err_px:.3f} px"
