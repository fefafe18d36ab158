"""Shared cases of the relief tests: a field of relief patches and a camera with every
map-path source on (rolling shutter, exposure, distortion, mount, relief), noise-free."""

from __future__ import annotations

import numpy as np

from graphnav.config.sim import CameraParams, ReliefPatch, WorldParams
from graphnav.sim.render.camera import CeilingCamera

__all__ = ["patch_field", "realistic_camera"]


def patch_field(n: int) -> tuple[ReliefPatch, ...]:
    """Patches of every kind around the origin, some just outside a 2.8 m x 2.1 m view."""
    rng = np.random.default_rng(5)
    out = []
    for i in range(n):
        x, y = rng.uniform(-2.6, 2.6, size=2)
        half = rng.uniform(0.05, 0.4)
        dz = rng.uniform(0.03, 0.09) if i % 2 else -rng.uniform(0.01, 0.05)
        out.append(ReliefPatch(x - half, y - half / 2, x + half, y + half / 2, dz,
                               ("light", "vent", "texture", "fixture")[i % 4]))  # fmt: skip
    return tuple(out)


def realistic_camera(n_patches: int) -> CeilingCamera:
    """Rolling shutter, exposure, barrel distortion, mount yaw and lever arm, relief."""
    params = CameraParams(
        pixel_noise_std=0.0, blur_sigma_px=0.0, readout_time_s=0.03, exposure_time_s=0.01,
        distortion_k1=-0.34, distortion_k2=0.11, mount_yaw_rad=0.013, lever_arm_x_m=0.04,
        lever_arm_y_m=0.01,
    )  # fmt: skip
    world = WorldParams(texture_size_m=8.0, relief_patches=patch_field(n_patches))
    return CeilingCamera(world, params)
