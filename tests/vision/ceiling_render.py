"""A small ceiling renderer and scripted drive for the vision tests.

Stand-in for ``graphnav.sim.render.camera.CeilingCamera`` (written in parallel): a random-
rectangle texture on the plane Z_w = d* warped into the camera with
G ~ K (R + t n^T / d) K_tex^-1 (docs/design/simulator.md "Rendering paths"), rendered at 2x
and shrunk with INTER_AREA, 0.6 px blur, 1.5 grey levels of noise, uint8 (480, 640).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from graphnav.sim.unicycle import integrate_arc

R_ROBOT_CAMERA = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])


def default_K(fx: float = 500.0, cx: float = 319.5, cy: float = 239.5) -> np.ndarray:
    return np.array([[fx, 0.0, cx], [0.0, fx, cy], [0.0, 0.0, 1.0]])


def random_rectangle_texture(
    rng: np.random.Generator, size_texels: int = 2048, n_rect: int | None = None
) -> np.ndarray:
    tex = np.full((size_texels, size_texels), 128, np.uint8)
    n_rect = n_rect or size_texels * size_texels // 200
    xy = rng.integers(0, size_texels, (n_rect, 2))
    wh = rng.integers(4, 40, (n_rect, 2))
    grey = rng.integers(0, 256, n_rect)
    for (x, y), (w, h), g in zip(xy, wh, grey, strict=True):
        cv2.rectangle(tex, (int(x), int(y)), (int(x + w), int(y + h)), int(g), -1)
    return tex


@dataclass
class CeilingRenderer:
    """Ceiling at d_star_m above the camera; texel (a, b) at X_w = (s(a - c), s(b - c), d*)."""

    K: np.ndarray
    texture: np.ndarray
    d_star_m: float = 2.22
    metres_per_texel: float = 0.004
    size: tuple[int, int] = (640, 480)
    supersample: int = 2
    blur_sigma_px: float = 0.6
    noise_std: float = 1.5

    @classmethod
    def make(
        cls,
        rng: np.random.Generator,
        patches_m: tuple[tuple[float, float, float, float], ...] = (),
        **kw: float,
    ) -> CeilingRenderer:
        """Random texture; ``patches_m``: texture-less (x0, y0, x1, y1) world rectangles."""
        tex = random_rectangle_texture(rng)
        ceiling = cls(K=default_K(), texture=tex, **kw)
        c = tex.shape[0] / 2
        s = ceiling.metres_per_texel
        size = tex.shape[0]
        for x0, y0, x1, y1 in patches_m:  # the tile wraps (BORDER_WRAP): paint modulo size
            cols = np.arange(int(x0 / s + c), int(x1 / s + c)) % size
            rows = np.arange(int(y0 / s + c), int(y1 / s + c)) % size
            tex[np.ix_(rows, cols)] = 128
        return ceiling

    def homography(self, x_m: float, y_m: float, theta_rad: float) -> np.ndarray:
        """Texel -> (supersampled) pixel homography G."""
        ss = self.supersample
        Kss = self.K.copy()
        Kss[:2, :] *= ss
        Kss[0, 2] = (self.K[0, 2] + 0.5) * ss - 0.5
        Kss[1, 2] = (self.K[1, 2] + 0.5) * ss - 0.5
        c, s_ = math.cos(theta_rad), math.sin(theta_rad)
        R_world_robot = np.array([[c, -s_, 0.0], [s_, c, 0.0], [0.0, 0.0, 1.0]])
        R_cw = (R_world_robot @ R_ROBOT_CAMERA).T
        t = -R_cw @ np.array([x_m, y_m, 0.0])
        h = self.d_star_m
        f_tex = h / self.metres_per_texel
        ctex = self.texture.shape[0] / 2
        K_tex = np.array([[f_tex, 0.0, ctex], [0.0, f_tex, ctex], [0.0, 0.0, 1.0]])
        H = R_cw + np.outer(t, [0.0, 0.0, 1.0]) / h
        return Kss @ H @ np.linalg.inv(K_tex)

    def render(
        self, x_m: float, y_m: float, theta_rad: float, rng: np.random.Generator
    ) -> np.ndarray:
        W, Hh = self.size
        ss = self.supersample
        G = self.homography(x_m, y_m, theta_rad)
        big = cv2.warpPerspective(
            self.texture,
            G,
            (W * ss, Hh * ss),
            flags=cv2.INTER_LINEAR,
            borderMode=cv2.BORDER_WRAP,
        )
        img = cv2.resize(big, (W, Hh), interpolation=cv2.INTER_AREA).astype(np.float32)
        if self.blur_sigma_px > 0:
            img = cv2.GaussianBlur(img, (0, 0), self.blur_sigma_px)
        img += rng.normal(0.0, self.noise_std, img.shape).astype(np.float32)
        return np.clip(np.rint(img), 0, 255).astype(np.uint8)


# Sim default script (graphnav/config/sim.py): (duration_s, v_mps, omega_radps).
DEFAULT_SCRIPT = ((2.0, 0.0, 0.0), (14.0, 0.15, 0.0), (14.0, 0.15, 0.12),
                  (14.0, 0.15, -0.12), (16.0, 0.15, 0.05))  # fmt: skip


def scripted_truth(
    t_s: np.ndarray, script: tuple[tuple[float, float, float], ...] = DEFAULT_SCRIPT
) -> np.ndarray:
    """Exact unicycle poses and rates at times t_s: (N, 5) x, y, theta, v, omega."""
    out = np.zeros((len(t_s), 5))
    for i, t in enumerate(t_s):
        x = y = th = 0.0
        t0 = 0.0
        v = om = 0.0
        for dur, v, om in script:  # noqa: B007
            dt = min(max(t - t0, 0.0), dur)
            x, y, th = integrate_arc(x, y, th, v, om, dt)  # (1a)-(1c), the simulator's
            if t < t0 + dur:
                break
            t0 += dur
        out[i] = (x, y, th, v, om)
    return out
