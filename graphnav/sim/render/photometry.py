"""Photometry of the simulated camera: vignetting, lamp flicker, auto-exposure.

Applied by :class:`graphnav.sim.render.sensor_output.SensorOutput` (in CeilingCamera.render) to
the clean, optically blurred image, before the pixel noise, as one multiplicative gain
per pixel

    I_out(u, v) = sat( I(u, v) * g_AE * V(u, v) * F(v) ),   sat = round, clip to [0, 255]

then light-panel emitters are set to 255 (their radiance saturates any exposure).

* Vignetting V: a fraction ``vignetting`` of the natural cos^4 fall-off,
  V = 1 - vignetting (1 - cos^4 phi), phi the field angle of the pixel's UNDISTORTED
  ray (tan phi = |(x, y)|). cos^4 is the irradiance law of a thin lens for an
  off-axis point (e.g. Ray, "Applied Photographic Optics", 3rd ed., ch. 33); at the
  corner of the default camera (tan phi = 0.8, 0.99 with the lens distortion of
  lab_realistic.toml) it is 0.37 (0.26).
* Flicker F: fluorescent lamps on magnetic ballasts modulate their light at twice the
  mains frequency, L(t) = 1 + m cos(2 pi f t + phi0) (m = ``flicker_depth``, the
  "percent flicker" / 100; f = ``flicker_hz``; phi0 a per-run phase drawn once from the
  stream "camera.flicker"). A row read at t_row and exposed over [t_row - e, t_row]
  integrates it to
      F(t_row) = 1 + m sinc(f e) cos(2 pi f (t_row - e / 2) + phi0),
  sinc(x) = sin(pi x) / (pi x) (F = L(t_row) for e = 0). Rows of a rolling shutter
  differ in t_row (bands); frames differ when the frame period is not a multiple of
  1 / f or the frame times jitter (aliasing of 100/120 Hz at 30 fps).
* Auto-exposure g_AE: the camera steps its gain by ``ae_step_db`` at most once per
  frame so that the frame mean approaches ``ae_target_grey``, acting on the NEXT frame
  (sensor AE registers latch at frame start), within [1 / ae_gain_max, ae_gain_max];
  no step while the mean is within half a step of the target (dead band). Gain steps
  are therefore discrete brightness jumps between frames, triggered e.g. by a light
  panel entering the view.
"""

from __future__ import annotations

import math

import cv2
import numpy as np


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


def apply_gain(img: np.ndarray, gain: np.ndarray | float) -> np.ndarray:
    """sat(round(img * gain)) as uint8; ``gain`` scalar or (H, W) float32."""
    if np.isscalar(gain):
        return cv2.convertScaleAbs(img, alpha=float(gain))
    return cv2.multiply(img, gain, dtype=cv2.CV_8U)
