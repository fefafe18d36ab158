"""A ceiling that repeats: 600 mm acoustic lay-in tiles on an exposed T-bar grid.

``world.texture = "tiles"``: a square tile of side ``world.texture_size_m`` (rounded to a
whole number of ceiling tiles so that it wraps seamlessly) of

* a grid of T-bars, 24 mm wide (the 15/16 in exposed grid of lay-in ceilings, e.g.
  Armstrong Prelude XL 15/16"; ASTM C635), painted white (grey 235), with a 1-texel
  shadow line (grey 150) along the tile edges (the tile face sits slightly above the
  grid flange);
* tiles of ``world.tile_size_m`` pitch (600 mm: EN 13964 metric module), off-white
  (grey 200 +- 3 per tile: batch shade variation), with low-contrast speckle: fissures
  and pinholes of 2-8 mm, 15-40 grey levels darker, covering ~8 % of the face (a
  "fine fissured" mineral-fibre face), softened by a 0.7-texel blur.

The speckle is near the noise floor of KLT at this resolution (4 mm texels, ~1 px), so
corners concentrate on the grid junctions, which repeat every 600 mm: the aliasing
hazard of a real office ceiling. Random draws from ``world.texture_seed``.
"""

from __future__ import annotations

import cv2
import numpy as np

__all__ = [
    "tiles_texture",
]


def tiles_texture(
    size_m: float, metres_per_texel: float, tile_m: float, seed: int
) -> np.ndarray:  # fmt: skip
    """(n, n) uint8 tile texture (module docstring); n = texels of a whole number of tiles."""
    s = metres_per_texel
    pitch = max(8, int(round(tile_m / s)))
    n_tiles = max(1, int(round(size_m / (pitch * s))))
    n = pitch * n_tiles
    rng = np.random.default_rng([seed, 0x711E5])
    shade = 200.0 + rng.uniform(-3.0, 3.0, size=(n_tiles, n_tiles))
    tex = np.kron(shade, np.ones((pitch, pitch))).astype(np.float32)
    # speckle: dark pits of 2-8 mm covering ~8 % of the face
    r_mean_texels = max(0.5, 0.0025 / s)
    count = int(0.08 * n * n / (np.pi * r_mean_texels**2))
    xy = rng.integers(0, n, size=(count, 2))
    radius = np.maximum(1, np.rint(rng.uniform(0.001, 0.004, size=count) / s)).astype(int)
    depth = rng.uniform(15.0, 40.0, size=count)
    pits = np.zeros((n, n), np.float32)
    for (x0, y0), r, d in zip(xy.tolist(), radius.tolist(), depth.tolist(), strict=True):
        cv2.circle(pits, (x0, y0), r, d, thickness=-1)
    tex -= pits
    tex = _blur_wrapped(tex, 0.7)
    # T-bar grid with a shadow line along the tile edges
    bar = max(1, int(round(0.024 / s)))
    idx = np.arange(n) % pitch
    on_bar = (idx < (bar + 1) // 2) | (idx >= pitch - bar // 2)
    shadow = (idx == (bar + 1) // 2) | (idx == pitch - bar // 2 - 1)
    tex[shadow, :] = 150.0
    tex[:, shadow] = 150.0
    tex[on_bar, :] = 235.0
    tex[:, on_bar] = 235.0
    return np.clip(np.rint(tex), 0, 255).astype(np.uint8)


def _blur_wrapped(img: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian blur of a periodic tile (wrapped borders)."""
    k = int(np.ceil(4 * sigma)) + 1
    padded = np.pad(img, k, mode="wrap")
    return cv2.GaussianBlur(padded, (0, 0), sigma)[k:-k, k:-k]
