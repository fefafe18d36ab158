"""A ceiling that is not one plane: relief patches, each on its own plane.

A patch is a world-frame rectangle [x_min, x_max] x [y_min, y_max] on the plane
Z_world = d* + dz ([world] ``relief_patches``, :class:`graphnav.config.sim.ReliefPatch`):
dz > 0 recessed above the ceiling plane, dz < 0 hanging below it (nearer the camera).
The renderer (graphnav.sim.render.camera; its relief compositing: graphnav.sim.render.relief_paint)
maps every pixel onto each patch's own plane (graphnav.sim.render.maps), so a point on a
patch projects by its own depth and features on it violate the single-plane homography
the front-end fits. Compositing is
a painter's algorithm: the base plane, then the patches from the farthest to the
nearest; a pixel shows a patch where its ray meets the patch's rectangle. The side walls
of recesses (and the rim occluding part of a recess at oblique view) are not drawn:
at the 5-10 cm depths below they hide at most 10 cm x tan(33 deg) = 6.5 cm at the image
border.

Patch surfaces (texel (a, b) centred at X = X_0 + s a, Y = Y_0 + s b, on the ceiling
texture's own texel grid: X_0 = s (a_0 - c_a), a_0 = floor(x_min / s + c_a), see
graphnav.sim.render.ceiling; s = world.metres_per_texel):

* "texture": the ceiling texture of that rectangle, displaced to the patch's plane
  (a tegular tile face, a hatch);
* "light": a bright diffuser (255) in a 2 cm grey housing frame; the diffuser saturates
  the sensor whatever the exposure (graphnav.sim.render.sensor_output applies it after the gain);
* "vent": a grille of 25 mm-pitch slats in a 2 cm frame;
* "fixture": a plain light-grey housing with a 1 cm dark rim.

Procedural placement (``relief_random_count`` patches, uniformly in a square of side
``relief_area_m`` centred on the origin) from the stream ("camera.relief",
world.texture_seed): the ceiling belongs to the lab, so every run seed sees the same
one. Kinds and figures (typical suspended office ceiling):

* light troffer 600 x 1200 mm (the "2x4" lay-in fixture of the 600 mm grid,
  EN 13964 / ASTM C635 module), recessed 50-100 mm (lay-in troffer housings are
  ~90-130 mm deep, the diffuser sits above the grid face), probability 0.3;
* return-air vent 600 x 600 mm, recessed 50-100 mm, probability 0.15;
* tile relief 600 x 600 mm, face 6-19 mm below the grid (tegular tile edge details are
  6-19 mm deep, e.g. Armstrong "Angled/Beveled Tegular" 15/16" grid data), p 0.4;
* fixture 100-300 mm square (smoke detector, speaker, sprinkler escutcheon) hanging
  20-60 mm below, probability 0.15.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from graphnav.config.sim import ReliefPatch

_KINDS = ("light", "vent", "texture", "fixture")
EMITTER_MIN_GREY = 173
_KIND_P = (0.3, 0.15, 0.4, 0.15)


@dataclass(frozen=True)
class PatchSurface:
    """A relief patch ready to render: its rectangle, plane depth and surface texture.

    ``depth_m`` = d* + dz (distance of its plane above the camera height);
    ``texture`` (rows, cols) uint8 grey, texel (a, b) centred at
    (origin_x_m + s a, origin_y_m + s b); ``saturates`` for light panels; ``layers``
    (rows, cols, 2) uint8: grey and coverage alpha (:func:`build_surfaces`).
    """

    x_min_m: float
    y_min_m: float
    x_max_m: float
    y_max_m: float
    depth_m: float
    origin_x_m: float
    origin_y_m: float
    texture: np.ndarray
    saturates: bool
    layers: np.ndarray
    metres_per_texel: float

    @cached_property
    def bounds_texels(self) -> tuple[float, float, float, float]:
        """(a_lo, a_hi, b_lo, b_hi): the rectangle in the patch's texel coordinates."""
        s = self.metres_per_texel
        return ((self.x_min_m - self.origin_x_m) / s, (self.x_max_m - self.origin_x_m) / s,
                (self.y_min_m - self.origin_y_m) / s,
                (self.y_max_m - self.origin_y_m) / s)  # fmt: skip

    @property
    def centre_m(self) -> tuple[float, float]:
        return 0.5 * (self.x_min_m + self.x_max_m), 0.5 * (self.y_min_m + self.y_max_m)

    @property
    def half_diagonal_m(self) -> float:
        return 0.5 * math.hypot(self.x_max_m - self.x_min_m, self.y_max_m - self.y_min_m)


def random_patches(count: int, area_m: float, rng: np.random.Generator) -> tuple[ReliefPatch, ...]:
    """``count`` patches of the kinds and figures of the module docstring, uniformly placed."""
    out = []
    for _ in range(count):
        kind = _KINDS[int(rng.choice(len(_KINDS), p=_KIND_P))]
        if kind == "light":
            w, h = (0.6, 1.2) if rng.random() < 0.5 else (1.2, 0.6)
            dz = float(rng.uniform(0.05, 0.10))
        elif kind == "vent":
            w = h = 0.6
            dz = float(rng.uniform(0.05, 0.10))
        elif kind == "texture":
            w = h = 0.6
            dz = -float(rng.uniform(0.006, 0.019))
        else:
            w = h = float(rng.uniform(0.10, 0.30))
            dz = -float(rng.uniform(0.02, 0.06))
        cx, cy = rng.uniform(-area_m / 2.0, area_m / 2.0, size=2).tolist()
        out.append(ReliefPatch(cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2, dz, kind))
    return tuple(out)


def _frame(tex: np.ndarray, width_texels: int, grey: int) -> None:
    k = max(1, width_texels)
    tex[:k, :] = grey
    tex[-k:, :] = grey
    tex[:, :k] = grey
    tex[:, -k:] = grey


def texel_origin(
    patch: ReliefPatch, texture_shape: tuple[int, int], metres_per_texel: float
) -> tuple[int, int, int, int]:
    """(a0, b0, cols, rows): first ceiling texel and size of the patch's texel grid."""
    s = metres_per_texel
    t_rows, t_cols = texture_shape
    a0 = int(math.floor(patch.x_min_m / s + t_cols / 2.0))
    b0 = int(math.floor(patch.y_min_m / s + t_rows / 2.0))
    cols = int(math.ceil(patch.x_max_m / s + t_cols / 2.0)) - a0 + 1
    rows = int(math.ceil(patch.y_max_m / s + t_rows / 2.0)) - b0 + 1
    return a0, b0, max(2, cols), max(2, rows)


def surface_texture(
    patch: ReliefPatch, ceiling_texture: np.ndarray, metres_per_texel: float
) -> tuple[np.ndarray, np.ndarray | None]:
    """(texture, emitter mask or None) of a patch (module docstring)."""
    s = metres_per_texel
    a0, b0, cols, rows = texel_origin(patch, ceiling_texture.shape, s)
    if patch.kind == "texture":
        t_rows, t_cols = ceiling_texture.shape
        idx_r = np.arange(b0, b0 + rows) % t_rows
        idx_c = np.arange(a0, a0 + cols) % t_cols
        return np.ascontiguousarray(ceiling_texture[np.ix_(idx_r, idx_c)]), None
    if patch.kind == "light":
        tex = np.full((rows, cols), 255, np.uint8)
        _frame(tex, int(round(0.02 / s)), 90)
        return tex, tex == 255
    if patch.kind == "vent":
        a = np.arange(cols) * s
        slats = np.where((a % 0.025) < 0.0125, 170, 60).astype(np.uint8)
        tex = np.ascontiguousarray(np.broadcast_to(slats, (rows, cols)))
        _frame(tex, int(round(0.02 / s)), 150)
        return tex, None
    tex = np.full((rows, cols), 215, np.uint8)
    _frame(tex, int(round(0.01 / s)), 50)
    return tex, None


def coverage(n: int, lo: float, hi: float) -> np.ndarray:
    """Fraction (n,) of texel i's footprint [i - 0.5, i + 0.5] inside [lo, hi]."""
    i = np.arange(n, dtype=float)
    return np.clip(np.minimum(i + 0.5, hi) - np.maximum(i - 0.5, lo), 0.0, 1.0)


def build_surfaces(
    patches: Sequence[ReliefPatch],
    d_star_m: float,
    ceiling_texture: np.ndarray,
    metres_per_texel: float,
) -> list[PatchSurface]:
    """Surfaces of ``patches``, sorted far to near (the painter's order).

    Each surface's ``layers`` (rows + 2, cols + 2, 2) uint8 hold the surface grey and its
    coverage alpha (255 x the fraction of each texel inside the rectangle; 0 on a one-
    texel border). The renderer (graphnav.sim.render.relief_paint, since issue 16) samples the grey
    with one bilinear remap and draws the patch where the pixel's ray meets the
    rectangle itself (the test on its texel map against ``bounds_texels``); before, it
    also remapped the alpha and drew where alpha >= 128, which put the edges within
    about a quarter texel (1 mm) of the true ones (on lab_realistic.toml images the
    change moves 0.9 % of the pixels, PSNR 45.9 dB). A light's emitter is where its
    sampled grey is at least ``EMITTER_MIN_GREY`` (half-way between the 255 diffuser
    and its 90 frame).
    """
    out = []
    s = metres_per_texel
    t_rows, t_cols = ceiling_texture.shape
    for p in patches:
        depth = d_star_m + p.dz_m
        if not depth > 0.05:
            raise ValueError(
                f"world.relief_patches: a patch at dz_m = {p.dz_m} is within 5 cm of the camera"
            )
        tex, emitter = surface_texture(p, ceiling_texture, s)
        a0, b0, _, _ = texel_origin(p, ceiling_texture.shape, s)
        ox = s * (a0 - 1 - t_cols / 2.0)  # centre of texel (0, 0) of the padded layers
        oy = s * (b0 - 1 - t_rows / 2.0)
        value = np.pad(tex, 1, mode="edge")
        rows, cols = value.shape
        alpha = np.outer(
            coverage(rows, (p.y_min_m - oy) / s, (p.y_max_m - oy) / s),
            coverage(cols, (p.x_min_m - ox) / s, (p.x_max_m - ox) / s),
        )
        layers = [value, np.rint(255.0 * alpha).astype(np.uint8)]
        out.append(
            PatchSurface(p.x_min_m, p.y_min_m, p.x_max_m, p.y_max_m, depth, ox, oy, value,
                         emitter is not None, np.ascontiguousarray(np.dstack(layers)), s)
        )  # fmt: skip
    out.sort(key=lambda ps: -ps.depth_m)
    return out
