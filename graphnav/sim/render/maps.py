"""Pixel -> texel maps of the ceiling renderer, computed on a coarse grid and upsampled.

For a pixel (u, v) of the rendered image (render resolution: output pixels, or
supersampled ones with output coordinate u_out = (u - (f - 1) / 2) / f), the renderer
needs the texture coordinate of the ceiling point it sees. With the camera centre c
at world height 0 and the undistorted ray r = (x, y, 1) of the pixel
(graphnav.sim.render.lens), the ray meets the plane Z_world = d at

    dir = R_world_camera r = Rz(theta) M r,   M = R_tilt R_robot_camera Rz(mount_yaw)
    P = c + (d / dir_z) dir,   c = (x, y, 0) + Rz(theta) (lever_x, lever_y, 0)

(graphnav.sim.render.camera for the frames; dir_z does not depend on theta), and the texel is
an affine function of (P_x, P_y). Under rolling shutter every image row has its own
time, hence its own pose (theta, c); tilt is held over a frame (its correlation time is
0.5 s against a 30 ms readout).

The map is smooth (a homography composed with the lens model and a slow pose change
along the rows), so it is evaluated exactly on a coarse grid of spacing g pixels and
upsampled bilinearly with ``cv2.resize``. Grid node i sits at pixel
u_i = g (i - 1) + (g - 1) / 2, i = 0..n-1 (one node beyond each image edge), which is
the sample position cv2.resize(INTER_LINEAR) assumes when it enlarges by g: the dense
pixel x' of a resized block starting at node i0 is u = x' + g (i0 - 1). Upsampling
error: g^2 / 8 times the map's second derivative (docs/results/simulator.md "Render
maps"; tests/sim/render/test_sim_lens_maps.py).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

__all__ = [
    "CoarseGrid",
    "grid_nodes",
    "node_index",
    "make_grid",
    "plane_points",
    "plane_points_cs",
    "upsample_block",
    "upsample_channels",
    "upsample_xy",
]


@dataclass(frozen=True)
class CoarseGrid:
    """Nodes of the coarse grid over a (width, height) image at spacing g [px].

    ``u`` (nu,), ``v`` (nv,): node coordinates in render pixels; ``rays`` (nv, nu, 3):
    undistorted rays (x, y, 1) of the nodes; ``v_out`` (nv,): node rows in OUTPUT
    pixels (rolling-shutter row times).
    """

    g: int
    width: int
    height: int
    u: np.ndarray
    v: np.ndarray
    rays: np.ndarray
    v_out: np.ndarray


def grid_nodes(size: int, g: int) -> np.ndarray:
    """Node coordinates u_i = g (i - 1) + (g - 1) / 2 covering pixels 0..size-1 (+1 node)."""
    q_last = (size - 1 - (g - 1) / 2.0) / g + 1.0
    n = int(math.floor(q_last)) + 2
    return g * (np.arange(n) - 1.0) + (g - 1) / 2.0


def node_index(u_px: float, g: int) -> int:
    """Index of the last grid node at or left of pixel u (see module docstring)."""
    return int(math.floor((u_px - (g - 1) / 2.0) / g + 1.0))


def make_grid(
    width: int, height: int, g: int, undistort, supersample: int = 1
) -> CoarseGrid:  # fmt: skip
    """Grid over a (width, height) render image; ``undistort`` maps (N, 2) output px -> (N, 2)."""
    u = grid_nodes(width, g)
    v = grid_nodes(height, g)
    f = supersample
    uu, vv = np.meshgrid((u - (f - 1) / 2.0) / f, (v - (f - 1) / 2.0) / f)
    xy = undistort(np.column_stack([uu.ravel(), vv.ravel()]))
    rays = np.concatenate([xy, np.ones((len(xy), 1))], axis=1).reshape(len(v), len(u), 3)
    return CoarseGrid(g, width, height, u, v, rays, (v - (f - 1) / 2.0) / f)


def plane_points(
    rays_M: np.ndarray,
    theta_rad: np.ndarray,
    cx_m: np.ndarray,
    cy_m: np.ndarray,
    depth_m: float,
) -> tuple[np.ndarray, np.ndarray]:
    """World (X, Y) [m] (nv, nu) where the rotated rays meet the plane Z_world = depth.

    ``rays_M`` (nv, nu, 3) = M r (camera rotation without the heading); ``theta_rad``,
    ``cx_m``, ``cy_m``: heading and camera centre per grid row, (nv, 1) or scalars.
    """
    return plane_points_cs(rays_M, np.cos(theta_rad), np.sin(theta_rad), cx_m, cy_m, depth_m)


def plane_points_cs(
    rays_M: np.ndarray,
    cos_theta: np.ndarray,
    sin_theta: np.ndarray,
    cx_m: np.ndarray,
    cy_m: np.ndarray,
    depth_m: float,
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`plane_points` from the heading's cosine and sine; these and the centre may
    carry leading axes ((n, nv, 1): n poses per row at once, (n, nv, nu) out)."""
    lam = depth_m / rays_M[..., 2]
    dx = cos_theta * rays_M[..., 0] - sin_theta * rays_M[..., 1]
    dy = sin_theta * rays_M[..., 0] + cos_theta * rays_M[..., 1]
    return cx_m + lam * dx, cy_m + lam * dy


def upsample_block(
    coarse: np.ndarray, g: int, x0: int, x1: int, y0: int, y1: int
) -> np.ndarray:  # fmt: skip
    """Dense (y1 - y0, x1 - x0, C) float32 map of render pixels [x0, x1) x [y0, y1).

    ``coarse`` (nv, nu, C) holds the exact map at the grid nodes; the block of nodes
    around the pixel rectangle is enlarged g times with cv2.resize(INTER_LINEAR) and
    cropped (module docstring for the alignment).
    """
    i0, i1, j0, j1 = _node_block(g, x0, x1, y0, y1)
    block = np.ascontiguousarray(coarse[j0 : j1 + 1, i0 : i1 + 1], dtype=np.float32)
    return _enlarge(block, g, i0, j0, x0, x1, y0, y1)


def upsample_channels(
    channels: tuple[np.ndarray, ...], g: int, x0: int, x1: int, y0: int, y1: int,
    offsets: tuple[float, ...] | None = None,
) -> np.ndarray:  # fmt: skip
    """:func:`upsample_block` of the map whose channels are ``channels`` ((nv, nu) each),
    bit for bit, without stacking the whole grid first (only the block is copied).

    ``offsets`` (one per channel): upsample ``channel - offset`` instead, the difference
    taken in the channels' float64 and rounded to float32 as it is written into the block
    (the values of ``upsample_block(stack(channels) - offsets)``, without a float64
    temporary of the grid).
    """
    i0, i1, j0, j1 = _node_block(g, x0, x1, y0, y1)
    block = np.empty((j1 + 1 - j0, i1 + 1 - i0, len(channels)), np.float32)
    for k, ch in enumerate(channels):
        node = ch[j0 : j1 + 1, i0 : i1 + 1]
        if offsets is None:
            block[..., k] = node  # the float32 cast of upsample_block
        else:
            np.subtract(node, offsets[k], out=block[..., k])
    return _enlarge(block, g, i0, j0, x0, x1, y0, y1)


def upsample_xy(
    channels: tuple[np.ndarray, np.ndarray], g: int, x0: int, x1: int, y0: int, y1: int,
    offsets: tuple[float, float] = (0.0, 0.0),
) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """The two channels of :func:`upsample_channels` as separate (y1 - y0, x1 - x0)
    float32 maps (the x and y maps of ``cv2.remap(src, map_x, map_y)``), each enlarged
    alone: two 1-channel resizes cost a third of one 2-channel resize
    (docs/results/simulator.md "Render maps"). Same interpolation; the values may
    differ from the 2-channel form in the last float32 bit."""
    i0, i1, j0, j1 = _node_block(g, x0, x1, y0, y1)
    out = []
    for ch, off in zip(channels, offsets, strict=True):
        block = np.empty((j1 + 1 - j0, i1 + 1 - i0), np.float32)
        np.subtract(ch[j0 : j1 + 1, i0 : i1 + 1], off, out=block)
        out.append(_enlarge(block, g, i0, j0, x0, x1, y0, y1)[..., 0])
    return out[0], out[1]


def _node_block(g: int, x0: int, x1: int, y0: int, y1: int) -> tuple[int, int, int, int]:
    """(i0, i1, j0, j1): the nodes around pixels [x0, x1) x [y0, y1) (without the extra
    node on each side that the enlargement adds)."""
    return (node_index(x0, g), node_index(x1 - 1, g) + 1,
            node_index(y0, g), node_index(y1 - 1, g) + 1)  # fmt: skip


def _enlarge(
    block: np.ndarray, g: int, i0: int, j0: int, x0: int, x1: int, y0: int, y1: int
) -> np.ndarray:  # fmt: skip
    nb_v, nb_u = block.shape[:2]
    dense = cv2.resize(block, (nb_u * g, nb_v * g), interpolation=cv2.INTER_LINEAR)
    ox, oy = x0 - g * (i0 - 1), y0 - g * (j0 - 1)
    out = dense[oy : oy + (y1 - y0), ox : ox + (x1 - x0)]
    return out.reshape(y1 - y0, x1 - x0, -1)
