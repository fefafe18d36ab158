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
(graphnav.sim.render.prefilter). The culling and block-wise forms give the pixels of
the plain forms exactly (tests/sim/render/test_render_fast_paths.py).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import cv2
import numpy as np

from graphnav.sim.render.maps import CoarseGrid, upsample_channels
from graphnav.sim.render.prefilter import prefilter_sigma_texels, prefilter_texture
from graphnav.sim.render.relief import EMITTER_MIN_GREY, PatchSurface

__all__ = [
    "ReliefPainter",
]


class ReliefPainter:
    """Paints the relief patches ``surfaces`` (far to near) into the camera's images.

    ``grid``: the camera's coarse grid (render resolution); ``size_px`` (width, height) of
    the render; ``metres_per_texel``: the ceiling's texel size s; ``f_render_px``: the
    smaller focal length at render resolution (the near-node margin);
    ``prefilter_f_px``: the focal length of the pixel-aperture pre-filter of the patch
    surfaces, None = sampled unfiltered (``antialias`` = "supersample").
    """

    def __init__(
        self,
        surfaces: Sequence[PatchSurface],
        grid: CoarseGrid,
        size_px: tuple[int, int],
        metres_per_texel: float,
        f_render_px: float,
        prefilter_f_px: float | None = None,
    ) -> None:
        self.surfaces: list[PatchSurface] = list(surfaces)
        self._grid = grid
        self._grid_uv = (grid.u.tolist(), grid.v.tolist())
        self._size = size_px
        self._s = metres_per_texel
        self._f_px = f_render_px
        # grey of each patch surface, sampled with one bilinear remap per patch in view
        if prefilter_f_px is None:
            self._surface_tex = [np.ascontiguousarray(ps.texture) for ps in surfaces]
        else:
            self._surface_tex = []
            for ps in surfaces:
                sig = prefilter_sigma_texels(ps.depth_m, prefilter_f_px, metres_per_texel)
                self._surface_tex.append(prefilter_texture(ps.texture, sig, wrap=False))
        self._surface_params = np.array(
            [[ps.depth_m, ps.origin_x_m, ps.origin_y_m, *ps.bounds_texels] for ps in surfaces]
        ).reshape(-1, 7)
        self._surface_corners = np.array(
            [[[x, y] for x in (ps.x_min_m, ps.x_max_m) for y in (ps.y_min_m, ps.y_max_m)]
             for ps in surfaces]
        ).reshape(-1, 4, 2)  # fmt: skip
        self._surface_bounds = [ps.bounds_texels for ps in surfaces]
        self._surface_rects = np.array(
            [[ps.x_min_m, ps.x_max_m, ps.y_min_m, ps.y_max_m] for ps in surfaces]
        ).reshape(-1, 4)

    def paint(
        self, img: np.ndarray, rays_M: np.ndarray, th: np.ndarray, cx: np.ndarray,
        cy: np.ndarray,
    ) -> np.ndarray | None:  # fmt: skip
        """Composite the relief patches into ``img`` in place; the light-emitter mask or None.

        ``rays_M`` (nv, nu, 3): the node rays rotated by M (graphnav.sim.render.maps);
        ``th``, ``cx``, ``cy`` (nv, 1): the camera's heading and centre per grid row.
        A plane at depth d is met at (X, Y) = c + d (o_x, o_y), o the ray offsets at unit
        depth (shared by every plane). Patches that cannot be in view are skipped before
        any per-node work, by two conservative tests: the footprint's bounding box at
        their depth in the world frame, and in the camera's heading frame of the middle
        row (the offsets q = R(-theta) o span a near-axis-aligned box there, grown by
        |theta_row - theta_mid| |q| + |c_row - c_mid| / d for the other rows' poses; a
        pixel's upsampled map lies in the hull of its nodes, so a patch outside both
        boxes covers no pixel and skipping it changes no pixel).
        """
        lam = 1.0 / rays_M[..., 2]
        c, sn = np.cos(th), np.sin(th)
        ox = lam * (c * rays_M[..., 0] - sn * rays_M[..., 1])
        oy = lam * (sn * rays_M[..., 0] + c * rays_M[..., 1])
        cand = self._world_frame_visible(ox, oy, cx, cy)
        if len(cand) == 0:
            return None
        cand = self._heading_frame_visible(cand, lam, rays_M, th, cx, cy)
        if len(cand) == 0:
            return None
        ta, tb, blocks = self._relief_blocks(cand, ox, oy, cx, cy)
        light = None
        for n_c, k in enumerate(cand.tolist()):
            if blocks[n_c] is not None:
                light = self._paint_patch(img, light, k, ta[n_c], tb[n_c], blocks[n_c])
        return None if light is None else light.view(np.bool_)

    def _heading_frame_visible(
        self, cand: np.ndarray, lam: np.ndarray, rays_M: np.ndarray, th: np.ndarray,
        cx: np.ndarray, cy: np.ndarray,
    ) -> np.ndarray:  # fmt: skip
        """The patches of ``cand`` that pass the heading-frame test of :meth:`paint`."""
        qx, qy = lam * rays_M[..., 0], lam * rays_M[..., 1]
        jm = len(th) // 2
        th_m, cx_m, cy_m = float(th[jm, 0]), float(cx[jm, 0]), float(cy[jm, 0])
        q_max = float(np.sqrt(np.max(qx * qx + qy * qy)))
        d_th = float(np.max(np.abs(th - th_m)))
        dc_m = float(np.max(np.hypot(cx - cx_m, cy - cy_m)))
        cm, sm = math.cos(th_m), math.sin(th_m)
        ex = self._surface_corners[cand, :, 0] - cx_m  # (P, 4) corners rel. the mid centre
        ey = self._surface_corners[cand, :, 1] - cy_m
        d_cand = self._surface_params[cand, 0, None]
        hx, hy = (cm * ex + sm * ey) / d_cand, (cm * ey - sm * ex) / d_cand
        pad = d_th * q_max + dc_m / d_cand[:, 0] + 1e-4  # + float32 map rounding
        keep = (hx.max(axis=1) >= qx.min() - pad) & (hx.min(axis=1) <= qx.max() + pad)
        keep &= (hy.max(axis=1) >= qy.min() - pad) & (hy.min(axis=1) <= qy.max() + pad)
        return cand[keep]

    def _world_frame_visible(
        self, ox: np.ndarray, oy: np.ndarray, cx: np.ndarray, cy: np.ndarray
    ) -> np.ndarray:
        """Indices of the patches whose rectangle meets the footprint's world-frame box at
        their depth (the first test of :meth:`paint`)."""
        ox_lo, ox_hi, oy_lo, oy_hi = ox.min(), ox.max(), oy.min(), oy.max()
        cx_lo, cx_hi, cy_lo, cy_hi = cx.min(), cx.max(), cy.min(), cy.max()
        rect = self._surface_rects  # (P, 4): x_min, x_max, y_min, y_max
        dp = self._surface_params[:, 0]
        vis = (rect[:, 1] >= cx_lo + dp * ox_lo) & (rect[:, 0] <= cx_hi + dp * ox_hi)
        vis &= (rect[:, 3] >= cy_lo + dp * oy_lo) & (rect[:, 2] <= cy_hi + dp * oy_hi)
        return np.flatnonzero(vis)

    def _relief_blocks(
        self, cand: np.ndarray, ox: np.ndarray, oy: np.ndarray, cx: np.ndarray,
        cy: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray, list[tuple[int, int, int, int] | None]]:  # fmt: skip
        """Texel coordinates (ta, tb) (P, nv, nu) of every node on each candidate's plane,
        and each candidate's pixel block (x0, x1, y0, y1), None when no node is near it.

        A node is near a patch within m texels of its rectangle, m > g / sqrt(2) px
        (also at the corners of the lab_realistic lens, whose pixels cover up to 1.85x
        more ceiling radially, 1 / (1 + 3 k1 r^2 + 5 k2 r^4)); every pixel is within
        g / sqrt(2) of a node, so the pixels within g / 2 + 1 of the near nodes hold all
        of the patch. The arrays are updated in place and the first and last near row and
        column of all candidates found with one argmax each (the same values as per-patch
        masks).
        """
        w, h = self._size
        s = self._s
        g = self._grid.g
        f_px = self._f_px
        prm = self._surface_params[cand]  # depth, origin x, origin y, lo/hi a, lo/hi b
        d = prm[:, 0, None, None]
        # ta = (cx + d ox - origin_x) / s, evaluated in the same order as a single
        # expression (elementwise the same roundings)
        ta = d * ox
        ta += cx
        ta -= prm[:, 1, None, None]
        ta *= 1.0 / s
        tb = d * oy
        tb += cy
        tb -= prm[:, 2, None, None]
        tb *= 1.0 / s
        m = 1.5 * g * d / (f_px * s)
        near = ta >= prm[:, 3, None, None] - m
        near &= ta <= prm[:, 4, None, None] + m
        near &= tb >= prm[:, 5, None, None] - m
        near &= tb <= prm[:, 6, None, None] + m
        cols_any = near.any(axis=1)  # (P, nu)
        rows_any = near.any(axis=2)  # (P, nv)
        nu, nv = cols_any.shape[1], rows_any.shape[1]
        # per candidate: any near node, first / last near column, first / last near row
        ends = np.stack([
            cols_any.any(axis=1),
            cols_any.argmax(axis=1), nu - 1 - cols_any[:, ::-1].argmax(axis=1),
            rows_any.argmax(axis=1), nv - 1 - rows_any[:, ::-1].argmax(axis=1),
        ], axis=1).tolist()  # fmt: skip
        ext = g // 2 + 1
        u, v = self._grid_uv
        blocks: list[tuple[int, int, int, int] | None] = []
        for has, c0, c1, r0, r1 in ends:
            x0 = max(0, math.floor(u[c0]) - ext)
            x1 = min(w, math.ceil(u[c1]) + ext + 1)
            y0 = max(0, math.floor(v[r0]) - ext)
            y1 = min(h, math.ceil(v[r1]) + ext + 1)
            blocks.append((x0, x1, y0, y1) if has and x0 < x1 and y0 < y1 else None)
        return ta, tb, blocks

    def _paint_patch(
        self, img: np.ndarray, light: np.ndarray | None, k: int, ta: np.ndarray,
        tb: np.ndarray, block: tuple[int, int, int, int],
    ) -> np.ndarray | None:  # fmt: skip
        """Paint patch ``k`` (its node texel maps ta, tb (nv, nu)) into the pixel ``block``
        (x0, x1, y0, y1) of ``img``; the emitter mask (uint8 0 / 1, None until a light)."""
        x0, x1, y0, y1 = block
        dense = upsample_channels((ta, tb), self._grid.g, x0, x1, y0, y1)
        tex = self._surface_tex[k]
        grey = cv2.remap(tex, dense, None, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
        # the pixel shows the patch where its (upsampled) ray meets the rectangle:
        # the geometric test on the map itself (exact to the map's float32 and
        # upsampling error)
        a_lo, a_hi, b_lo, b_hi = self._surface_bounds[k]
        inside8 = cv2.inRange(dense, (a_lo, b_lo), (a_hi, b_hi))
        roi = img[y0:y1, x0:x1]
        cv2.copyTo(grey, inside8, roi)
        # the emitter mask as uint8 0 / 1 (a bool view at the end), updated in place on
        # the block
        if light is not None:  # a nearer patch hides the emitters behind it
            lroi = light[y0:y1, x0:x1]
            cv2.subtract(lroi, inside8, dst=lroi)  # 1 - 255 saturates to 0
        if self.surfaces[k].saturates:
            if light is None:
                light = np.zeros(img.shape, np.uint8)
            lroi = light[y0:y1, x0:x1]
            # grey >= EMITTER_MIN_GREY (uint8: > EMITTER_MIN_GREY - 1) -> 1
            emit = cv2.threshold(grey, EMITTER_MIN_GREY - 1, 1, cv2.THRESH_BINARY)[1]
            cv2.bitwise_and(emit, inside8, dst=emit)
            cv2.bitwise_or(lroi, emit, dst=lroi)
        return light
