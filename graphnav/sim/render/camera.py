"""Upward-looking camera rendering the textured ceiling from the TRUE pose.

Frames (docs/design/conventions.md "Frames"): world z up, camera centre at height 0,
ceiling plane Z_world = d*, R_robot_camera = [[0, 1, 0], [-1, 0, 0], [0, 0, 1]] and

    R_world_camera = Rz(theta) R_robot_tilt R_robot_camera Rz(mount_yaw),
    c = (x, y, 0) + Rz(theta) (lever_x, lever_y, 0),   pixel ~ K R_camera_world (P - c).

``R_robot_tilt`` (3, 3) from graphnav.sim.render.tilt (None = level). Mount yaw, lever
arm, distortion and K are the TRUE values of [sensors.camera]; the estimators get the
calibrated copy of graphnav.sim.calibration.

Rendering (docs/design/simulator.md "Rendering paths"): the plain path warps the tile
with G ~ K (R + t e3^T / d*) K_tex^-1 (R = R_camera_world, t = -R c); the map path
(distortion, rolling shutter, exposure or relief) intersects each pixel's ray with the
plane on a coarse grid (graphnav.sim.render.maps), remaps, and composites the relief
(graphnav.sim.render.relief_paint).

Timing: t_s is the END of the readout of the last row; row r of H is read at
t_r = t_s - readout_time_s (H - 1 - r) / H and exposed over [t_r - exposure_time_s,
t_r] (docs/design/simulator.md "Rolling shutter and exposure", "Motion blur").
Anti-aliasing by ``antialias`` ("prefilter" or "supersample", docs/design/simulator.md
"Anti-aliasing"); then the optics blur ``blur_sigma_px`` and the sensor's output stage
(graphnav.sim.render.sensor_output).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import cv2
import numpy as np

from graphnav.config.sim import CameraParams, WorldParams
from graphnav.sim.render.ceiling import Ceiling, make_ceiling
from graphnav.sim.render.lens import dist_coeffs, distort_normalized, is_distorted, undistort_pixels
from graphnav.sim.render.maps import make_grid, plane_points, upsample_xy
from graphnav.sim.render.prefilter import prefilter_sigma_texels, prefilter_texture
from graphnav.sim.render.relief import PatchSurface, build_surfaces, random_patches
from graphnav.sim.render.relief_paint import ReliefPainter
from graphnav.sim.render.sensor_output import SensorOutput
from graphnav.sim.render.texture_cache import cached_array
from graphnav.sim.render.tilt import camera_tilt_rotation
from graphnav.sim.streams import stream_rng

__all__ = [
    "R_ROBOT_CAMERA",
    "PoseAt",
    "MAX_SUB_EXPOSURES",
    "MISSING_BLUR_STD_PX",
    "MIN_BLUR_PX",
    "COV_NODE_STEP",
    "WINDOW_SLACK_TEXELS",
    "REMAP_MAX_SIDE",
    "camera_matrix",
    "R_world_camera",
    "camera_centre",
    "project_points",
    "texel_to_pixel_homography",
    "variance_kernel",
    "CeilingCamera",
]

R_ROBOT_CAMERA = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
PoseAt = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]]
# a frame of _render_frame: clean image, light mask or None, "fold" motion covariance or None
_Frame = tuple[np.ndarray, np.ndarray | None, tuple[float, float, float] | None]
MAX_SUB_EXPOSURES = 16
MISSING_BLUR_STD_PX = 0.3  # blur std the midpoint rule may miss, L / (n sqrt 12)
MIN_BLUR_PX = 0.05  # below this image motion over the exposure, one sample
COV_NODE_STEP = 4  # node spacing (in grid nodes) of the motion covariance of "fold"
# margin of the cached texture window around a crop (CeilingCamera._sample_crop): 32
# texels = 13 cm at 4 mm texels, ~25 frames of travel at 0.15 m/s
WINDOW_SLACK_TEXELS = 32
# cv2.remap's limit on its source image: each side below SHRT_MAX
REMAP_MAX_SIDE = 32767


def camera_matrix(cam: CameraParams) -> np.ndarray:
    """Pinhole K (3, 3) from [sensors.camera]."""
    return np.array([[cam.fx_px, 0.0, cam.cx_px], [0.0, cam.fy_px, cam.cy_px], [0.0, 0.0, 1.0]])


def _Rz(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def R_world_camera(
    theta_rad: float, R_robot_tilt: np.ndarray | None = None, mount_yaw_rad: float = 0.0
) -> np.ndarray:
    """Camera orientation (3, 3): Rz(theta) [R_robot_tilt] R_robot_camera [Rz(mount_yaw)].

    ``R_robot_tilt`` (3, 3): roll / pitch of the camera in the robot frame
    (:func:`graphnav.sim.render.tilt.camera_tilt_rotation`); None = level camera.
    ``mount_yaw_rad``: rotation about the optical axis (docs/design/simulator.md "Camera
    model").
    """
    Rz = _Rz(theta_rad)
    if R_robot_tilt is None:
        R = Rz @ R_ROBOT_CAMERA
    else:
        R = Rz @ np.asarray(R_robot_tilt, dtype=float) @ R_ROBOT_CAMERA
    if mount_yaw_rad != 0.0:
        R = R @ _Rz(mount_yaw_rad)
    return R


def camera_centre(
    x_m: float, y_m: float, theta_rad: float, lever_arm_m: tuple[float, float] = (0.0, 0.0)
) -> np.ndarray:
    """Camera centre (3,) in the world: (x, y, 0) + Rz(theta) (lever_x, lever_y, 0)."""
    lx, ly = lever_arm_m
    if lx == 0.0 and ly == 0.0:
        return np.array([x_m, y_m, 0.0])
    c, s = math.cos(theta_rad), math.sin(theta_rad)
    return np.array([x_m + c * lx - s * ly, y_m + s * lx + c * ly, 0.0])


def project_points(
    K: np.ndarray,
    x_m: float,
    y_m: float,
    theta_rad: float,
    P_world: np.ndarray,
    R_robot_tilt: np.ndarray | None = None,
    *,
    dist_coeffs: np.ndarray | None = None,
    mount_yaw_rad: float = 0.0,
    lever_arm_m: tuple[float, float] = (0.0, 0.0),
) -> np.ndarray:
    """Projection of world points (N, 3) [m] to pixels (N, 2) for robot pose (x, y, theta).

    ``R_robot_tilt``, ``mount_yaw_rad``, ``lever_arm_m`` as in the module docstring;
    ``dist_coeffs`` (5,) OpenCV (k1, k2, p1, p2, k3), None = pinhole. Points at or
    behind the camera plane give NaN.
    """
    P = np.asarray(P_world, dtype=float).reshape(-1, 3)
    R_cw = R_world_camera(theta_rad, R_robot_tilt, mount_yaw_rad).T
    P_cam = (P - camera_centre(x_m, y_m, theta_rad, lever_arm_m)) @ R_cw.T
    z = P_cam[:, 2]
    if dist_coeffs is not None and is_distorted(dist_coeffs):
        with np.errstate(divide="ignore", invalid="ignore"):
            xy = distort_normalized(P_cam[:, :2] / z[:, None], dist_coeffs)
        uv = xy * np.array([K[0, 0], K[1, 1]]) + K[:2, 2]
        uv[z <= 0] = np.nan
        return uv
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
    *,
    mount_yaw_rad: float = 0.0,
    lever_arm_m: tuple[float, float] = (0.0, 0.0),
) -> np.ndarray:
    """G (3, 3) with pixel ~ G (a, b, 1): G = K (R + t e3^T / d*) K_tex^-1.

    R = R_camera_world (module docstring), t = -R c (c the camera centre). Pinhole only
    (docs/design/simulator.md "Rendering paths").
    """
    R = R_world_camera(theta_rad, R_robot_tilt, mount_yaw_rad).T  # R_camera_world
    t = -R @ camera_centre(x_m, y_m, theta_rad, lever_arm_m)
    H = R + np.outer(t, [0.0, 0.0, 1.0]) / d_star_m
    G = K @ H @ np.linalg.inv(K_tex)
    return G / G[2, 2]


def variance_kernel(var_px2: float) -> np.ndarray:
    """Symmetric 1-D kernel (sum 1) of variance ``var_px2`` [px^2]: the three taps
    [S/2, 1 - S, S/2] up to S = 1/2 (the spread of a blur shorter than ~2.4 px), a
    sampled Gaussian of that variance beyond."""
    S = max(float(var_px2), 0.0)
    if S <= 0.5:
        return np.array([0.5 * S, 1.0 - S, 0.5 * S])
    sd = math.sqrt(S)
    return cv2.getGaussianKernel(2 * int(math.ceil(4.0 * sd)) + 1, sd, cv2.CV_64F).ravel()


def _trim_taps(kernel: np.ndarray, tol: float = 1e-3) -> np.ndarray:
    """``kernel`` (odd length, symmetric) without its end taps below ``tol``, renormalised
    to sum 1 (a 7-tap optics x motion kernel of the lab is 5 taps: ~10 % less filtering;
    the variance moves by < 2 tol (k/2)^2 px^2)."""
    n = 0
    while len(kernel) - 2 * n > 1 and kernel[n] < tol:
        n += 1
    k = kernel[n : len(kernel) - n] if n else kernel
    return k / k.sum()


class CeilingCamera:
    """Renders 8-bit grayscale images (height_px, width_px) of the ceiling from a robot pose.

    ``texture`` (optional 2-D uint8) replaces the configured texture (tests).
    ``seed``: run seed of the camera's random streams ("camera.flicker").
    Pose methods take the chassis tilt ``roll_rad``, ``pitch_rad`` (default 0:
    level chassis; the time process lives in :class:`graphnav.sim.world.World`);
    the fixed mount (tilt, yaw, lever arm) of [sensors.camera] is always applied.
    """

    def __init__(
        self,
        world: WorldParams,
        cam: CameraParams,
        base_dir: str = ".",
        *,
        texture: np.ndarray | None = None,
        seed: int = 0,
    ) -> None:
        self.params = cam
        self.ceiling: Ceiling = make_ceiling(world, base_dir, texture)
        self._K = camera_matrix(cam)
        self._prefilter = cam.antialias == "prefilter"
        f = 1 if self._prefilter else cam.supersample
        self._f = f
        S = np.array([[f, 0.0, (f - 1) / 2.0], [0.0, f, (f - 1) / 2.0], [0.0, 0.0, 1.0]])
        self._K_ss = S @ self._K
        self._size_ss = (cam.width_px * f, cam.height_px * f)
        self._K_tex = self.ceiling.K_tex
        self._dist = dist_coeffs(cam)
        self._distorted = is_distorted(self._dist)
        self._lever = (float(cam.lever_arm_x_m), float(cam.lever_arm_y_m))
        self._yaw = float(cam.mount_yaw_rad)
        self._timed = cam.readout_time_s > 0.0 or cam.exposure_time_s > 0.0
        patches = tuple(world.relief_patches) + random_patches(
            world.relief_random_count, world.relief_area_m,
            stream_rng(world.texture_seed, "camera.relief"),
        )  # fmt: skip
        tex = self.ceiling.texture
        s = self.ceiling.metres_per_texel
        surfaces = build_surfaces(patches, self.ceiling.d_star_m, tex, s)
        self._use_maps = self._distorted or self._timed or bool(surfaces)
        self._grid = None
        r_max = math.hypot(cam.width_px, cam.height_px) / (2.0 * min(cam.fx_px, cam.fy_px))
        if self._use_maps or cam.vignetting > 0.0:
            self._grid = make_grid(
                self._size_ss[0], self._size_ss[1], cam.map_grid_px,
                lambda uv: undistort_pixels(uv, self._K, self._dist), f,
            )  # fmt: skip
            r_max = max(r_max, float(np.max(np.linalg.norm(self._grid.rays[..., :2], axis=-1))))
            border = np.zeros(self._grid.rays.shape[:2], bool)
            border[[0, -1], :] = True
            border[:, [0, -1]] = True
            self._grid_border = np.nonzero(border)
            # the nodes of _motion_cov (every COV_NODE_STEP-th interior one) and their
            # neighbours right, left, below, above, as slices of the (nv, nu) grid
            nv, nu = self._grid.rays.shape[:2]
            k = COV_NODE_STEP

            def sl(dj: int, di: int) -> tuple[slice, slice]:
                return slice(1 + dj, nv - 1 + dj, k), slice(1 + di, nu - 1 + di, k)

            self._cov_nodes = (sl(0, 0), sl(0, 1), sl(0, -1), sl(1, 0), sl(-1, 0))
            # row-time offsets t_row - t_s of the grid rows (module docstring "Timing")
            v_out = np.minimum(self._grid.v_out, cam.height_px - 1.0)
            self._row_dt = -(cam.readout_time_s * (cam.height_px - 1.0 - v_out) / cam.height_px)
        # (tilt key, rotated rays, (A_x, A_y) of _base_coarse) of the last tilt
        self._rays_cache: tuple[bytes | None, np.ndarray, tuple[np.ndarray, ...]] | None = None
        self._tilt_memo: tuple[tuple[float, float], np.ndarray | None] | None = None  # _tilt's
        self._optics_kernels: dict[float, np.ndarray] = {}  # _blur's, by sigma
        # Pad the tile by a wrapped margin so that any footprint crop is one slice.
        ratio = self.ceiling.d_star_m / self.ceiling.metres_per_texel
        diag_px = math.hypot(cam.width_px, cam.height_px)
        margin = int(math.ceil(diag_px / min(cam.fx_px, cam.fy_px) * ratio)) + 8
        margin = max(margin, int(math.ceil(2.0 * r_max * ratio * 1.05)) + 16)
        self._margin = margin
        self._r_max = r_max
        # derived copies of the texture, shared by every camera of this process when the
        # texture is a cached one (graphnav.sim.render.texture_cache; read-only)
        ckey = self.ceiling.cache_key

        def derived(tag: tuple, build: Callable[[], np.ndarray]) -> np.ndarray:
            return build() if ckey is None else cached_array((ckey, *tag), build)

        self._tex_padded = derived(("pad", margin), lambda: self._pad(tex))
        f_pre = 0.5 * (cam.fx_px + cam.fy_px)  # focal length of the pre-filter
        # The plain path with the pre-filter folds the optics blur into it
        # (docs/design/simulator.md "Anti-aliasing"): render() samples that texture and
        # skips the per-frame GaussianBlur; render_clean() the aperture-only one.
        self._fold_blur = self._prefilter and not self._use_maps and cam.blur_sigma_px > 0.0

        def texture_set(optics_sigma_px: float) -> tuple[np.ndarray, np.ndarray]:
            if not self._prefilter:
                return tex, self._tex_padded
            sig = prefilter_sigma_texels(self.ceiling.d_star_m, f_pre, s, optics_sigma_px)
            pre = derived(("prefilter", sig), lambda: prefilter_texture(tex, sig))
            return pre, derived(("prefilter+pad", sig, margin), lambda: self._pad(pre))

        # (texture, padded texture) to sample, by "blur folded in"; built when first used
        self._texture_set = texture_set
        self._tex_sets: dict[bool, tuple[np.ndarray, np.ndarray]] = {}
        self._textures(self._fold_blur)  # built now (set-up), not in the first frame
        # the relief patches' compositing (graphnav.sim.render.relief_paint); None without relief
        self._relief: ReliefPainter | None = None
        # the texture window's side, bounded by the footprint's square (2 r_max d* / s
        # and the crop's border) turned by 45 deg, plus the slack; first capacity of the
        # remap source of _remap_relief
        side = math.sqrt(2.0) * (2.0 * r_max * ratio + 6.0) + 2 * WINDOW_SLACK_TEXELS
        self._source_cap = int(math.ceil(side))
        self._source: np.ndarray | None = None
        if surfaces:
            self._relief = ReliefPainter(
                surfaces, self._grid, self._size_ss, metres_per_texel=s,
                f_render_px=min(cam.fx_px, cam.fy_px) * f,
                prefilter_f_px=f_pre if self._prefilter else None,
                atlas_width=self._source_cap,
            )  # fmt: skip
        # the relief drawn by the base plane's remap (_remap_relief) on the map path of a
        # single render, while the source image fits cv2.remap
        self._relief_in_maps = self._relief is not None and self._source_fits(self._source_cap)
        w, h = self._size_ss
        self._corners_ss = np.array(
            [[-0.5, -0.5, 1.0], [w - 0.5, -0.5, 1.0], [w - 0.5, h - 0.5, 1.0], [-0.5, h - 0.5, 1.0]]
        ).T
        # Photometry, emitters and pixel noise (graphnav.sim.render.sensor_output).
        self._output = SensorOutput(cam, self._K, self._dist, seed)
        # (a0, b0, texels): the contiguous texture window of _sample_crop, by "blur folded"
        self._windows: dict[bool, tuple[int, int, np.ndarray]] = {}

    def _textures(self, folded: bool) -> tuple[np.ndarray, np.ndarray]:
        """(texture, padded texture) sampled by the renderer, with the optics blur folded
        into the pre-filter (``folded``) or not."""
        if folded not in self._tex_sets:
            sigma = self.params.blur_sigma_px if folded else 0.0
            self._tex_sets[folded] = self._texture_set(sigma)
        return self._tex_sets[folded]

    def _pad(self, tex: np.ndarray) -> np.ndarray:
        m = self._margin
        return np.pad(tex, ((0, min(m, 4 * tex.shape[0])), (0, min(m, 4 * tex.shape[1]))), "wrap")

    @property
    def K(self) -> np.ndarray:
        """Pinhole matrix K (3, 3) of the rendered images."""
        return self._K.copy()

    @property
    def dist_coeffs(self) -> np.ndarray:
        """TRUE distortion coefficients (5,) (k1, k2, p1, p2, k3) of the rendered images."""
        return self._dist.copy()

    @property
    def shape(self) -> tuple[int, int]:
        """(height_px, width_px) of the rendered images."""
        return self.params.height_px, self.params.width_px

    @property
    def surfaces(self) -> list[PatchSurface]:
        """Relief patches (graphnav.sim.render.relief), far to near."""
        return [] if self._relief is None else list(self._relief.surfaces)

    @property
    def last_gain(self) -> float:
        """Auto-exposure gain of the last rendered frame (1 before the first, or without AE)."""
        return self._output.last_gain

    @property
    def needs_pose_history(self) -> bool:
        """True when rendering reads poses before the frame time (rolling shutter, blur)."""
        return self._timed

    def R_robot_tilt(self, roll_rad: float = 0.0, pitch_rad: float = 0.0) -> np.ndarray | None:
        """Chassis tilt composed with the mounting misalignment (3, 3); None when level."""
        p = self.params
        return camera_tilt_rotation(roll_rad, pitch_rad, p.mount_roll_rad, p.mount_pitch_rad)

    def _tilt(self, roll_rad: float, pitch_rad: float) -> np.ndarray | None:
        """:meth:`R_robot_tilt`, kept for the last (roll, pitch) (a level chassis: once per
        run); the renderer's own copy, never modified."""
        key = (roll_rad, pitch_rad)
        if self._tilt_memo is None or self._tilt_memo[0] != key:
            self._tilt_memo = (key, self.R_robot_tilt(roll_rad, pitch_rad))
        return self._tilt_memo[1]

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
        """World points (N, 3) [m] -> pixels (N, 2) of the image rendered at this pose / tilt.

        With the TRUE distortion, mount yaw and lever arm (global shutter: the pose of
        every row is the given one).
        """
        R_tilt = self.R_robot_tilt(roll_rad, pitch_rad)
        return project_points(
            self._K, x_m, y_m, theta_rad, P_world, R_tilt,
            dist_coeffs=self._dist if self._distorted else None,
            mount_yaw_rad=self._yaw, lever_arm_m=self._lever,
        )  # fmt: skip

    def homography_texel_to_pixel(
        self, x_m: float, y_m: float, theta_rad: float, *, roll_rad: float = 0.0,
        pitch_rad: float = 0.0,
    ) -> np.ndarray:  # fmt: skip
        """G (3, 3): texel (a, b, 1) -> pixel of the rendered image (pinhole part only)."""
        return texel_to_pixel_homography(
            self._K, self._K_tex, self.ceiling.d_star_m, x_m, y_m, theta_rad,
            self.R_robot_tilt(roll_rad, pitch_rad), mount_yaw_rad=self._yaw,
            lever_arm_m=self._lever,
        )  # fmt: skip

    def _crop(
        self, a0: int, b0: int, w: int, h: int, tex: np.ndarray | None = None,
        padded: np.ndarray | None = None,
    ) -> np.ndarray:  # fmt: skip
        """Texture texels [b0, b0 + h) x [a0, a0 + w) of the periodic tile."""
        tex = self.ceiling.texture if tex is None else tex
        tp = self._tex_padded if padded is None else padded
        rows, cols = tex.shape
        a0p, b0p = a0 % cols, b0 % rows
        if a0p + w <= tp.shape[1] and b0p + h <= tp.shape[0]:
            return tp[b0p : b0p + h, a0p : a0p + w]
        return tex[np.ix_(np.arange(b0, b0 + h) % rows, np.arange(a0, a0 + w) % cols)]

    def _sample_crop(
        self, a0: int, b0: int, w: int, h: int, folded: bool = False
    ) -> np.ndarray:  # fmt: skip
        """Texels [b0, b0 + h) x [a0, a0 + w) of the sampled (pre-filtered) tile, as a view
        into a contiguous window kept from frame to frame; ``folded``: of the tile with the
        optics blur folded into the pre-filter (:meth:`_textures`).

        The same texels as :meth:`_crop` with a short row stride (docs/results/simulator.md
        "Texture window"). The window is a square around the request's centre of side its
        diagonal (a footprint turning on the spot stays inside) plus
        ``WINDOW_SLACK_TEXELS`` on each side, rebuilt when a request leaves it. With the
        relief drawn by the base remap the unfolded window lives in the remap source
        (:meth:`_source_window`).
        """
        win = self._windows.get(folded)
        if win is not None:
            wa, wb, arr = win
            i, j = a0 - wa, b0 - wb
            if i >= 0 and j >= 0 and i + w <= arr.shape[1] and j + h <= arr.shape[0]:
                return arr[j : j + h, i : i + w]
        side = int(math.ceil(math.hypot(w, h))) + 2 * WINDOW_SLACK_TEXELS
        wa, wb = a0 - (side - w) // 2, b0 - (side - h) // 2
        texels = self._crop(wa, wb, side, side, *self._textures(folded))
        if folded or not self._relief_in_maps:
            arr = np.ascontiguousarray(texels)
        else:  # the top left of the remap source of _remap_relief
            arr = self._source_window(side)
            np.copyto(arr, texels)
        self._windows[folded] = (wa, wb, arr)
        return arr[b0 - wb : b0 - wb + h, a0 - wa : a0 - wa + w]

    # ---------------------------------------------------------------- plain path
    def _render_homography(
        self, x_m: float, y_m: float, theta_rad: float, R_tilt: np.ndarray | None,
        folded: bool = False,
    ) -> np.ndarray:  # fmt: skip
        G = texel_to_pixel_homography(
            self._K_ss, self._K_tex, self.ceiling.d_star_m, x_m, y_m, theta_rad, R_tilt,
            mount_yaw_rad=self._yaw, lever_arm_m=self._lever,
        )  # fmt: skip
        # Footprint in texel coordinates: the supersampled image corners through G^-1.
        ab = np.linalg.solve(G, self._corners_ss)
        ab = ab[:2] / ab[2]
        a0 = int(math.floor(ab[0].min())) - 2
        b0 = int(math.floor(ab[1].min())) - 2
        w = int(math.ceil(ab[0].max())) + 3 - a0
        h = int(math.ceil(ab[1].max())) + 3 - b0
        crop = self._sample_crop(a0, b0, w, h, folded)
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
        return img

    # ------------------------------------------------------------------ map path
    def _row_poses(
        self, pose_at: PoseAt | None, pose: tuple[float, float, float], t_rows: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(theta, cx, cy) of the camera per grid row (column vectors (nv, 1))."""
        if pose_at is None:
            th = np.full(t_rows.shape, pose[2])
            x = np.full(t_rows.shape, pose[0])
            y = np.full(t_rows.shape, pose[1])
        else:
            x, y, th = pose_at(t_rows)
        lx, ly = self._lever
        c, s = np.cos(th), np.sin(th)
        cx = x + c * lx - s * ly
        cy = y + s * lx + c * ly
        return th[:, None], cx[:, None], cy[:, None]

    def _row_poses_batch(
        self, pose_at: PoseAt | None, pose: tuple[float, float, float], times: list[np.ndarray]
    ) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """:meth:`_row_poses` of each row-time array of ``times`` (equal lengths), with one
        look-up of the concatenated times."""
        if not times:
            return []
        th, cx, cy = self._row_poses(pose_at, pose, np.concatenate(times))
        n = len(times[0])
        return [(th[i : i + n], cx[i : i + n], cy[i : i + n]) for i in range(0, len(th), n)]

    def _base_coarse(
        self, poses: list[tuple[np.ndarray, np.ndarray, np.ndarray]]
    ) -> list[tuple[np.ndarray, np.ndarray]]:
        """Texel coordinates (a, b) = (X / s + c_a, Y / s + c_b) (nv, nu) each of the base
        plane at the grid nodes, for each sub-exposure's row poses (theta, cx, cy) of
        ``poses``, with the rays of the last :meth:`_rays_M`.

        With (A_x, A_y) = (d* / s) (r_x, r_y) / r_z of the rotated rays (graphnav.sim.render.maps),
        a = cos(theta) A_x - sin(theta) A_y + cx / s + c_a and b = sin(theta) A_x +
        cos(theta) A_y + cy / s + c_b; all sub-exposures in one set of (n, nv, nu) array
        operations.
        """
        Ax, Ay = self._rays_cache[2]
        c_a, c_b = self.ceiling.centre_texel
        inv_s = 1.0 / self.ceiling.metres_per_texel
        if len(poses) == 1:  # one set of row poses ((nv, 1) each): no stacking
            th, cx, cy = poses[0]
            cos_t, sin_t = np.cos(th), np.sin(th)
        else:
            cos_t = np.stack([np.cos(th) for th, _, _ in poses])  # (n, nv, 1)
            sin_t = np.stack([np.sin(th) for th, _, _ in poses])
            cx = np.stack([q[1] for q in poses])
            cy = np.stack([q[2] for q in poses])
        a = cos_t * Ax
        a -= sin_t * Ay
        a += cx * inv_s + c_a
        b = sin_t * Ax
        b += cos_t * Ay
        b += cy * inv_s + c_b
        return [(a, b)] if len(poses) == 1 else list(zip(a, b, strict=True))

    def _crop_box(self, ab: tuple[np.ndarray, np.ndarray]) -> tuple[int, int, int, int]:
        """(a0, b0, width, height): the texels that the texel coordinates ``ab`` = (a, b)
        (nv, nu) at the nodes sample, with two texels to spare."""
        a, b = ab
        a0 = int(math.floor(a.min())) - 2
        b0 = int(math.floor(b.min())) - 2
        return a0, b0, int(math.ceil(a.max())) + 3 - a0, int(math.ceil(b.max())) + 3 - b0

    def _remap_base(self, ab: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
        """The base plane from its texel coordinates ``ab`` = (a, b) (nv, nu) at the nodes."""
        w, h = self._size_ss
        a0, b0, cw, ch = self._crop_box(ab)
        crop = self._sample_crop(a0, b0, cw, ch)
        # the map relative to the crop, (a - a0, b - b0) rounded to float32 as it is written
        # into the block to upsample (no float64 temporary; the caller keeps ab)
        mx, my = upsample_xy(ab, self._grid.g, 0, w, 0, h, offsets=(a0, b0))
        return cv2.remap(crop, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)

    def _remap_relief(
        self, ab: tuple[np.ndarray, np.ndarray], rays_M: np.ndarray,
        row_pose: tuple[np.ndarray, np.ndarray, np.ndarray],
    ) -> tuple[np.ndarray, np.ndarray | None]:  # fmt: skip
        """(image, light-emitter mask or None): the base plane of ``ab`` (as
        :meth:`_remap_base`) with the relief patches at the row poses ``row_pose``, in one
        cv2.remap of the source image that holds the texture window above the patches'
        atlas (:meth:`_source_window`); the patches' maps are written into the base maps
        where they are shown (ReliefPainter.write_maps)."""
        w, h = self._size_ss
        self._sample_crop(*self._crop_box(ab))  # the texture window, kept in the source
        relief = self._relief
        if not self._relief_in_maps:  # the window outgrew cv2.remap's limit: painted
            img = self._remap_base(ab)
            return img, relief.paint(img, rays_M, *row_pose)
        wa, wb, _ = self._windows[False]
        # the maps relative to the source's origin, texel (wa, wb) of the window
        mx, my = upsample_xy(ab, self._grid.g, 0, w, 0, h, offsets=(wa, wb))
        cand = relief.write_maps(mx, my, rays_M, *row_pose, (0, self._source_cap))
        img = cv2.remap(self._source, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        return img, relief.emitters(img, cand)

    def _source_fits(self, cap: int) -> bool:
        """True when a source of capacity ``cap`` (:meth:`_source_window`) fits cv2.remap."""
        atlas = self._relief.atlas
        return max(cap + atlas.shape[0], atlas.shape[1]) < REMAP_MAX_SIDE

    def _source_window(self, side: int) -> np.ndarray:
        """The (side, side) top left of the remap source of :meth:`_remap_relief`: rows
        [0, cap) for the texture window, the relief's atlas from row cap (cap the source's
        capacity, grown when a window does not fit; zero elsewhere)."""
        if self._source is None or side > self._source_cap:
            cap = self._source_cap if side <= self._source_cap else side + 2 * WINDOW_SLACK_TEXELS
            atlas = self._relief.atlas
            src = np.zeros((cap + atlas.shape[0], max(cap, atlas.shape[1])), np.uint8)
            src[cap:, : atlas.shape[1]] = atlas
            self._source, self._source_cap = src, cap
            self._relief_in_maps = self._source_fits(cap)
        return self._source[:side, :side]

    def _warp_base(
        self, first: tuple[tuple[np.ndarray, np.ndarray], np.ndarray],
        ab: tuple[np.ndarray, np.ndarray],
    ) -> np.ndarray:  # fmt: skip
        """A later sub-exposure (texel coordinates ``ab`` = (a, b) at the grid nodes) warped
        from ``first`` = (its ab, its image) (docs/design/simulator.md "Motion blur")."""
        A = self._motion_affine(np.stack(first[0], axis=-1), np.stack(ab, axis=-1))
        return cv2.warpAffine(
            first[1], A, self._size_ss, flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
            borderMode=cv2.BORDER_REPLICATE,
        )  # fmt: skip

    def _motion_affine(self, ab_first: np.ndarray, ab_later: np.ndarray) -> np.ndarray:
        """Affine A (2, 3) with img_later(u) ~ img_first(A [u; 1]) (motion-blur "warp").

        The pixel u of the later sub-exposure sees the texel ab_later(u), which the first
        sub-exposure shows at u' = u + J^-1 (ab_later(u) - ab_first(u)), J = d ab_first /
        d u (central differences on the grid; the motion is < 1.1 px at the lab's speed,
        so the first-order step is within ~0.01 px). A is the least-squares fit of u'
        over the grid nodes; the displacement field of a distorted lens or a rolling
        shutter is not exactly affine, the residual is part of the error of
        docs/results/simulator.md "Motion blur options".
        """
        grid = self._grid
        g = float(grid.g)
        d_v, d_u = np.gradient(ab_first, g, g, axis=(0, 1))  # (nv, nu, 2) each
        # J = [[da/du, da/dv], [db/du, db/dv]] per node; solve J du = delta
        j11, j12 = d_u[..., 0], d_v[..., 0]
        j21, j22 = d_u[..., 1], d_v[..., 1]
        delta = ab_later - ab_first
        det = j11 * j22 - j12 * j21
        du = (j22 * delta[..., 0] - j12 * delta[..., 1]) / det
        dv = (j11 * delta[..., 1] - j21 * delta[..., 0]) / det
        uu, vv = np.meshgrid(grid.u, grid.v)
        X = np.column_stack([uu.ravel(), vv.ravel(), np.ones(uu.size)])
        Y = np.column_stack([(uu + du).ravel(), (vv + dv).ravel()])
        A = np.linalg.lstsq(X, Y, rcond=None)[0]  # (3, 2)
        return np.ascontiguousarray(A.T)

    def _rays_M(self, R_tilt: np.ndarray | None) -> np.ndarray:
        """The grid's rays rotated by M = R_tilt R_robot_camera Rz(mount_yaw), (nv, nu, 3)
        (graphnav.sim.render.maps), kept while the tilt is unchanged (a level chassis:
        once per run)."""
        key = None if R_tilt is None else R_tilt.tobytes()
        if self._rays_cache is None or self._rays_cache[0] != key:
            M = R_world_camera(0.0, R_tilt, self._yaw)
            rays = self._grid.rays  # one (N, 3) product: the values of rays @ M.T per row
            rays_M = (rays.reshape(-1, 3) @ M.T).reshape(rays.shape)
            # the base plane's texel offsets per unit heading (_base_coarse)
            k = (self.ceiling.d_star_m / self.ceiling.metres_per_texel) / rays_M[..., 2]
            self._rays_cache = (key, rays_M, (rays_M[..., 0] * k, rays_M[..., 1] * k))
        return self._rays_cache[1]

    def _render_frame(
        self, x_m: float, y_m: float, theta_rad: float, R_tilt: np.ndarray | None,
        t_s: float, pose_at: PoseAt | None, folded: bool = False,
    ) -> _Frame:  # fmt: skip
        """Clean image at OUTPUT resolution, the saturating light mask (or None) and, for
        ``motion_blur`` = "fold", the image motion's covariance over the exposure
        (:meth:`_motion_cov`; None otherwise); ``folded``: the plain path's image with the
        optics blur (:meth:`_textures`)."""
        p = self.params
        if not self._use_maps:
            img = self._render_homography(x_m, y_m, theta_rad, R_tilt, folded)
            if self._f > 1:
                img = cv2.resize(img, (p.width_px, p.height_px), interpolation=cv2.INTER_AREA)
            return img, None, None
        rays_M = self._rays_M(R_tilt)
        t_rows = t_s + self._row_dt
        pose = (x_m, y_m, theta_rad)
        e = p.exposure_time_s
        known = None  # the row poses "fold" looked up before handing over to "exact"
        if p.motion_blur in ("mid", "fold") or not (e > 0.0 and pose_at is not None):
            single, known = self._render_single(pose, R_tilt, t_rows, t_s, pose_at, rays_M)
            if single is not None:
                return single
        # "exact" / "warp" below: n sub-exposures (docs/design/simulator.md "Motion blur")
        plain_ok = not self._distorted and p.readout_time_s == 0.0
        n = 1
        # the row poses a frame needs, looked up in two batches (element for element the
        # values of one look-up per instant): the blur-length ends and the relief's
        # mid-exposure, then the sub-exposures
        if known is not None:  # (mid, start, end) -> (end, start, mid): the same values
            row_poses = [known[2], known[1], known[0]]
        else:
            first_batch = [t_rows, t_rows - e]
            if self._relief is not None:
                first_batch.append(t_rows - 0.5 * e)
            row_poses = self._row_poses_batch(pose_at, pose, first_batch)
        # largest motion of the base plane over the exposure: a rigid motion moves the
        # plane's points by an affine field, whose norm peaks on the footprint's border
        jj, ii = self._grid_border
        r = rays_M[jj, ii]
        th0, cx0, cy0 = (q[jj, 0] for q in row_poses[0])
        th1, cx1, cy1 = (q[jj, 0] for q in row_poses[1])
        X0, Y0 = plane_points(r, th0, cx0, cy0, self.ceiling.d_star_m)
        X1, Y1 = plane_points(r, th1, cx1, cy1, self.ceiling.d_star_m)
        m_per_px = self.ceiling.d_star_m / (min(p.fx_px, p.fy_px) * self._f)
        L_px = float(np.max(np.hypot(X1 - X0, Y1 - Y0))) / m_per_px
        if L_px >= MIN_BLUR_PX:
            k = int(math.ceil(L_px / (math.sqrt(12.0) * MISSING_BLUR_STD_PX) - 1e-9))
            n = min(MAX_SUB_EXPOSURES, max(2, k))
        offsets = [-0.5 * e] if n == 1 else [-e * (j + 0.5) / n for j in range(n)]
        acc = None
        subs: list[np.ndarray] = []
        # "warp" (the map path only: a plain render is already one warp): the later
        # sub-exposures are the first one warped by the image motion (_motion_affine)
        warp = p.motion_blur == "warp" and len(offsets) > 1 and not plain_ok
        first: tuple[tuple[np.ndarray, np.ndarray], np.ndarray] | None = None
        sub_poses = self._row_poses_batch(pose_at, pose, [t_rows + tau for tau in offsets])
        # the base plane's node maps of every sub-exposure at once (the map path)
        maps = None if plain_ok else self._base_coarse(sub_poses)
        for j, tau in enumerate(offsets):
            if maps is None:  # the base plane of a pinhole global shutter is one homography
                xs, ys, ts = pose if pose_at is None else (
                    float(v[0]) for v in pose_at(np.array([t_s + tau]))
                )  # fmt: skip
                img = self._render_homography(xs, ys, ts, R_tilt)
            elif not warp:
                img = self._remap_base(maps[j])
            elif first is None:
                img = self._remap_base(maps[0])
                first = (maps[0], img)
            else:
                img = self._warp_base(first, maps[j])
            if len(offsets) == 2:
                subs.append(img)
            elif acc is None:
                acc = img if len(offsets) == 1 else img.astype(np.uint16)
            else:
                # numpy's widening uint16 + uint8 add: the integers of cv2.add(dtype=CV_16U)
                # (16 x 255 fits in uint16, so it never saturates)
                np.add(acc, img, out=acc)
        if len(offsets) == 2:
            # the rounded mean of two: addWeighted(0.5, 0.5) equals the uint16 sum scaled by
            # 1/2 and rounded as convertScaleAbs below, for every pair of grey levels
            # (checked on all 65536)
            acc = cv2.addWeighted(subs[0], 0.5, subs[1], 0.5, 0.0)
        elif len(offsets) > 1:  # the mean of the sub-exposures, rounded
            acc = cv2.convertScaleAbs(acc, alpha=1.0 / len(offsets))
        light = None
        if self._relief is not None:
            # Relief at the middle of the exposure, unblurred (docs/design/simulator.md).
            th, cx, cy = row_poses[-1]
            light = self._relief.paint(acc, rays_M, th, cx, cy)
        img, light = self._to_output(acc, light)
        return img, light, None

    def _render_single(
        self, pose: tuple[float, float, float], R_tilt: np.ndarray | None, t_rows: np.ndarray,
        t_s: float, pose_at: PoseAt | None, rays_M: np.ndarray,
    ) -> tuple[_Frame | None, list | None]:  # fmt: skip
        """(:meth:`_render_frame`'s frame, None) with one render at the middle of the
        exposure (``motion_blur`` "mid" or "fold", or a still exposure); base and relief
        share the row poses (docs/design/simulator.md "Motion blur"). (None, the row poses
        at mid-exposure, its start and end) for "fold" when the RMS image motion over the
        exposure exceeds ``fold_max_blur_px`` (the caller renders "exact")."""
        p = self.params
        e = p.exposure_time_s
        moving = e > 0.0 and pose_at is not None
        tau = -0.5 * e if moving else 0.0
        fold = moving and p.motion_blur == "fold"
        times = [t_rows + tau, t_rows - e, t_rows] if fold else [t_rows + tau]
        poses = self._row_poses_batch(pose_at, pose, times)
        ab = cov = None
        if self._distorted or p.readout_time_s > 0.0 or fold:
            ab = self._base_coarse(poses[:1])[0]
        if fold:
            cov = self._motion_cov(ab, poses[1], poses[2])
            if 12.0 * (cov[0] + cov[1]) > p.fold_max_blur_px**2:
                return None, poses
        remapped = self._distorted or p.readout_time_s > 0.0
        light = None
        if remapped and self._relief_in_maps:
            img, light = self._remap_relief(ab, rays_M, poses[0])
        else:
            if remapped:
                img = self._remap_base(ab)
            else:  # the base plane of a pinhole global shutter is one homography
                xs, ys, ts = pose if pose_at is None else (
                    float(v[0]) for v in pose_at(np.array([t_s + tau]))
                )  # fmt: skip
                img = self._render_homography(xs, ys, ts, R_tilt)
            if self._relief is not None:
                light = self._relief.paint(img, rays_M, *poses[0])
        img, light = self._to_output(img, light)
        return (img, light, cov), None

    def _motion_cov(
        self, ab_mid: tuple[np.ndarray, np.ndarray],
        start: tuple[np.ndarray, ...], end: tuple[np.ndarray, ...],
    ) -> tuple[float, float, float]:  # fmt: skip
        """(S_uu, S_vv, S_uv) [output px^2]: the covariance of a uniform motion blur,
        S = mean over grid nodes of d d^T / 12, d the image motion [px] of the node over the
        exposure (row poses ``start`` to ``end``), d = J^-1 (ab_end - ab_start) with J =
        d ab / d u of the mid-exposure texel map ``ab_mid`` (central differences); every
        COV_NODE_STEP-th interior node (docs/design/simulator.md "Motion blur")."""
        c, right, left, below, above = self._cov_nodes
        a, b = ab_mid
        j11, j21 = a[right] - a[left], b[right] - b[left]  # 2 g d(a, b)/du
        j12, j22 = a[below] - a[above], b[below] - b[above]  # 2 g d(a, b)/dv
        Ax, Ay = (q[c] for q in self._rays_cache[2])
        th0, cx0, cy0 = (q[c[0]] for q in start)
        th1, cx1, cy1 = (q[c[0]] for q in end)
        dc, ds = np.cos(th1) - np.cos(th0), np.sin(th1) - np.sin(th0)  # (rows, 1)
        inv_s = 1.0 / self.ceiling.metres_per_texel
        da = dc * Ax - ds * Ay + (cx1 - cx0) * inv_s  # ab_end - ab_start (_base_coarse)
        db = ds * Ax + dc * Ay + (cy1 - cy0) * inv_s
        k = 2.0 * self._grid.g / (j11 * j22 - j12 * j21)
        du = (j22 * da - j12 * db) * k
        dv = (j11 * db - j21 * da) * k
        w = 1.0 / (12.0 * self._f**2 * du.size)
        return float(np.vdot(du, du)) * w, float(np.vdot(dv, dv)) * w, float(np.vdot(du, dv)) * w

    def _to_output(
        self, img: np.ndarray, light: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray | None]:  # fmt: skip
        """Render-resolution image and light mask shrunk to the output (INTER_AREA)."""
        if self._f == 1:
            return img, light
        size = (self.params.width_px, self.params.height_px)
        img = cv2.resize(img, size, interpolation=cv2.INTER_AREA)
        if light is not None:
            light = cv2.resize(light.astype(np.float32), size, interpolation=cv2.INTER_AREA) >= 0.5
        return img, light

    def _blur(
        self, img: np.ndarray, cov: tuple[float, float, float] | None, sigma_px: float
    ) -> np.ndarray:  # fmt: skip
        """``img`` through the optics Gaussian of ``sigma_px`` and, with the "fold" motion
        covariance ``cov`` = (S_uu, S_vv, S_uv) [px^2] (None = none), the motion blur
        folded in: one separable filter whose kernel per axis is the optics' sampled
        Gaussian convolved with a kernel of variance S_uu (S_vv), S_uv dropped
        (docs/design/simulator.md "Motion blur"; PSNR: docs/results/simulator.md)."""
        if cov is None:
            return img if sigma_px <= 0.0 else cv2.GaussianBlur(img, (0, 0), sigma_px)
        if sigma_px not in self._optics_kernels:
            # the kernel of GaussianBlur(sigma) on uint8: cvRound(6 sigma + 1) | 1 taps
            k = (int(round(6.0 * sigma_px + 1.0)) | 1) if sigma_px > 0.0 else 1
            g = cv2.getGaussianKernel(k, sigma_px, cv2.CV_64F).ravel() if k > 1 else [1.0]
            self._optics_kernels[sigma_px] = np.asarray(g, float)
        base = self._optics_kernels[sigma_px]
        kx, ky = (_trim_taps(np.convolve(base, variance_kernel(S))) for S in cov[:2])
        return cv2.sepFilter2D(img, -1, kx, ky)

    def render_clean(
        self, x_m: float, y_m: float, theta_rad: float, *, roll_rad: float = 0.0,
        pitch_rad: float = 0.0, t_s: float = 0.0, pose_at: PoseAt | None = None,
    ) -> np.ndarray:  # fmt: skip
        """Noise-free anti-aliased image (H, W) uint8: no optics blur, photometry or noise;
        with its motion blur (for "fold" the motion part of :meth:`_blur`).

        ``t_s``: frame time (end of the last row's readout); ``pose_at``: times (N,) ->
        (x, y, theta) arrays of the TRUE past poses (rolling shutter, exposure); None =
        the pose (x_m, y_m, theta_rad) at every instant.
        """
        R_tilt = self._tilt(roll_rad, pitch_rad)
        img, _, cov = self._render_frame(x_m, y_m, theta_rad, R_tilt, t_s, pose_at)
        return img if cov is None else self._blur(img, cov, 0.0)

    def render(
        self,
        x_m: float,
        y_m: float,
        theta_rad: float,
        rng: np.random.Generator | None = None,
        *,
        roll_rad: float = 0.0,
        pitch_rad: float = 0.0,
        t_s: float = 0.0,
        pose_at: PoseAt | None = None,
    ) -> np.ndarray:
        """Image (height_px, width_px) uint8 from the TRUE robot pose (x, y [m], theta [rad]).

        ``roll_rad``, ``pitch_rad``: true chassis tilt (graphnav.sim.render.tilt); default level.
        ``t_s``, ``pose_at``: see :meth:`render_clean` (the pose arguments are the pose
        at ``t_s``).

        Blur sigma, photometry and pixel noise from [sensors.camera]; noise drawn from
        ``rng`` (no noise when ``rng`` is None). With ``pixel_noise_bank`` (default) the
        noise bank is drawn from the first ``rng`` passed to this camera, and each frame
        uses a window of it at a random offset drawn from ``rng``. Auto-exposure state
        advances by one frame per call.
        """
        R_tilt = self._tilt(roll_rad, pitch_rad)
        fold = self._fold_blur
        img, light, cov = self._render_frame(x_m, y_m, theta_rad, R_tilt, t_s, pose_at, fold)
        if not fold:
            img = self._blur(img, cov, self.params.blur_sigma_px)
        return self._output.apply(img, light, t_s, rng)
