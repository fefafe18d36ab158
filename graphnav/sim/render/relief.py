"""A ceiling that is not one plane: relief patches, each on its own plane.

A patch is a world-frame rectangle [x_min, x_max] x [y_min, y_max] on the plane
Z_world = d* + dz ([world] ``relief_patches``, :class:`graphnav.config.sim.ReliefPatch`):
dz > 0 recessed above the ceiling plane, dz < 0 hanging below it. The renderer
composites the patches far to near (graphnav.sim.render.relief_paint); this module
builds their surfaces and the random placement.

Patch surfaces: texel (a, b) centred at X = X_0 + s a, Y = Y_0 + s b on the ceiling
texture's own texel grid (X_0 = s (a_0 - c_a), a_0 = floor(x_min / s + c_a),
graphnav.sim.render.ceiling). Kinds: "texture" (the ceiling texture of the rectangle,
displaced), "light" (a 255 diffuser in a 2 cm frame of grey 90; it saturates the sensor,
graphnav.sim.render.sensor_output), "vent" (25 mm-pitch slats in a 2 cm frame),
"fixture" (light grey with a 1 cm dark rim).

Random placement: ``relief_random_count`` patches, uniform in a square of side
``relief_area_m`` centred on the origin, from the stream ("camera.relief",
world.texture_seed), so every run seed sees the same ceiling. Kinds, sizes, depths and
probabilities model a suspended office ceiling (docs/design/simulator.md "Relief").
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from graphnav.config.sim import ReliefPatch

__all__ = [
    "EMITTER_MIN_GREY",
    "PatchSurface",
    "random_patches",
    "texel_origin",
    "surface_texture",
    "build_surfaces",
]

_KINDS = ("light", "vent", "texture", "fixture")
EMITTER_MIN_GREY = 173
_KIND_P = (0.3, 0.15, 0.4, 0.15)


@dataclass(frozen=True)
class PatchSurface:
    """A relief patch ready to render: its rectangle, plane depth and surface texture.

    ``depth_m`` = d* + dz (distance of its plane above the camera height);
    ``texture`` (rows, cols) uint8 grey with a one-texel edge border, texel (a, b)
    centred at (origin_x_m + s a, origin_y_m + s b); ``saturates`` for light panels.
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
    metres_per_texel: float

    @cached_property
    def bounds_texels(self) -> tuple[float, float, float, float]:
        """(a_lo, a_hi, b_lo, b_hi): the rectangle in the patch's texel coordinates."""
        s = self.metres_per_texel
        return ((self.x_min_m - self.origin_x_m) / s, (self.x_max_m - self.origin_x_m) / s,
                (self.y_min_m - self.origin_y_m) / s,
                (self.y_max_m - self.origin_y_m) / s)  # fmt: skip


def random_patches(count: int, area_m: float, rng: np.random.Generator) -> tuple[ReliefPatch, ...]:
    """``count`` patches of the kinds and figures of docs/design/simulator.md "Relief",
    uniformly placed."""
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


def build_surfaces(
    patches: Sequence[ReliefPatch],
    d_star_m: float,
    ceiling_texture: np.ndarray,
    metres_per_texel: float,
) -> list[PatchSurface]:
    """Surfaces of ``patches``, sorted far to near (the painter's order).

    Each surface's ``texture`` is the patch's grey padded by one edge texel. The renderer
    (graphnav.sim.render.relief_paint) samples it with one bilinear remap and draws the
    patch where the pixel's ray meets the rectangle itself (its texel map against
    ``bounds_texels``). A light's emitter is where its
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
        ox = s * (a0 - 1 - t_cols / 2.0)  # centre of texel (0, 0) of the padded texture
        oy = s * (b0 - 1 - t_rows / 2.0)
        value = np.pad(tex, 1, mode="edge")
        out.append(
            PatchSurface(p.x_min_m, p.y_min_m, p.x_max_m, p.y_max_m, depth, ox, oy, value,
                         emitter is not None, s)
        )  # fmt: skip
    out.sort(key=lambda ps: -ps.depth_m)
    return out
