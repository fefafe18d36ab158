"""Photometry of the simulated camera: vignetting, lamp flicker, auto-exposure.

Applied by :class:`graphnav.sim.render.sensor_output.SensorOutput` to the clean, optically
blurred image, before the pixel noise, as one multiplicative gain per pixel

    I_out(u, v) = sat( I(u, v) * g_AE * V(u, v) * F(v) ),   sat = round, clip to [0, 255]

then light-panel emitters are set to 255 (their radiance saturates any exposure).

* Vignetting: V = 1 - vignetting (1 - cos^4 phi), phi the field angle of the pixel's
  UNDISTORTED ray (tan phi = |(x, y)|).
* Flicker: lamp light L(t) = 1 + m cos(2 pi f t + phi0) (m = ``flicker_depth``,
  f = ``flicker_hz``, phi0 drawn once per run from the stream "camera.flicker"),
  integrated over a row's exposure [t_row - e, t_row]:
  F(t_row) = 1 + m sinc(f e) cos(2 pi f (t_row - e / 2) + phi0),
  sinc(x) = sin(pi x) / (pi x) (F = L(t_row) for e = 0).
* Auto-exposure: the gain g_AE steps by ``ae_step_db`` at most once per frame towards
  ``ae_target_grey``, acting on the NEXT frame, within [1 / ae_gain_max, ae_gain_max],
  with a dead band of half a step.

Sources and rationale: docs/design/simulator.md "Photometry".
"""

from __future__ import annotations

import math

import cv2
import numpy as np

__all__ = [
    "vignetting_gain",
    "flicker_gain",
    "AutoExposure",
    "apply_gain",
]


def vignetting_gain(rays_xy: np.ndarray, strength: float) -> np.ndarray:
    """V (H, W) float32 from the undistorted normalised rays (H, W, 2) of the pixels."""
    tan2 = rays_xy[..., 0] ** 2 + rays_xy[..., 1] ** 2
    cos4 = 1.0 / (1.0 + tan2) ** 2
    return (1.0 - strength * (1.0 - cos4)).astype(np.float32)


def flicker_gain(
    t_row_s: np.ndarray, exposure_s: float, freq_hz: float, depth: float, phase_rad: float
) -> np.ndarray:
    """F per row (H,) float32: the lamp modulation integrated over each row's exposure."""
    x = freq_hz * exposure_s
    sinc = 1.0 if x == 0.0 else math.sin(math.pi * x) / (math.pi * x)
    arg = 2.0 * math.pi * freq_hz * (np.asarray(t_row_s) - exposure_s / 2.0) + phase_rad
    return (1.0 + depth * sinc * np.cos(arg)).astype(np.float32)


class AutoExposure:
    """Gain of the camera's auto-exposure loop (module docstring); starts at 1."""

    def __init__(self, target_grey: float, step_db: float, gain_max: float) -> None:
        self.target = float(target_grey)
        self.step = 10.0 ** (step_db / 20.0)
        self.gain_max = float(gain_max)
        self.gain = 1.0

    def update(self, mean_grey: float) -> None:
        """One AE step from the mean grey of the frame just produced (for the next frame)."""
        ratio = self.step if mean_grey <= 0.0 else self.target / mean_grey
        half_step = math.sqrt(self.step)
        if ratio > half_step:
            self.gain = min(self.gain * self.step, self.gain_max)
        elif ratio < 1.0 / half_step:
            self.gain = max(self.gain / self.step, 1.0 / self.gain_max)


def apply_gain(
    img: np.ndarray, gain: np.ndarray | float, out: np.ndarray | None = None
) -> np.ndarray:  # fmt: skip
    """sat(round(img * gain)) as uint8; ``gain`` scalar or (H, W) float32; ``out``: the
    (H, W) uint8 array to write the result into (may be ``img``; None = a new one)."""
    if np.isscalar(gain):
        return cv2.convertScaleAbs(img, dst=out, alpha=float(gain))
    return cv2.multiply(img, gain, dst=out, dtype=cv2.CV_8U)
