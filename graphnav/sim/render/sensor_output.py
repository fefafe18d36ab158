"""The sensor's output stage: photometric gains, saturating emitters, pixel noise.

Applied by :meth:`graphnav.sim.render.camera.CeilingCamera.render` to the clean image after the
optics' Gaussian blur of ``blur_sigma_px``, in this order: the photometric gains
(vignetting x flicker x auto-exposure, graphnav.sim.render.photometry), the light emitters of
the relief (graphnav.sim.render.relief_paint) set to 255, the auto-exposure's step from the
frame mean (acting on the next frame), and white pixel noise of ``pixel_noise_std`` grey
levels (docs/design/simulator.md "Pixel noise").

Pixel noise: with ``pixel_noise_bank`` (default) a bank of rounded noise (2H, 2W) is drawn
once, from the first Generator passed (the world's camera stream), and each frame adds
its window at a random offset (two integers drawn from the frame's Generator); without
it, every frame draws its own noise.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from graphnav.config.sim import CameraParams
from graphnav.sim.render.lens import undistort_pixels
from graphnav.sim.render.maps import make_grid, upsample_block
from graphnav.sim.render.photometry import AutoExposure, apply_gain, flicker_gain, vignetting_gain
from graphnav.sim.streams import stream_rng

__all__ = [
    "GAIN_CACHE",
    "SensorOutput",
]

# per-pixel gain images kept (SensorOutput._gain_image): two auto-exposure gains times
# a flicker phase that repeats every frame, or a few phases
GAIN_CACHE = 4


class SensorOutput:
    """Output stage of one camera ([sensors.camera] ``cam``) and its state from frame to
    frame (auto-exposure, noise bank, buffers).

    ``K`` (3, 3), ``dist`` (5,): the TRUE pinhole matrix and distortion (the vignetting's
    field angles); ``seed``: run seed of the stream "camera.flicker".
    """

    def __init__(self, cam: CameraParams, K: np.ndarray, dist: np.ndarray, seed: int) -> None:
        self.params = cam
        self._vignette: np.ndarray | None = None
        if cam.vignetting > 0.0:
            # rays of the output pixels from an 8 px grid (error < 0.06 px, render_maps)
            g_out = make_grid(cam.width_px, cam.height_px, 8,
                              lambda uv: undistort_pixels(uv, K, dist))  # fmt: skip
            rays = upsample_block(np.ascontiguousarray(g_out.rays[..., :2]), 8, 0,
                                  cam.width_px, 0, cam.height_px)  # fmt: skip
            self._vignette = vignetting_gain(rays, cam.vignetting)
        self.flicker_phase = 0.0
        if cam.flicker_hz > 0.0 and cam.flicker_depth > 0.0:
            self.flicker_phase = float(
                stream_rng(seed, "camera.flicker").uniform(0.0, 2.0 * math.pi)
            )
        self._ae: AutoExposure | None = None
        if cam.ae_target_grey > 0.0:
            self._ae = AutoExposure(cam.ae_target_grey, cam.ae_step_db, cam.ae_gain_max)
        self.last_gain = 1.0
        H = cam.height_px
        # row-time offsets t_row - t_s of the output rows (graphnav.sim.render.camera "Timing")
        self._row_dt = -(cam.readout_time_s * (H - 1.0 - np.arange(H)) / H)
        # per-pixel gain images by their row gains (_gain_image), oldest first
        self._gain_cache: dict[bytes | float, np.ndarray] = {}
        self._white: np.ndarray | None = None  # constant 255 image (saturate_emitters)
        self._noise_bank: np.ndarray | None = None

    def apply(
        self, img: np.ndarray, light: np.ndarray | None, t_s: float,
        rng: np.random.Generator | None,
    ) -> np.ndarray:  # fmt: skip
        """The output image of the blurred clean ``img`` (uint8) of the frame at ``t_s``:
        gains, emitters of the mask ``light`` (bool, or None), the auto-exposure step, noise
        from ``rng`` (None = no noise); ``img`` may be overwritten."""
        img = self.photometry(img, t_s)
        if light is not None:
            img = self.saturate_emitters(img, light)
        if self._ae is not None:
            self._ae.update(float(cv2.mean(img)[0]))
        if rng is not None and self.params.pixel_noise_std > 0:
            img = self.add_noise(img, rng)
        return img

    def saturate_emitters(self, img: np.ndarray, light: np.ndarray) -> np.ndarray:
        """``img`` with the pixels of the emitter mask ``light`` (bool, its shape) set to 255
        (in place for a contiguous ``img``): cv2.copyTo from a constant white image with the
        mask's uint8 view."""
        if self._white is None or self._white.shape != img.shape:
            self._white = np.full(img.shape, 255, np.uint8)
        return cv2.copyTo(self._white, light.view(np.uint8), img)

    def photometry(self, img: np.ndarray, t_s: float) -> np.ndarray:
        """Vignetting x flicker x auto-exposure gain (graphnav.sim.render.photometry); with
        a per-pixel gain the result is written into ``img`` (a frame the caller owns)."""
        p = self.params
        gain_ae = self._ae.gain if self._ae is not None else 1.0
        self.last_gain = gain_ae
        flick = p.flicker_hz > 0.0 and p.flicker_depth > 0.0
        if self._vignette is None and not flick:
            return img if gain_ae == 1.0 else apply_gain(img, gain_ae)
        gain: np.ndarray | float = gain_ae
        row = None
        if flick:
            F = flicker_gain(t_s + self._row_dt, p.exposure_time_s, p.flicker_hz, p.flicker_depth,
                             self.flicker_phase)  # fmt: skip
            if p.readout_time_s == 0.0:
                gain = gain_ae * float(F[0])
            else:
                row = (F * np.float32(gain_ae))[:, None]
        if self._vignette is None and row is None:
            return apply_gain(img, gain, out=img)
        return apply_gain(img, self._gain_image(row if row is not None else gain), out=img)

    def _gain_image(self, row: np.ndarray | float) -> np.ndarray:
        """The per-pixel gain (H, W) float32: the vignette (or ones) times ``row`` (the
        row gains (H, 1) float32, or a scalar), kept for the last GAIN_CACHE row gains
        (a flicker of a multiple of the frame rate repeats them from frame to frame)."""
        key = row.tobytes() if isinstance(row, np.ndarray) else float(row)
        cached = self._gain_cache.get(key)
        if cached is not None:
            return cached
        shape = (self.params.height_px, self.params.width_px)
        if len(self._gain_cache) >= GAIN_CACHE:  # drop the oldest
            buf = self._gain_cache.pop(next(iter(self._gain_cache)))
        else:
            buf = np.empty(shape, np.float32)
        if self._vignette is not None:
            r = row if isinstance(row, np.ndarray) else np.float32(row)
            np.multiply(self._vignette, r, out=buf)
        else:
            buf[...] = row
        self._gain_cache[key] = buf
        return buf

    def add_noise(self, img: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Add white Gaussian noise (std pixel_noise_std grey levels), saturate to uint8 (with
        the noise bank in place: ``img`` is overwritten)."""
        std = self.params.pixel_noise_std
        h, w = img.shape
        if not self.params.pixel_noise_bank:
            noise = rng.standard_normal(img.shape, dtype=np.float32) * np.float32(std)
            return np.clip(np.rint(img.astype(np.float32) + noise), 0, 255).astype(np.uint8)
        if self._noise_bank is None:
            # Drawn once, from the first Generator passed (the world's camera stream).
            bank = rng.standard_normal((2 * h, 2 * w), dtype=np.float32) * np.float32(std)
            self._noise_bank = np.rint(bank).astype(np.int16)
            # its positive and negative parts as uint8 (never both non-zero at a pixel)
            self._noise_pos = np.clip(self._noise_bank, 0, 255).astype(np.uint8)
            self._noise_neg = np.clip(-self._noise_bank, 0, 255).astype(np.uint8)
        i = int(rng.integers(0, h + 1))
        j = int(rng.integers(0, w + 1))
        # saturate(img + noise) = saturate(saturate(img + pos) - neg) bit for bit, since a
        # pixel has pos = 0 or neg = 0 (and |noise| >= 255 saturates either way): two
        # uint8 passes
        out = cv2.add(img, self._noise_pos[i : i + h, j : j + w], dst=img)
        return cv2.subtract(out, self._noise_neg[i : i + h, j : j + w], dst=out)
