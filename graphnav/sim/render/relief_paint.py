"""Compositing of the relief patches (graphnav.sim.render.relief) into a rendered ceiling image.

The map path of :class:`graphnav.sim.render.camera.CeilingCamera` renders the base ceiling, then
hands the image to :meth:`ReliefPainter.paint` with the rays of the coarse grid's nodes
and the row poses of the middle of the exposure (the relief is not motion-blurred).
Every node's ray is intersected with the plane of each relief patch and upsampled
(graphnav.sim.render.maps), the patch's grey sampled with one bilinear cv2.remap per
patch in view, and the patches composited far to near (docs/design/simulator.md
"Relief"); the light-emitter mask comes back for the camera to saturate after the gain
(graphnav.sim.render.sensor_output). With ``antialias`` = "prefilter" each patch's
surface is pre-filtered with the pixel aperture at its own depth
(graphnav.sim.render.prefilter). Each patch is drawn on the pixel block of the grid
cells whose node hull meets its rectangle (conservative: the block holds every pixel of
the patch, tests/sim/render/test_relief_paint.py); docs/results/relief_paint.md.

On the map path of a single render (``motion_blur`` "fold" or "mid", or a still
exposure) the camera composites the relief into the base plane's own remap instead
(:meth:`ReliefPainter.write_maps`): the patch surfaces are packed once into an
:attr:`ReliefPainter.atlas` that the camera keeps in the remap's source image below the
base texture, each patch's texel map (offset to its place in the atlas) is written into
the base maps where the patch is shown, and one cv2.remap draws base and patches
(docs/design/simulator.md "Relief").
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np

from graphnav.sim.render.maps import CoarseGrid
from graphnav.sim.render.prefilter import prefilter_sigma_texels, prefilter_texture
from graphnav.sim.render.relief import EMITTER_MIN_GREY, PatchSurface

__all__ = [
    "ATLAS_GAP_TEXELS",
    "HULL_CELLS",
    "ReliefPainter",
    "pack_atlas",
]

# side of the super-cells of the visibility test, in grid cells: the pixel blocks are
# whole super-cells (docs/results/relief_paint.md: 2 beats 1, 3 and 4)
HULL_CELLS = 2
# slack of the hull test [texels]: covers the float32 node maps and their upsampling
_HULL_EPS_TEXELS = 1e-2
# zero texels around each surface in the atlas: a bilinear sample of a shown pixel
# reads at most the surface's one-texel edge border (graphnav.sim.render.relief)
ATLAS_GAP_TEXELS = 2
# a patch to draw: (index, pixel block (x0, x1, y0, y1), x map, y map, inside mask)
_Drawn = tuple[int, tuple[int, int, int, int], np.ndarray, np.ndarray, np.ndarray]


class ReliefPainter:
    """Paints the relief patches ``surfaces`` (far to near) into the camera's images.

    ``grid``: the camera's coarse grid (render resolution); ``size_px`` (width, height) of
    the render; ``metres_per_texel``: the ceiling's texel size s; ``f_render_px``: the
    smaller focal length at render resolution (kept for the callers; the blocks need no
    focal-length margin); ``prefilter_f_px``: the focal length of the pixel-aperture
    pre-filter of the patch surfaces, None = sampled unfiltered (``antialias`` =
    "supersample"); ``atlas_width``: the width [texels] to pack the :attr:`atlas` to
    (at least the widest surface plus its gaps).
    """

    def __init__(
        self,
        surfaces: Sequence[PatchSurface],
        grid: CoarseGrid,
        size_px: tuple[int, int],
        metres_per_texel: float,
        f_render_px: float,
        prefilter_f_px: float | None = None,
        atlas_width: int = 2048,
    ) -> None:
        self.surfaces: list[PatchSurface] = list(surfaces)
        self._grid = grid
        self._size = size_px
        self._s = metres_per_texel
        self._f_px = f_render_px
        s = metres_per_texel
        # grey of each patch surface, sampled with one bilinear remap per patch in view
        if prefilter_f_px is None:
            self._surface_tex = [np.ascontiguousarray(ps.texture) for ps in surfaces]
        else:
            self._surface_tex = []
            for ps in surfaces:
                sig = prefilter_sigma_texels(ps.depth_m, prefilter_f_px, s)
                self._surface_tex.append(prefilter_texture(ps.texture, sig, wrap=False))
        self._depth = np.array([ps.depth_m for ps in surfaces], float)
        self._surface_rects = np.array(
            [[ps.x_min_m, ps.x_max_m, ps.y_min_m, ps.y_max_m] for ps in surfaces]
        ).reshape(-1, 4)
        self._depth_texels = (self._depth / s).tolist()
        # the rectangles widened by the hull test's slack, (4, P): x_min - eps, x_max +
        # eps, y_min - eps, y_max + eps [m] (_blocks)
        eps = _HULL_EPS_TEXELS * s
        self._rect_eps = np.ascontiguousarray((self._surface_rects + [-eps, eps, -eps, eps]).T)
        self._neg_origin = [(-ps.origin_x_m / s, -ps.origin_y_m / s) for ps in surfaces]
        # inside test |t - centre| <= half on the float32 bounds of each rectangle
        self._centre: list[tuple[float, float]] = []
        self._half: list[tuple[float, float]] = []
        for ps in surfaces:
            a_lo, a_hi, b_lo, b_hi = (float(np.float32(b)) for b in ps.bounds_texels)
            self._centre.append((0.5 * (a_lo + a_hi), 0.5 * (b_lo + b_hi)))
            self._half.append((0.5 * (a_hi - a_lo), 0.5 * (b_hi - b_lo)))
        self._saturates = [ps.saturates for ps in surfaces]
        self._cols = _super_cell_pixels(grid.u, size_px[0])
        self._rows = _super_cell_pixels(grid.v, size_px[1])
        self._kernel = np.ones((HULL_CELLS + 1, HULL_CELLS + 1), np.uint8)
        # the surfaces packed into one image (write_maps); (column, row) of each one's
        # texel (0, 0)
        self.atlas, self._atlas_pos = pack_atlas(self._surface_tex, atlas_width)
        # (rays_M, r_x / r_z, r_y / r_z) of the last rays (_drawn)
        self._slopes: tuple[np.ndarray | None, np.ndarray, np.ndarray] = (
            None,
            np.empty(0),
            np.empty(0),
        )

    def paint(
        self, img: np.ndarray, rays_M: np.ndarray, th: np.ndarray, cx: np.ndarray,
        cy: np.ndarray,
    ) -> np.ndarray | None:  # fmt: skip
        """Composite the relief patches into ``img`` in place; the light-emitter mask or None.

        ``rays_M`` (nv, nu, 3): the node rays rotated by M (graphnav.sim.render.maps);
        ``th``, ``cx``, ``cy`` (nv, 1): the camera's heading and centre per grid row.
        Each patch shown (:meth:`_drawn`) is sampled from its surface with one bilinear
        cv2.remap of its pixel block and copied where it is inside its rectangle.
        """
        light = None
        for k, (x0, x1, y0, y1), tx, ty, inside8 in self._drawn(rays_M, th, cx, cy, None):
            grey = cv2.remap(self._surface_tex[k], tx, ty, cv2.INTER_LINEAR,
                             borderMode=cv2.BORDER_CONSTANT)  # fmt: skip
            cv2.copyTo(grey, inside8, img[y0:y1, x0:x1])
            # the emitter mask as uint8 0 / 1 (a bool view at the end), updated in place on
            # the block
            if light is not None:  # a nearer patch hides the emitters behind it
                lroi = light[y0:y1, x0:x1]
                cv2.subtract(lroi, inside8, dst=lroi)  # 1 - 255 saturates to 0
            if self._saturates[k]:
                if light is None:
                    light = np.zeros(img.shape, np.uint8)
                lroi = light[y0:y1, x0:x1]
                # grey >= EMITTER_MIN_GREY (uint8: > EMITTER_MIN_GREY - 1) -> 1
                emit = cv2.threshold(grey, EMITTER_MIN_GREY - 1, 1, cv2.THRESH_BINARY)[1]
                cv2.bitwise_and(emit, inside8, dst=emit)
                cv2.bitwise_or(lroi, emit, dst=lroi)
        return None if light is None else light.view(np.bool_)

    def write_maps(
        self, map_x: np.ndarray, map_y: np.ndarray, rays_M: np.ndarray, th: np.ndarray,
        cx: np.ndarray, cy: np.ndarray, atlas_origin: tuple[int, int],
    ) -> tuple[np.ndarray, tuple[int, int, int, int]] | None:  # fmt: skip
        """Write the patches' texel maps into the remap maps ``map_x``, ``map_y`` (H, W)
        float32, in place, where each patch is shown (far to near); the emitter candidates
        (a uint8 mask, 255 where the pixel shows a light panel, and its bounding block
        (x0, x1, y0, y1)), or None without a light in view.

        ``atlas_origin`` (column, row): where the :attr:`atlas` sits in the remap's source
        image; the written maps point into it. ``rays_M``, ``th``, ``cx``, ``cy`` as in
        :meth:`paint`. The remap of the source then draws the patches' grey as
        :meth:`paint` does; :meth:`emitters` gives the light-emitter mask from it.
        """
        label = None
        box = [map_x.shape[1], 0, map_x.shape[0], 0]
        for k, (x0, x1, y0, y1), tx, ty, inside8 in self._drawn(
            rays_M, th, cx, cy, atlas_origin
        ):  # fmt: skip
            cv2.copyTo(tx, inside8, map_x[y0:y1, x0:x1])
            cv2.copyTo(ty, inside8, map_y[y0:y1, x0:x1])
            if label is not None:  # a nearer patch hides the emitters behind it
                lroi = label[y0:y1, x0:x1]
                cv2.subtract(lroi, inside8, dst=lroi)
            if self._saturates[k]:
                if label is None:
                    label = np.zeros(map_x.shape, np.uint8)
                lroi = label[y0:y1, x0:x1]
                cv2.bitwise_or(lroi, inside8, dst=lroi)
                box = [min(box[0], x0), max(box[1], x1), min(box[2], y0), max(box[3], y1)]
        return None if label is None else (label, (box[0], box[1], box[2], box[3]))

    @staticmethod
    def emitters(
        img: np.ndarray, candidates: tuple[np.ndarray, tuple[int, int, int, int]] | None
    ) -> np.ndarray | None:  # fmt: skip
        """The light-emitter mask (bool, ``img``'s shape) of the image remapped with the
        maps of :meth:`write_maps`, from its emitter ``candidates``: the pixels showing a
        light panel whose grey is at least EMITTER_MIN_GREY (as :meth:`paint`)."""
        if candidates is None:
            return None
        label, (x0, x1, y0, y1) = candidates
        light = np.zeros(img.shape, np.uint8)
        roi = light[y0:y1, x0:x1]
        cv2.threshold(img[y0:y1, x0:x1], EMITTER_MIN_GREY - 1, 1, cv2.THRESH_BINARY, dst=roi)
        cv2.bitwise_and(roi, label[y0:y1, x0:x1], dst=roi)
        return light.view(np.bool_)

    def _drawn(
        self, rays_M: np.ndarray, th: np.ndarray, cx: np.ndarray, cy: np.ndarray,
        atlas_origin: tuple[int, int] | None,
    ) -> list[_Drawn]:  # fmt: skip
        """The patches to draw, far to near: (index, pixel block, x map, y map, inside
        mask uint8 0 / 255) each, the maps in the surface's texels (``atlas_origin`` None)
        or the atlas's at ``atlas_origin``.

        A plane at depth d is met at (X, Y) = c + d (o_x, o_y), o the ray offsets at unit
        depth (shared by every plane). Patches that cannot be in view are skipped by the
        footprint's world-frame box at their depth, then each patch's pixel block is the
        bounding box of the super-cells (:data:`HULL_CELLS` grid cells a side) whose node
        hull, [min, max] of d o + c over their nodes and rows, meets the rectangle: an
        upsampled map is a convex combination of its cell's nodes, so a pixel outside
        every such super-cell is outside the patch.
        """
        nv, nu = rays_M.shape[:2]
        if self._slopes[0] is not rays_M:  # (r_x / r_z, r_y / r_z), kept with the rays
            lam = 1.0 / rays_M[..., 2]
            self._slopes = (rays_M, rays_M[..., 0] * lam, rays_M[..., 1] * lam)
        _, rx, ry = self._slopes
        c, sn = np.cos(th), np.sin(th)
        o = np.empty((nv, nu, 2))
        np.subtract(c * rx, sn * ry, out=o[..., 0])
        np.add(sn * rx, c * ry, out=o[..., 1])
        cand = self._world_frame_visible(o, cx, cy)
        if len(cand) == 0:
            return []
        blocks = self._blocks(cand, o, np.concatenate([cx, cy], axis=1))
        # node maps in texels: t = (d o + c - origin) / s = (d / s) o + c / s - origin / s
        cs = np.empty((nv, nu, 2))
        cs[..., 0] = cx * (1.0 / self._s)
        cs[..., 1] = cy * (1.0 / self._s)
        out = []
        for k, block in zip(cand.tolist(), blocks, strict=True):
            if block is not None:
                shift = (0, 0) if atlas_origin is None else (
                    atlas_origin[0] + self._atlas_pos[k][0],
                    atlas_origin[1] + self._atlas_pos[k][1],
                )  # fmt: skip
                out.append((k, block, *self._patch_maps(k, o, cs, block, shift)))
        return out

    def _world_frame_visible(self, o: np.ndarray, cx: np.ndarray, cy: np.ndarray) -> np.ndarray:
        """Indices of the patches whose rectangle meets the footprint's world-frame box at
        their depth (the first test of :meth:`_drawn`; ``o`` (nv, nu, 2) the ray offsets)."""
        ox, oy = o[..., 0], o[..., 1]
        ox_lo, ox_hi, oy_lo, oy_hi = ox.min(), ox.max(), oy.min(), oy.max()
        cx_lo, cx_hi, cy_lo, cy_hi = cx.min(), cx.max(), cy.min(), cy.max()
        rect = self._surface_rects  # (P, 4): x_min, x_max, y_min, y_max
        dp = self._depth
        vis = (rect[:, 1] >= cx_lo + dp * ox_lo) & (rect[:, 0] <= cx_hi + dp * ox_hi)
        vis &= (rect[:, 3] >= cy_lo + dp * oy_lo) & (rect[:, 2] <= cy_hi + dp * oy_hi)
        return np.flatnonzero(vis)

    def _blocks(
        self, cand: np.ndarray, o: np.ndarray, c_rows: np.ndarray
    ) -> list[tuple[int, int, int, int] | None]:
        """Pixel block (x0, x1, y0, y1) of each candidate, None when no super-cell's hull
        meets its rectangle (the hull test of :meth:`paint`).

        ``o`` (nv, nu, 2): the ray offsets; ``c_rows`` (nv, 2): the camera centre per row.
        The hulls of all super-cells come from one erosion and one dilation of the grid
        (float32; the slack of ``_HULL_EPS_TEXELS`` texels covers the rounding).
        """
        nv, nu = o.shape[:2]
        L, K = HULL_CELLS, self._kernel
        o32 = o.astype(np.float32)
        lo = cv2.erode(o32, K, anchor=(0, 0))[0 : nv - 1 : L, 0 : nu - 1 : L]
        hi = cv2.dilate(o32, K, anchor=(0, 0))[0 : nv - 1 : L, 0 : nu - 1 : L]
        c_lo = cv2.erode(c_rows, K[:, :1], anchor=(0, 0))[0 : nv - 1 : L, None]
        c_hi = cv2.dilate(c_rows, K[:, :1], anchor=(0, 0))[0 : nv - 1 : L, None]
        # the super-cell's hull of d o + c meets [x_min, x_max] x [y_min, y_max]: the
        # bounds (rect -+ eps - c) / d on o, c the row hull's far end per bound (4, J, 1)
        c4 = np.stack([c_hi[..., 0], c_lo[..., 0], c_hi[..., 1], c_lo[..., 1]])
        bnd = np.empty((4, len(cand), lo.shape[0], 1), np.float32)
        np.divide(self._rect_eps[:, cand, None, None] - c4[:, None],
                  self._depth[cand, None, None], out=bnd)  # fmt: skip
        hit = hi[..., 0] >= bnd[0]  # (P, J, I)
        hit &= lo[..., 0] <= bnd[1]
        hit &= hi[..., 1] >= bnd[2]
        hit &= lo[..., 1] <= bnd[3]
        cols_any = hit.any(axis=1)  # (P, I)
        rows_any = hit.any(axis=2)  # (P, J)
        n_i, n_j = cols_any.shape[1], rows_any.shape[1]
        ends = np.stack([
            cols_any.any(axis=1),
            cols_any.argmax(axis=1), n_i - 1 - cols_any[:, ::-1].argmax(axis=1),
            rows_any.argmax(axis=1), n_j - 1 - rows_any[:, ::-1].argmax(axis=1),
        ], axis=1).tolist()  # fmt: skip
        (xa, xb), (ya, yb) = self._cols, self._rows
        blocks: list[tuple[int, int, int, int] | None] = []
        for has, i0, i1, j0, j1 in ends:
            x0, x1, y0, y1 = xa[i0], xb[i1], ya[j0], yb[j1]
            blocks.append((x0, x1, y0, y1) if has and x0 < x1 and y0 < y1 else None)
        return blocks

    def _patch_maps(
        self, k: int, o: np.ndarray, cs: np.ndarray, block: tuple[int, int, int, int],
        shift: tuple[int, int],
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
        """(x map, y map, inside mask) of patch ``k`` on the pixel ``block`` (x0, x1, y0,
        y1): its texel coordinates plus ``shift`` (float32 views, one channel each) and the
        mask (uint8, 255 where the pixel is inside the rectangle).

        The node maps of the block's nodes only (float64, rounded to float32), each
        channel enlarged as graphnav.sim.render.maps.upsample_xy does (the same node block
        and crop).
        """
        x0, x1, y0, y1 = block
        g = self._grid.g
        # graphnav.sim.render.maps.node_index of the first and last pixel, in integers
        i0, i1 = (2 * x0 + g + 1) // (2 * g), (2 * x1 - 1 + g) // (2 * g) + 1
        j0, j1 = (2 * y0 + g + 1) // (2 * g), (2 * y1 - 1 + g) // (2 * g) + 1
        nx, ny = self._neg_origin[k]
        nodes = cv2.add(
            cv2.scaleAdd(o[j0 : j1 + 1, i0 : i1 + 1], self._depth_texels[k],
                         cs[j0 : j1 + 1, i0 : i1 + 1]),
            (nx + shift[0], ny + shift[1]), dtype=cv2.CV_32F,
        )  # fmt: skip
        size = ((i1 + 1 - i0) * g, (j1 + 1 - j0) * g)
        ox, oy = x0 - g * (i0 - 1), y0 - g * (j0 - 1)
        crop = (slice(oy, oy + (y1 - y0)), slice(ox, ox + (x1 - x0)))
        (cx, cy), (hx, hy) = self._centre[k], self._half[k]
        # the pixel shows the patch where its (upsampled) map lies in the rectangle:
        # |t - centre| <= half on both channels
        tx = cv2.resize(nodes[..., 0], size, interpolation=cv2.INTER_LINEAR)[crop]
        ty = cv2.resize(nodes[..., 1], size, interpolation=cv2.INTER_LINEAR)[crop]
        inside8 = cv2.compare(cv2.absdiff(tx, cx + shift[0]), hx, cv2.CMP_LE)
        in_y = cv2.compare(cv2.absdiff(ty, cy + shift[1]), hy, cv2.CMP_LE)
        return tx, ty, cv2.bitwise_and(inside8, in_y, dst=inside8)


def pack_atlas(
    surfaces: Sequence[np.ndarray], width: int
) -> tuple[np.ndarray, list[tuple[int, int]]]:  # fmt: skip
    """The surfaces (2-D uint8 each) packed on shelves into one zero image of ``width``
    columns (widened to the widest surface), :data:`ATLAS_GAP_TEXELS` apart and from the
    edges; (column, row) of each surface's texel (0, 0)."""
    gap = ATLAS_GAP_TEXELS
    width = max([width] + [t.shape[1] + 2 * gap for t in surfaces])
    pos, col, row, shelf = [], gap, gap, 0
    for t in surfaces:
        h, w = t.shape
        if col + w + gap > width:  # next shelf
            col, row, shelf = gap, row + shelf + gap, 0
        pos.append((col, row))
        col, shelf = col + w + gap, max(shelf, h)
    atlas = np.zeros((row + shelf + gap, width), np.uint8)
    for t, (c, r) in zip(surfaces, pos, strict=True):
        atlas[r : r + t.shape[0], c : c + t.shape[1]] = t
    return atlas, pos


def _super_cell_pixels(nodes_px: np.ndarray, size: int) -> tuple[list[int], list[int]]:
    """(first, stop) pixel of each super-cell along one axis of the grid.

    Cell i spans the pixels between nodes i and i + 1, [ceil(u_i), floor(u_(i+1))];
    super-cell I the cells HULL_CELLS I .. HULL_CELLS (I + 1) - 1 (clipped to the grid
    and to [0, size)).
    """
    n_cells = len(nodes_px) - 1
    L = HULL_CELLS
    first, stop = [], []
    for i in range(0, n_cells, L):
        last = min(i + L, n_cells)
        first.append(int(np.clip(np.ceil(nodes_px[i]), 0, size)))
        stop.append(int(np.clip(np.floor(nodes_px[last]) + 1, 0, size)))
    return first, stop
