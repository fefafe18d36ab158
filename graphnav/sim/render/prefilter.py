"""Pixel-aperture pre-filter of the ceiling textures (``antialias`` = "prefilter").

A texture seen from depth d is blurred once by the pixel aperture projected onto it, a
Gaussian of variance 1/12 px^2 (a 1-px box's), sigma_texel = sqrt(1/12) d / (f s), then
sampled once per pixel (docs/design/simulator.md "Anti-aliasing"). Used for the base
tile (graphnav.sim.render.camera) and for each relief patch's surface at its own depth
(graphnav.sim.render.relief_paint). On the camera's plain path the optics' Gaussian
blur is folded into the same pre-filter.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

__all__ = [
    "prefilter_sigma_texels",
    "prefilter_texture",
]


def prefilter_sigma_texels(
    depth_m: float, f_px: float, metres_per_texel: float, optics_sigma_px: float = 0.0
) -> float:
    """Pixel-aperture Gaussian (variance 1/12 px^2) in texels of a plane at depth_m;
    with ``optics_sigma_px`` > 0 also the optics' Gaussian blur folded in (variances add:
    sigma^2 = 1/12 + optics_sigma_px^2 px^2, the blur of the plain path)."""
    return math.sqrt(1.0 / 12.0 + optics_sigma_px**2) * depth_m / (f_px * metres_per_texel)


def prefilter_texture(texture: np.ndarray, sigma_texels: float, wrap: bool = True) -> np.ndarray:
    """Gaussian pre-filter (uint8 in, uint8 out) of a periodic tile (wrapped borders) or of
    a patch (replicated borders)."""
    k = int(math.ceil(4.0 * sigma_texels)) + 1
    border = cv2.BORDER_WRAP if wrap else cv2.BORDER_REPLICATE
    padded = cv2.copyMakeBorder(np.ascontiguousarray(texture), k, k, k, k, border)
    return np.ascontiguousarray(cv2.GaussianBlur(padded, (0, 0), sigma_texels)[k:-k, k:-k])
