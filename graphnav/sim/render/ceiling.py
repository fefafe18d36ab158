"""The ceiling: a tiled grey-level texture on the plane Z_world = d*.

Texel (a, b) = (column, row) of the texture array, centred on integer coordinates
(the OpenCV convention), lies at

    X_world = s (a - c_a),   Y_world = s (b - c_b),   Z_world = d*,

with ``s = world.metres_per_texel`` and (c_a, c_b) = (width / 2, height / 2): the world
origin is the middle of the tile, which repeats with its period (width s, height s).

Sources (``world.texture``): "procedural" (random rectangles and discs from
``world.texture_seed``, a square tile of side ``world.texture_size_m``), "tiles"
(acoustic tiles on a T-bar grid, graphnav.sim.render.tiles) or "image" (a grayscale file,
``world.texture_image`` relative to the config's folder; its size is (columns s, rows s)).
Texture-less patches (``world.textureless_patches``) are painted ``FLAT_GREY`` into the
tile. Rationale: docs/design/simulator.md "Ceiling texture".
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from graphnav.config.sim import Patch, WorldParams

__all__ = [
    "FLAT_GREY",
    "procedural_texture",
    "load_texture_image",
    "Ceiling",
    "paint_patches",
    "make_ceiling",
]

FLAT_GREY = 128


def procedural_texture(size_texels: int, metres_per_texel: float, seed: int) -> np.ndarray:
    """A corner-rich random texture, (size, size) uint8.

    Layers from coarse to fine: a background of ~1 m blocks, then rectangles of
    mean side 0.4 m, 0.16 m and 0.07 m and discs of radius 2-10 cm, each with a
    uniformly random grey level; every layer covers the tile about twice, so each
    camera footprint holds hundreds of L- and T-junctions at random positions.
    """
    if size_texels < 16:
        raise ValueError(f"texture size {size_texels} texels: must be >= 16")
    rng = np.random.default_rng([seed, 0x7E47])
    n = size_texels
    s = metres_per_texel
    # Background: coarse blocks with random offsets (nearest-neighbour upsampling).
    block = max(2, int(round(1.0 / s)))
    nb = n // block + 2
    coarse = rng.integers(40, 216, size=(nb, nb), dtype=np.uint8)
    tex = cv2.resize(coarse, (nb * block, nb * block), interpolation=cv2.INTER_NEAREST)
    off = rng.integers(0, block, size=2)
    tex = np.ascontiguousarray(tex[off[0] : off[0] + n, off[1] : off[1] + n])
    area = float(n * n)
    for mean_side_m in (0.4, 0.16, 0.07):
        side = max(2.0, mean_side_m / s)
        count = int(2.0 * area / (side * side))
        xy = rng.integers(0, n, size=(count, 2))
        wh = np.maximum(2, rng.uniform(0.5, 1.5, size=(count, 2)) * side).astype(np.int64)
        grey = rng.integers(0, 256, size=count)
        for (x0, y0), (w, h), g in zip(xy.tolist(), wh.tolist(), grey.tolist(), strict=True):
            cv2.rectangle(tex, (x0, y0), (x0 + w, y0 + h), g, thickness=-1)
    r_min, r_max = max(2.0, 0.02 / s), max(3.0, 0.10 / s)
    count = int(0.3 * area / (math.pi * ((r_min + r_max) / 2) ** 2))
    xy = rng.integers(0, n, size=(count, 2))
    radius = rng.uniform(r_min, r_max, size=count).astype(np.int64)
    grey = rng.integers(0, 256, size=count)
    for (x0, y0), r, g in zip(xy.tolist(), radius.tolist(), grey.tolist(), strict=True):
        cv2.circle(tex, (x0, y0), r, g, thickness=-1)
    return tex


def load_texture_image(path: str) -> np.ndarray:
    """Read a texture image as 8-bit grayscale; clear error naming the file."""
    img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    if img is None:
        raise FileNotFoundError(f"world.texture_image: cannot read image file {path!r}")
    if img.shape[0] < 16 or img.shape[1] < 16:
        raise ValueError(f"world.texture_image: {path!r} is smaller than 16x16 px")
    return np.ascontiguousarray(img)


@dataclass(frozen=True)
class Ceiling:
    """A texture tile and its placement on the ceiling plane.

    ``texture``: (rows, cols) uint8; ``metres_per_texel`` s; ``d_star_m`` height of
    the plane above the camera. Texel centre (a, b) <-> world (s (a - c_a),
    s (b - c_b), d*), periodic with the tile.
    """

    texture: np.ndarray
    metres_per_texel: float
    d_star_m: float
    # key of the texture in graphnav.sim.render.texture_cache (None: not cached, e.g. a texture
    # passed in by a test); arrays derived from the texture are cached under it too
    cache_key: tuple | None = None

    @property
    def centre_texel(self) -> tuple[float, float]:
        """(c_a, c_b): texel coordinates of the world origin."""
        return self.texture.shape[1] / 2.0, self.texture.shape[0] / 2.0

    def texel_to_world(self, ab_texel: np.ndarray) -> np.ndarray:
        """(N, 2) texel (a, b) -> (N, 2) world (X, Y) [m] (one tile, the one at the origin)."""
        c_a, c_b = self.centre_texel
        ab = np.asarray(ab_texel, dtype=float)
        s = self.metres_per_texel
        return np.column_stack([s * (ab[:, 0] - c_a), s * (ab[:, 1] - c_b)])

    @property
    def K_tex(self) -> np.ndarray:
        """Virtual texture camera: texel (a, b, 1) ~ K_tex @ (X, Y, d*)."""
        c_a, c_b = self.centre_texel
        f = self.d_star_m / self.metres_per_texel
        return np.array([[f, 0.0, c_a], [0.0, f, c_b], [0.0, 0.0, 1.0]])


def paint_patches(texture: np.ndarray, patches: Sequence[Patch], metres_per_texel: float) -> None:
    """Paint world-frame rectangles flat grey into ``texture`` in place (wrapped)."""
    rows, cols = texture.shape
    c_a, c_b = cols / 2.0, rows / 2.0
    s = metres_per_texel
    for p in patches:
        a0 = int(math.floor(p.x_min_m / s + c_a))
        a1 = int(math.ceil(p.x_max_m / s + c_a))
        b0 = int(math.floor(p.y_min_m / s + c_b))
        b1 = int(math.ceil(p.y_max_m / s + c_b))
        cols_idx = np.arange(a0, a1 + 1) % cols
        rows_idx = np.arange(b0, b1 + 1) % rows
        texture[np.ix_(rows_idx, cols_idx)] = FLAT_GREY


def make_ceiling(
    world: WorldParams, base_dir: str = ".", texture: np.ndarray | None = None
) -> Ceiling:
    """Build the ceiling from [world]; ``texture`` (uint8 2-D) overrides the source (tests)."""
    from graphnav.config import Config, resolve_path

    if texture is not None:
        tex = np.array(texture, dtype=np.uint8, copy=True)
        if tex.ndim != 2:
            raise ValueError(f"texture: expected a 2-D uint8 array, got shape {tex.shape}")
    elif world.texture == "image":
        if not world.texture_image:
            raise ValueError('world.texture_image: required when world.texture = "image"')
        path = resolve_path(Config(base_dir=base_dir), world.texture_image)
        tex = load_texture_image(str(path))
    else:
        tex, key = _built_texture(world)
        return Ceiling(texture=tex, metres_per_texel=world.metres_per_texel,
                       d_star_m=world.d_star_m, cache_key=key)  # fmt: skip
    paint_patches(tex, world.textureless_patches, world.metres_per_texel)
    return Ceiling(texture=tex, metres_per_texel=world.metres_per_texel, d_star_m=world.d_star_m)


def _built_texture(world: WorldParams) -> tuple[np.ndarray, tuple]:
    """The "tiles" or "procedural" texture of [world] (textureless patches painted), from
    graphnav.sim.render.texture_cache (read-only); and its cache key."""
    from graphnav.sim.render.texture_cache import cached_texture

    patches = tuple((p.x_min_m, p.y_min_m, p.x_max_m, p.y_max_m) for p in world.textureless_patches)
    if world.texture == "tiles":
        key = ("tiles", world.texture_size_m, world.metres_per_texel, world.tile_size_m,
               world.texture_seed, patches)  # fmt: skip
    else:
        key = ("procedural", int(round(world.texture_size_m / world.metres_per_texel)),
               world.metres_per_texel, world.texture_seed, patches)  # fmt: skip

    def build() -> np.ndarray:
        if world.texture == "tiles":
            from graphnav.sim.render.tiles import tiles_texture

            tex = tiles_texture(
                world.texture_size_m, world.metres_per_texel, world.tile_size_m,
                world.texture_seed,
            )  # fmt: skip
        else:
            n = int(round(world.texture_size_m / world.metres_per_texel))
            tex = procedural_texture(n, world.metres_per_texel, world.texture_seed)
        paint_patches(tex, world.textureless_patches, world.metres_per_texel)
        return tex

    return cached_texture(key, build), key
