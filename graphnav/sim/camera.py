"""Upward-looking pinhole camera rendering the textured ceiling.

Frames (NOTES "Frames and conventions"): world = initial robot pose, z up; the
camera centre is on the robot's rotation centre at world height 0 and the ceiling
is the plane Z_world = d*. Camera z = optical axis = up,

    R_robot_camera = [[0, 1, 0], [-1, 0, 0], [0, 0, 1]],   R_world_robot = Rz(theta),

so R_world_camera = Rz(theta) R_robot_camera and a world point P projects to
pixel ~ K R_camera_world (P - p), p = (x, y, 0) (pinhole model).

Tilt (graphnav.sim.tilt): a not-quite-level camera has R_world_camera =
Rz(theta) R_robot_tilt R_robot_camera with R_robot_tilt = R_tilt(roll, pitch)
R_tilt(mount_roll, mount_pitch) (roll about robot x, pitch about robot y, in the
robot frame); the camera centre stays at p. All functions below take this
optional ``R_robot_tilt`` (3, 3); None = level (the untilted code path, exactly).

Rendering (VISION-NOTES "Rendering the ceiling"): texel -> pixel is the plane
homography

    G ~ K (R + t n^T / d) K_tex^-1,  R = R_camera_world, t = -R p, n = e3, d = d*,

with K_tex the virtual texture camera of :class:`graphnav.sim.ceiling.Ceiling`
(valid for any R: a ceiling point P = (X, Y, d*) has e3^T P / d* = 1, so
R (P - p) = (R + t e3^T / d*) P). For a level camera G is a similarity (last row
[0, 0, 1]) and is applied with cv2.warpAffine on a crop of the tile around the
footprint; a tilted camera gives a general homography (cv2.warpPerspective).
Anti-aliasing: render at ``supersample`` times the resolution with
K_ss = S K, S = [[f, 0, (f-1)/2], [0, f, (f-1)/2], [0, 0, 1]] (pixel centres on
integers), shrink with cv2.resize(INTER_AREA); then a Gaussian blur of
``blur_sigma_px`` and white pixel noise of ``pixel_noise_std`` grey levels.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from graphnav.sim.ceiling import Ceiling, make_ceiling
from graphnav.sim.params import CameraParams, WorldParams
from graphnav.sim.tilt import camera_tilt_rotation

R_ROBOT_CAMERA = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])


def camera_matrix(cam: CameraParams) -> np.ndarray:
    """Pinhole K (3, 3) from [sensors.camera]."""
    return np.array([[cam.fx_px, 0.0, cam.cx_px], [0.0, cam.fy_px, cam.cy_px], [0.0, 0.0, 1.0]])


def R_world_camera(theta_rad: float, R_robot_tilt: np.ndarray | None = None) -> np.ndarray:
    """Camera orientation (3, 3) in the world: Rz(theta) [R_robot_tilt] R_robot_camera.

    ``R_robot_tilt`` (3, 3): roll / pitch of the camera in the robot frame
    (:func:`graphnav.sim.tilt.camera_tilt_rotation`); None = level camera.
    """
    c, s = math.cos(theta_rad), math.sin(theta_rad)
    Rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    if R_robot_tilt is None:
        return Rz @ R_ROBOT_CAMERA
    return Rz @ np.asarray(R_robot_tilt, dtype=float) @ R_ROBOT_CAMERA


def project_points(
    K: np.ndarray,
    x_m: float,
    y_m: float,
    theta_rad: float,
    P_world: np.ndarray,
    R_robot_tilt: np.ndarray | None = None,
) -> np.ndarray:
    """Pinhole projection of world points (N, 3) [m] to pixels (N, 2) for robot pose (x, y, theta).

    ``R_robot_tilt`` as in :func:`R_world_camera`. Points at or behind the camera
    plane give NaN.
    """
    P = np.asarray(P_world, dtype=float).reshape(-1, 3)
    R_cw = R_world_camera(theta_rad, R_robot_tilt).T
    P_cam = (P - np.array([x_m, y_m, 0.0])) @ R_cw.T
    z = P_cam[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        uvw = P_cam @ K.T
        uv = uvw[:, :2] / z[:, None]
    uv[z <= 0] = np.nan
    return uv


def texel_to_pixel_homography(
    K: np.ndarray,
    K_tex: np.ndarray,
    d_star_m: float,
    x_m: float,
    y_m: float,
    theta_rad: float,
    R_robot_tilt: np.ndarray | None = None,
) -> np.ndarray:
    """G (3, 3) with pixel ~ G (a, b, 1): G = K (R + t e3^T / d*) K_tex^-1 (VISION-NOTES).

    R = R_camera_world (with ``R_robot_tilt``, see :func:`R_world_camera`), t = -R p.
    """
    R = R_world_camera(theta_rad, R_robot_tilt).T  # R_camera_world
    t = -R @ np.array([x_m, y_m, 0.0])
    H = R + np.outer(t, [0.0, 0.0, 1.0]) / d_star_m
    G = K @ H @ np.linalg.inv(K_tex)
    return G / G[2, 2]


class CeilingCamera:
    """Renders 8-bit grayscale images (height_px, width_px) of the ceiling from a robot pose.

    ``texture`` (optional 2-D uint8) replaces the configured texture (tests).
    Pose methods take the chassis tilt ``roll_rad``, ``pitch_rad`` (default 0:
    level chassis; the time process lives in :class:`graphnav.sim.world.World`);
    the fixed mounting misalignment of [sensors.camera] is always applied.
    """

    def __init__(
        self,
        world: WorldParams,
        cam: CameraParams,
        base_dir: str = ".",
        *,
        texture: np.ndarray | None = None,
    ) -> None:
        self.params = cam
        self.ceiling: Ceiling = make_ceiling(world, base_dir, texture)
        self._K = camera_matrix(cam)
        f = cam.supersample
        S = np.array([[f, 0.0, (f - 1) / 2.0], [0.0, f, (f - 1) / 2.0], [0.0, 0.0, 1.0]])
        self._K_ss = S @ self._K
        self._size_ss = (cam.width_px * f, cam.height_px * f)
        self._K_tex = self.ceiling.K_tex
        self._noise_bank: np.ndarray | None = None
        # Pad the tile by a wrapped margin so that any footprint crop is one slice.
        tex = self.ceiling.texture
        ratio = self.ceiling.d_star_m / self.ceiling.metres_per_texel
        diag_px = math.hypot(cam.width_px, cam.height_px)
        margin = int(math.ceil(diag_px / min(cam.fx_px, cam.fy_px) * ratio)) + 8
        self._margin = margin
        self._tex_padded = np.pad(
            tex, ((0, min(margin, 4 * tex.shape[0])), (0, min(margin, 4 * tex.shape[1]))), "wrap"
        )
        w, h = self._size_ss
        self._corners_ss = np.array(
            [[-0.5, -0.5, 1.0], [w - 0.5, -0.5, 1.0], [w - 0.5, h - 0.5, 1.0], [-0.5, h - 0.5, 1.0]]
        ).T

    @property
    def K(self) -> np.ndarray:
        """Pinhole matrix K (3, 3) of the rendered images."""
        return self._K.copy()

    @property
    def shape(self) -> tuple[int, int]:
        """(height_px, width_px) of the rendered images."""
        return self.params.height_px, self.params.width_px

    def R_robot_tilt(self, roll_rad: float = 0.0, pitch_rad: float = 0.0) -> np.ndarray | None:
        """Chassis tilt composed with the mounting misalignment (3, 3); None when level."""
        p = self.params
        return camera_tilt_rotation(roll_rad, pitch_rad, p.mount_roll_rad, p.mount_pitch_rad)

    def project_world_points(
        self,
        x_m: float,
        y_m: float,
        theta_rad: float,
        P_world: np.ndarray,
        *,
        roll_rad: float = 0.0,
        pitch_rad: float = 0.0,
    ) -> np.ndarray:
        """World points (N, 3) [m] -> pixels (N, 2) of the image rendered at this pose / tilt."""
        R_tilt = self.R_robot_tilt(roll_rad, pitch_rad)
        return project_points(self._K, x_m, y_m, theta_rad, P_world, R_tilt)

    def homography_texel_to_pixel(
        self, x_m: float, y_m: float, theta_rad: float, *, roll_rad: float = 0.0,
        pitch_rad: float = 0.0,
    ) -> np.ndarray:  # fmt: skip
        """G (3, 3): texel (a, b, 1) -> pixel of the rendered image (not supersampled)."""
        return texel_to_pixel_homography(
            self._K, self._K_tex, self.ceiling.d_star_m, x_m, y_m, theta_rad,
            self.R_robot_tilt(roll_rad, pitch_rad),
        )  # fmt: skip

    def _crop(self, a0: int, b0: int, w: int, h: int) -> np.ndarray:
        """Texture texels [b0, b0 + h) x [a0, a0 + w) of the periodic tile."""
        rows, cols = self.ceiling.texture.shape
        a0p, b0p = a0 % cols, b0 % rows
        tp = self._tex_padded
        if a0p + w <= tp.shape[1] and b0p + h <= tp.shape[0]:
            return tp[b0p : b0p + h, a0p : a0p + w]
        tex = self.ceiling.texture
        return tex[np.ix_(np.arange(b0, b0 + h) % rows, np.arange(a0, a0 + w) % cols)]

    def render_clean(
        self, x_m: float, y_m: float, theta_rad: float, *, roll_rad: float = 0.0,
        pitch_rad: float = 0.0,
    ) -> np.ndarray:  # fmt: skip
        """Noise-free anti-aliased image (H, W) uint8 (no blur, no pixel noise)."""
        G = texel_to_pixel_homography(
            self._K_ss, self._K_tex, self.ceiling.d_star_m, x_m, y_m, theta_rad,
            self.R_robot_tilt(roll_rad, pitch_rad),
        )  # fmt: skip
        # Footprint in texel coordinates: the supersampled image corners through G^-1.
        ab = np.linalg.solve(G, self._corners_ss)
        ab = ab[:2] / ab[2]
        a0 = int(math.floor(ab[0].min())) - 2
        b0 = int(math.floor(ab[1].min())) - 2
        w = int(math.ceil(ab[0].max())) + 3 - a0
        h = int(math.ceil(ab[1].max())) + 3 - b0
        crop = self._crop(a0, b0, w, h)
        G_crop = G @ np.array([[1.0, 0.0, a0], [0.0, 1.0, b0], [0.0, 0.0, 1.0]])
        if abs(G_crop[2, 0]) < 1e-12 and abs(G_crop[2, 1]) < 1e-12:
            img = cv2.warpAffine(
                crop,
                G_crop[:2] / G_crop[2, 2],
                self._size_ss,
                flags=cv2.INTER_LINEAR,
                borderMode=cv2.BORDER_REPLICATE,
            )
        else:  # a tilted camera: general homography
            img = cv2.warpPerspective(
                crop, G_crop, self._size_ss, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
            )
        if self.params.supersample > 1:
            img = cv2.resize(
                img, (self.params.width_px, self.params.height_px), interpolation=cv2.INTER_AREA
            )
        return img

    def render(
        self,
        x_m: float,
        y_m: float,
        theta_rad: float,
        rng: np.random.Generator | None = None,
        *,
        roll_rad: float = 0.0,
        pitch_rad: float = 0.0,
    ) -> np.ndarray:
        """Image (height_px, width_px) uint8 from the TRUE robot pose (x, y [m], theta [rad]).

        ``roll_rad``, ``pitch_rad``: true chassis tilt (graphnav.sim.tilt); default level.

        Blur sigma and pixel noise from [sensors.camera]; noise drawn from ``rng``
        (no noise when ``rng`` is None). With ``pixel_noise_bank`` (default) the noise
        bank is drawn from the first ``rng`` passed to this camera, and each frame
        uses a window of it at a random offset drawn from ``rng``.
        """
        img = self.render_clean(x_m, y_m, theta_rad, roll_rad=roll_rad, pitch_rad=pitch_rad)
        if self.params.blur_sigma_px > 0:
            img = cv2.GaussianBlur(img, (0, 0), self.params.blur_sigma_px)
        if rng is not None and self.params.pixel_noise_std > 0:
            img = self._add_noise(img, rng)
        return img

    def _add_noise(self, img: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Add white Gaussian noise (std pixel_noise_std grey levels), saturate to uint8."""
        std = self.params.pixel_noise_std
        h, w = img.shape
        if not self.params.pixel_noise_bank:
            noise = rng.standard_normal(img.shape, dtype=np.float32) * np.float32(std)
            return np.clip(np.rint(img.astype(np.float32) + noise), 0, 255).astype(np.uint8)
        if self._noise_bank is None:
            # Drawn once, from the first Generator passed (the world's camera stream).
            bank = rng.standard_normal((2 * h, 2 * w), dtype=np.float32) * np.float32(std)
            self._noise_bank = np.rint(bank).astype(np.int16)
        i = int(rng.integers(0, h + 1))
        j = int(rng.integers(0, w + 1))
        out = img.astype(np.int16)
        out += self._noise_bank[i : i + h, j : j + w]
        return np.clip(out, 0, 255).astype(np.uint8)
