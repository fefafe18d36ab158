"""Fast paths of the renderer (issue 16 item 2) equal their reference paths bit for bit.

Each fast path of graphnav.sim.camera is compared with the straightforward computation
it replaces, on inputs that reach its special cases (window rebuilds, tile wrap-around,
relief blocks fully inside a patch, constant-grey interiors).
"""

from __future__ import annotations

import numpy as np

from graphnav.sim.camera import WINDOW_SLACK_TEXELS, CeilingCamera
from graphnav.sim.params import CameraParams, WorldParams

WORLD = WorldParams(texture_size_m=4.0)  # a small tile: crops wrap around it


def test_cached_texture_window_gives_the_crop_of_the_tile() -> None:
    cam = CeilingCamera(WORLD, CameraParams(pixel_noise_std=0.0))
    n = cam.ceiling.texture.shape[0]
    k = WINDOW_SLACK_TEXELS
    # a drift inside one window, a jump that rebuilds it, crops across the tile's edge
    # (negative and beyond-the-tile origins: the periodic tile), sizes up to the tile
    requests = [(100, 80, 700, 500), (110, 85, 700, 500), (100 + k, 80 + k, 690, 490),
                (100 + 2 * k, 80, 700, 500), (-300, -250, 800, 600), (n - 50, n - 20, 400, 300),
                (3 * n + 7, -2 * n + 3, n, n - 1), (-300, -250, 800, 600)]  # fmt: skip
    built = []
    for a0, b0, w, h in requests:
        got = cam._sample_crop(a0, b0, w, h)
        built.append(cam._window[:2])
        want = cam._crop(a0, b0, w, h, cam._sample_tex, cam._sample_padded)
        assert got.shape == (h, w)
        np.testing.assert_array_equal(got, want)
    assert built[0] == built[1] == built[2]  # reused while the crops stay inside
    assert built[3] != built[2] and len(set(built)) >= 5  # rebuilt when they leave it
