"""Vision front-end: CameraFrame -> VisionSample (Section IV-A, Fig. 4, (3)-(5), (17)).

Per frame (docs/design/vision.md "Pipeline per frame"):
1. Track the current feature set: with [vision] anchor_refine (default) against the
   anchor image warped by the predicted anchor -> current homography
   (:func:`vision.tracker.track_against_anchor`), else frame to frame with a
   forward-backward check (:func:`vision.tracker.track_forward_backward`).
2. Velocity: continuous homography (5) of the consecutive-frame flow in undistorted
   normalised coordinates ([vision] continuous_method); the mean over [t_{k-1}, t_k].
3. Pose: robust homography anchor -> current, decomposed with n* = +e3 (camera frame),
   converted to the robot frame and chained (17); homography outliers leave the set.
4. ROI chaining (Fig. 4): a point outside the outer ROI, or fewer than
   ``refresh_min_features``, starts a new set detected in the inner ROI.

Samples follow docs/design/vision.md "Vision sample semantics". After a feature loss the
next anchor's world pose is the last valid chained pose, or the one that
``anchor_pose_callback(t_s)`` returns; its first sample carries the reason
:data:`REACQUIRED`.

The front-end is given the CALIBRATED camera (K, ``dist_coeffs``) and mount
(``mount_yaw_rad``, ``lever_arm_m``; d* for the lever arm from ``d_star_callback``),
docs/design/vision.md "Chaining and the camera mount", "Lens distortion"; the defaults
are the paper's ideal camera. Bad input never raises: a bad frame gives an invalid
sample with a reason, the state unchanged.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import cv2
import numpy as np

from graphnav.core.measurements import CameraFrame, VisionSample
from vision import lapack
from vision.chain import (
    R_ROBOT_CAMERA,
    Pose2,
    chain_pose,
    lever_arm_pose_correction,
    lever_arm_velocity_correction,
    relative_robot_pose,
    robot_camera_rotation,
    robot_velocity_from_camera,
)
from vision.continuous import (
    decompose_continuous,
    estimate_continuous_homography,
    estimate_velocity_known_normal,
    estimate_velocity_planar,
)
from vision.homography import (
    collinearity_ratio,
    decompose_discrete,
    decompose_known_normal,
    fit_homography,
    pixels_to_normalised,
)
from vision.params import VisionParams
from vision.revisit import AnchorStore, StoredAnchor, predicted_pixel_homography, relative_pose
from vision.tracker import (
    Rect,
    detect_corners,
    roi_rects,
    track_against_anchor,
    track_forward_backward,
)
from vision.undistort import Lens

__all__ = [
    "N_CEILING_CAM",
    "REACQUIRED",
    "FrontendDebug",
    "Frontend",
]

N_CEILING_CAM = np.array([0.0, 0.0, 1.0])  # ceiling normal, camera frame (conventions.md)
_HOMOGRAPHY_METHODS = {
    "usac_default": cv2.USAC_DEFAULT,
    "ransac": cv2.RANSAC,
    "usac_magsac": cv2.USAC_MAGSAC,
}
_NAN = float("nan")
# Reason on the (valid) first sample of an anchor opened after a feature loss; the same
# wording family as the ideal mode's "reacquired after textureless patch".
REACQUIRED = "reacquired after feature loss (world pose = last valid chained pose)"


@dataclass
class FrontendDebug:
    """What the last processed frame looked like (for graphnav.recording.recorder to draw).

    ``points_px``: feature-set id -> (N, 2) tracked pixel points in this frame (on a
    chain frame both the old and the new set). ROIs are (x0, y0, x1, y1) pixels.
    """

    t_s: float = _NAN
    points_px: dict[int, np.ndarray] = field(default_factory=dict)
    inner_roi_px: Rect = (0, 0, 0, 0)
    outer_roi_px: Rect = (0, 0, 0, 0)
    chain_event: bool = False
    new_anchor_after_gap: bool = False
    revisit_anchor_id: int = -1  # the older anchor this chain event matched (revisit)
    reason: str = ""


@dataclass
class _Quality:
    valid: bool = False
    reason: str = ""
    geometry: str | None = None  # _pose: its points' geometry verdict ("" = fine)


class Frontend:
    """Stateful vision front-end; see the module docstring.

    Args:
        params: [vision] section.
        K: (3, 3) pinhole camera matrix [px].
        image_size: (W, H) of the frames [px].
        anchor_pose_callback: optional re-seed of anchors that start after a gap.
        R_robot_camera: camera -> robot rotation at zero mount yaw (default: that of
            docs/design/conventions.md "Frames").
        dist_coeffs: (5,) calibrated OpenCV (k1, k2, p1, p2, k3); None / zeros = none.
        mount_yaw_rad: calibrated yaw of the camera about its optical axis (robot z).
        lever_arm_m: calibrated camera centre (x, y) in the robot frame [m].
        d_star_callback: t_s -> d* [m] for the lever-arm correction (required when the
            lever arm is not zero).
    """

    def __init__(
        self,
        params: VisionParams,
        K: np.ndarray,
        image_size: tuple[int, int] = (640, 480),
        anchor_pose_callback: Callable[[float], Pose2 | None] | None = None,
        R_robot_camera: np.ndarray = R_ROBOT_CAMERA,
        *,
        dist_coeffs: np.ndarray | None = None,
        mount_yaw_rad: float = 0.0,
        lever_arm_m: tuple[float, float] = (0.0, 0.0),
        d_star_callback: Callable[[float], float] | None = None,
    ) -> None:
        K = np.asarray(K, dtype=float)
        if K.shape != (3, 3) or not np.all(np.isfinite(K)) or K[0, 0] <= 0 or K[1, 1] <= 0:
            raise ValueError(f"K: expected a finite 3x3 camera matrix, got {K!r}")
        self.params = params
        self.K = K
        self.width_px, self.height_px = int(image_size[0]), int(image_size[1])
        self.inner_roi_px, self.outer_roi_px = roi_rects(self.width_px, self.height_px, params)
        self.anchor_pose_callback = anchor_pose_callback
        self.R_robot_camera = np.asarray(R_robot_camera, dtype=float)
        if mount_yaw_rad != 0.0:
            self.R_robot_camera = robot_camera_rotation(mount_yaw_rad) @ (
                R_ROBOT_CAMERA.T @ self.R_robot_camera
            )
        dist = np.zeros(5) if dist_coeffs is None else np.asarray(dist_coeffs, float).reshape(5)
        self.lens = Lens(K, dist, image_size) if np.any(dist != 0.0) else None
        self.lever_arm_m = (float(lever_arm_m[0]), float(lever_arm_m[1]))
        if self.lever_arm_m != (0.0, 0.0) and d_star_callback is None:
            raise ValueError("d_star_callback: required for a non-zero lever_arm_m")
        self.d_star_callback = d_star_callback
        self.debug = FrontendDebug(inner_roi_px=self.inner_roi_px, outer_roi_px=self.outer_roi_px)
        # State.
        self._prev_img: np.ndarray | None = None
        self._anchor_img: np.ndarray | None = None
        self._prev_t_s = -math.inf
        self._anchor_px = np.zeros((0, 2), np.float32)  # set's points in the anchor frame
        self._cur_px = np.zeros((0, 2), np.float32)  # same points in the previous frame
        # The anchor points undistorted (float32 pixels, = the raw ones without a lens),
        # and both sets normalised ((N, 3), x3 = 1: undistorted, K^-1), kept in step
        # with the raw arrays: undistortion and K^-1 act on each point alone, so
        # selecting rows of these equals recomputing them for the selected points, bit
        # for bit (one cv2.undistortPoints call per frame, for the newly tracked points).
        self._anchor_und = self._anchor_px
        self._anchor_n = self._cur_n = np.zeros((0, 3))
        self._anchor_id = -1
        self._anchor_t_s = _NAN
        self._anchor_world: Pose2 = (0.0, 0.0, 0.0)
        self._last_world: Pose2 = (0.0, 0.0, 0.0)  # last valid chained pose
        # Motion prior of the anchor tracking (anchor_refine): the pixel homography
        # anchor -> previous frame (None when that frame had no valid fit), the last
        # valid one, and the last frame-to-frame homography (None when unknown).
        self._G_prev_px: np.ndarray | None = None
        self._G_last_px: np.ndarray = np.eye(3)
        self._delta_px: np.ndarray | None = None
        # Revisits (vision.revisit): every anchor kept, and how many chain events found one.
        self._store = AnchorStore(params.revisit) if params.revisit.enabled else None
        self.revisit_counts = {"candidates": 0, "matched": 0}

    # -- public ------------------------------------------------------------------------

    def process(self, frame: CameraFrame) -> VisionSample:
        """One camera frame -> one VisionSample. Never raises on bad frames."""
        t_s = _frame_time(frame)
        self.debug = FrontendDebug(
            t_s=t_s, inner_roi_px=self.inner_roi_px, outer_roi_px=self.outer_roi_px
        )
        problem = self._check_frame(frame, t_s)
        if problem:
            return self._invalid(t_s, f"invalid frame: {problem}")
        try:
            return self._process(frame.image, t_s)
        except Exception as exc:  # noqa: BLE001 - boundary: a bad frame must not stop the run
            return self._invalid(t_s, f"internal error: {type(exc).__name__}: {exc}")

    # -- internals ---------------------------------------------------------------------

    def _check_frame(self, frame: object, t_s: float) -> str:
        if not isinstance(frame, CameraFrame):
            return f"expected CameraFrame, got {type(frame).__name__}"
        if not math.isfinite(t_s):
            return f"non-finite time {t_s!r}"
        if t_s <= self._prev_t_s:
            return f"time {t_s:.6f} s not after previous frame {self._prev_t_s:.6f} s"
        img = frame.image
        if not isinstance(img, np.ndarray):
            return f"image is {type(img).__name__}, not a numpy array"
        if img.shape != (self.height_px, self.width_px):
            return f"image shape {img.shape}, expected ({self.height_px}, {self.width_px})"
        if img.dtype != np.uint8:
            return f"image dtype {img.dtype}, expected uint8"
        return ""

    def _invalid(self, t_s: float, reason: str, n: int = 0) -> VisionSample:
        self.debug.reason = reason
        return VisionSample.invalid(t_s, self._anchor_id, self._anchor_t_s, reason, n)

    def _geometry_problem(self, pts_px: np.ndarray, n_min: int) -> str:
        n = pts_px.shape[0]
        if n < n_min:
            return f"too few features ({n} < {n_min})"
        ratio = collinearity_ratio(pts_px)
        if ratio < self.params.min_spread_ratio:
            return f"degenerate geometry (collinear features, spread ratio {ratio:.3g})"
        return ""

    def _undistort(self, pts_px: np.ndarray, memo: bool = True) -> np.ndarray:
        """Raw tracked pixels -> undistorted pixels (identity without distortion)."""
        return pts_px if self.lens is None else self.lens.undistort_px(pts_px, memo)

    def _lever_arm_over_d(self, t_s: float) -> tuple[float, float]:
        d_star_m = float(self.d_star_callback(t_s))
        if not (math.isfinite(d_star_m) and d_star_m > 0.0):
            raise ValueError(f"d_star_callback({t_s:.6f}) = {d_star_m!r}: not a positive depth")
        return self.lever_arm_m[0] / d_star_m, self.lever_arm_m[1] / d_star_m

    def _velocity(
        self,
        prev_px: np.ndarray | None,
        cur_px: np.ndarray,
        dt_s: float,
        t_s: float,
        *,
        normalised: tuple[np.ndarray, np.ndarray] | None = None,
        geometry: str | None = None,
    ) -> tuple[_Quality, tuple[float, float, float]]:
        """Robot (omega, v/d*, vy/d*) from consecutive-frame flow at midpoints.

        ``normalised``: the undistorted normalised points (x0, x1), (N, 3), of the rows of
        ``prev_px`` / ``cur_px`` when the caller has them (``prev_px`` may then be None);
        ``geometry``: the geometry verdict already made on these very ``cur_px``."""
        nan3 = (_NAN, _NAN, _NAN)
        if geometry is None:
            problem = self._geometry_problem(cur_px, self.params.min_features)
        else:
            problem = geometry
        if problem:
            return _Quality(False, problem), nan3
        if not dt_s > 0.0:
            return _Quality(False, f"non-positive frame interval {dt_s!r}"), nan3
        if normalised is None:
            x0 = pixels_to_normalised(self._undistort(prev_px), self.K)
            x1 = pixels_to_normalised(self._undistort(cur_px), self.K)
        else:
            x0, x1 = normalised
        x_mid = 0.5 * (x0 + x1)
        u = (x1 - x0) / dt_s
        if self.params.continuous_method == "general":
            Hc = estimate_continuous_homography(x_mid, u)
            omega_c, vt_c = decompose_continuous(Hc, N_CEILING_CAM)
        elif self.params.continuous_method == "planar":
            omega_c, vt_c = estimate_velocity_planar(x_mid, u, N_CEILING_CAM)
        else:
            omega_c, vt_c = estimate_velocity_known_normal(x_mid, u, N_CEILING_CAM)
        vel = robot_velocity_from_camera(omega_c, vt_c, self.R_robot_camera)
        if self.lever_arm_m != (0.0, 0.0):
            vel = lever_arm_velocity_correction(vel, self._lever_arm_over_d(t_s))
        return _Quality(True), vel

    def _pose(
        self,
        anchor_px: np.ndarray,
        cur_px: np.ndarray,
        t_s: float,
        und: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
    ) -> tuple[_Quality, Pose2, np.ndarray, float, float, np.ndarray | None]:
        """Anchor-relative robot pose from the robust homography; inlier mask, ratio, RMS,
        and the pixel homography anchor -> current (None unless the pose is valid).

        ``und``: the undistorted anchor and current pixels and the normalised anchor
        points of the same rows, when the caller has them (else computed here)."""
        p = self.params
        nan3 = (_NAN, _NAN, _NAN)
        all_in = np.ones(cur_px.shape[0], bool)
        problem = self._geometry_problem(cur_px, p.min_features)
        if problem:
            return _Quality(False, problem, problem), nan3, all_in, _NAN, _NAN, None
        method = _HOMOGRAPHY_METHODS[p.homography_method]
        if und is None:
            anchor_und, cur_und = self._undistort(anchor_px), self._undistort(cur_px)
            anchor_n = None
        else:
            anchor_und, cur_und, anchor_n = und
        # robust homography of the UNDISTORTED points (pixel units)
        fit = fit_homography(anchor_und, cur_und, self.K, p.ransac_threshold_px, method)
        q = _Quality(True, geometry="")
        if fit.inlier_ratio < p.min_inlier_ratio:
            q = _Quality(
                False,
                f"low inlier ratio ({fit.inlier_ratio:.2f} < {p.min_inlier_ratio})",
                geometry="",
            )
        elif fit.reproj_rms_px > p.max_reproj_error_px:
            q = _Quality(
                False,
                f"large reprojection error ({fit.reproj_rms_px:.2f} > {p.max_reproj_error_px} px)",
                geometry="",
            )
        if not q.valid:
            return q, nan3, fit.inlier_mask, fit.inlier_ratio, fit.reproj_rms_px, None
        if p.discrete_method == "general":
            # the inliers' normalised anchor points (per point: selecting rows equals
            # normalising the inliers alone)
            if anchor_n is None:
                anchor_n = pixels_to_normalised(anchor_und, self.K)
            x_anchor = anchor_n[fit.inlier_mask]
            R, t_over_d = decompose_discrete(fit.H, N_CEILING_CAM, x_anchor)
        else:
            R, t_over_d = decompose_known_normal(fit.H, N_CEILING_CAM)
        rel = relative_robot_pose(R, t_over_d, self.R_robot_camera)
        if self.lever_arm_m != (0.0, 0.0):
            rel = lever_arm_pose_correction(rel, self._lever_arm_over_d(t_s))
        return q, rel, fit.inlier_mask, fit.inlier_ratio, fit.reproj_rms_px, fit.G_px

    def _predicted_homography(self) -> tuple[np.ndarray, int]:
        """Anchor -> current pixel homography predicted at constant frame-to-frame motion
        (G_k = D G_{k-1}, D = G_{k-1} G_{k-2}^-1), and the KLT pyramid levels to use:
        0 with a prediction, ``lk_max_level`` without one (first frames of a set after
        a gap, or after a frame without a valid fit: then the last valid G is used)."""
        if self._G_prev_px is None:
            return self._G_last_px, self.params.lk_max_level
        if self._delta_px is None:
            return self._G_prev_px, self.params.lk_max_level
        return self._delta_px @ self._G_prev_px, 0

    def _update_motion_prior(self, G_px: np.ndarray | None) -> None:
        if G_px is None:
            self._G_prev_px, self._delta_px = None, None
            return
        if self._G_prev_px is not None:
            self._delta_px = G_px @ lapack.inv(self._G_prev_px)
        else:
            self._delta_px = None
        self._G_prev_px = self._G_last_px = G_px

    def _start_anchor(
        self, image: np.ndarray, pts_px: np.ndarray, t_s: float, world: Pose2, after_gap: bool
    ) -> None:
        if after_gap and self.anchor_pose_callback is not None:
            seeded = self.anchor_pose_callback(t_s)
            if seeded is not None:
                world = (float(seeded[0]), float(seeded[1]), float(seeded[2]))
        self._anchor_id += 1
        self._anchor_t_s = t_s
        self._anchor_img = image
        self._anchor_px = pts_px.copy()
        self._cur_px = pts_px.copy()
        self._anchor_und = self._undistort(pts_px)
        self._anchor_n = self._cur_n = pixels_to_normalised(self._anchor_und, self.K)
        self._anchor_world = world
        self._last_world = world
        # The new anchor is this frame (G = I); the frame-to-frame motion carries over,
        # unless the set starts after a gap.
        self._G_prev_px = self._G_last_px = np.eye(3)
        if after_gap:
            self._delta_px = None
        self.debug.chain_event = True
        self.debug.new_anchor_after_gap = after_gap
        self.debug.points_px[self._anchor_id] = pts_px.copy()

    def _process(self, image: np.ndarray, t_s: float) -> VisionSample:
        p = self.params
        have_set = self._prev_img is not None and self._cur_px.shape[0] > 0
        vel_q, vel = _Quality(False, "no previous frame"), (_NAN, _NAN, _NAN)
        pose_q, rel = _Quality(False, "no feature set (texture-less view?)"), (_NAN, _NAN, _NAN)
        world: Pose2 = (_NAN, _NAN, _NAN)
        ratio, rms, n = _NAN, _NAN, 0

        if have_set:
            if p.anchor_refine:  # anchor appearance, predicted warp (tracker docstring)
                G_pred, levels = self._predicted_homography()
                warp = {}
                if self.lens is not None:
                    # G acts on undistorted pixels: the raw-pixel warp goes through the lens
                    # (only the box the KLT reads is warped; the same pixels)
                    lens, anchor_img = self.lens, self._anchor_img
                    warp = {
                        "warp_box": lambda box: lens.warp_anchor(anchor_img, G_pred, box),
                        "pred_px": lens.predict_px(
                            self._anchor_px, G_pred, anchor_und_px=self._anchor_und
                        ),
                    }
                new_px, keep, _ = track_against_anchor(
                    self._anchor_img, image, self._anchor_px, G_pred, p, max_level=levels,
                    **warp,
                )  # fmt: skip
            else:  # frame to frame, forward-backward check
                new_px, keep, _ = track_forward_backward(self._prev_img, image, self._cur_px, p)
            # (rows selected only when some are dropped: the arrays are never modified in
            # place, so a kept-all selection can share them)
            cur_px, anchor_px = new_px, self._anchor_px
            anchor_und, prev_n, anchor_n = self._anchor_und, self._cur_n, self._anchor_n
            if not keep.all():
                cur_px, anchor_px = cur_px[keep], anchor_px[keep]
                anchor_und, prev_n, anchor_n = anchor_und[keep], prev_n[keep], anchor_n[keep]
            # undistorted / normalised rows in step with the raw ones (see __init__)
            cur_und = self._undistort(cur_px, memo=False)  # (fresh tracks: never seen again)
            cur_n = pixels_to_normalised(cur_und, self.K)
            pose_q, rel, inl, ratio, rms, G_px = self._pose(
                anchor_px, cur_px, t_s, und=(anchor_und, cur_und, anchor_n)
            )
            self._update_motion_prior(G_px)
            same_rows = True  # velocity on the rows _pose checked (same geometry verdict)
            if pose_q.valid:  # drop drifting points: outliers of the anchor homography
                if not inl.all():
                    same_rows = False
                    cur_px, anchor_px = cur_px[inl], anchor_px[inl]
                    anchor_und = anchor_und[inl]
                    cur_n, prev_n, anchor_n = cur_n[inl], prev_n[inl], anchor_n[inl]
                world = chain_pose(self._anchor_world, rel)  # (17a), (17b)
                self._last_world = world
            vel_q, vel = self._velocity(
                None, cur_px, t_s - self._prev_t_s, t_s, normalised=(prev_n, cur_n),
                geometry=pose_q.geometry if same_rows else None,
            )  # fmt: skip
            self._anchor_px, self._cur_px = anchor_px, cur_px
            self._anchor_und = anchor_und
            self._anchor_n, self._cur_n = anchor_n, cur_n
            n = cur_px.shape[0]
            self.debug.points_px[self._anchor_id] = cur_px.copy()
            if n < p.min_features:  # set lost: retry detection every frame from now on
                self._anchor_px = self._cur_px = np.zeros((0, 2), np.float32)
                self._anchor_und = self._anchor_px
                self._anchor_n = self._cur_n = np.zeros((0, 3))

        has_set_now = self._cur_px.shape[0] > 0
        roi_exit = has_set_now and not _all_inside(self._cur_px, self.outer_roi_px)
        refresh = has_set_now and self._cur_px.shape[0] < p.refresh_min_features
        if not has_set_now or roi_exit or refresh:
            new_pts = detect_corners(image, self.inner_roi_px, p)
            needed = p.refresh_min_features if (refresh and not roi_exit) else p.min_features
            geometry = self._geometry_problem(new_pts, needed)
            if not geometry:
                first = self._anchor_id < 0
                if pose_q.valid:
                    self._start_anchor(image, new_pts, t_s, world, after_gap=False)
                else:
                    base = (0.0, 0.0, 0.0) if first else self._last_world
                    self._start_anchor(image, new_pts, t_s, base, after_gap=not first)
                    world = self._anchor_world
                    pose_q, ratio, rms = _Quality(True), 1.0, 0.0
                rel = (0.0, 0.0, 0.0)
                world = self._anchor_world
                n = new_pts.shape[0]
            elif not has_set_now:
                pose_q = _Quality(False, f"no feature set: detection found {geometry}")

        revisit: tuple[StoredAnchor, Pose2] | None = None
        if self._store is not None and self.debug.chain_event and pose_q.valid:
            revisit = self._revisit(image, t_s)
        self._prev_img, self._prev_t_s = image, t_s
        reasons = []
        if pose_q.valid and self.debug.new_anchor_after_gap:
            reasons.append(REACQUIRED)
        if not pose_q.valid:
            reasons.append(f"pose: {pose_q.reason}")
        if not vel_q.valid:
            reasons.append(f"velocity: {vel_q.reason}")
        reason = "; ".join(reasons)
        self.debug.reason = reason
        return VisionSample(
            t_s=t_s,
            anchor_id=self._anchor_id,
            anchor_t_s=self._anchor_t_s,
            chain_event=self.debug.chain_event,
            rel_x_over_d=rel[0] if pose_q.valid else _NAN,
            rel_y_over_d=rel[1] if pose_q.valid else _NAN,
            rel_theta_rad=rel[2] if pose_q.valid else _NAN,
            world_x_over_d=world[0] if pose_q.valid else _NAN,
            world_y_over_d=world[1] if pose_q.valid else _NAN,
            world_theta_rad=world[2] if pose_q.valid else _NAN,
            omega_radps=vel[0],
            v_over_d_per_s=vel[1],
            vy_over_d_per_s=vel[2],
            pose_valid=pose_q.valid,
            velocity_valid=vel_q.valid,
            reason=reason,
            n_features=n,
            inlier_ratio=ratio,
            reproj_error_px=rms,
            **_revisit_fields(revisit),
        )

    def _revisit(self, image: np.ndarray, t_s: float) -> tuple[StoredAnchor, Pose2] | None:
        """Revisit at a chain event: match the new anchor frame against the nearest stored
        anchor (not after a feature loss: the chained pose is then a re-seed), then
        store the new anchor. Returns (old anchor, pose of this frame in its frame)."""
        found = None
        if not self.debug.new_anchor_after_gap:
            cand = self._store.candidate(self._anchor_world, t_s)
            if cand is not None:
                self.revisit_counts["candidates"] += 1
                found = self._match_revisit(cand, image, t_s)
                if found is not None:
                    self.revisit_counts["matched"] += 1
                    self.debug.revisit_anchor_id = cand.anchor_id
        self._store.add(
            StoredAnchor(self._anchor_id, t_s, image, self._anchor_px.copy(), self._anchor_world)
        )
        return found

    def _match_revisit(
        self, cand: StoredAnchor, image: np.ndarray, t_s: float
    ) -> tuple[StoredAnchor, Pose2] | None:
        """Track the stored anchor's points into ``image`` from its appearance warped by
        the homography predicted from the two chained poses, fit and decompose as the
        set's own anchor (:meth:`_pose`); None unless ``min_inliers`` agree and the
        result is within ``max_offset_over_d`` / ``max_heading_deg`` of the prediction."""
        rp = self.params.revisit
        rel_pred = relative_pose(cand.world, self._anchor_world)
        G_pred = predicted_pixel_homography(rel_pred, self.K, self.R_robot_camera)
        warp = {}
        if self.lens is not None:  # G acts on undistorted pixels (as in _process)
            lens = self.lens
            warp = {
                "warp_box": lambda box: lens.warp_anchor(cand.image, G_pred, box),
                "pred_px": lens.predict_px(cand.pts_px, G_pred),
            }
        new_px, keep, _ = track_against_anchor(
            cand.image, image, cand.pts_px, G_pred, self.params, max_level=rp.lk_levels, **warp
        )
        if int(keep.sum()) < rp.min_inliers:
            return None
        q, rel, inl, _, _, _ = self._pose(cand.pts_px[keep], new_px[keep], t_s)
        if not q.valid or int(inl.sum()) < rp.min_inliers:
            return None
        off = math.hypot(rel[0] - rel_pred[0], rel[1] - rel_pred[1])
        dth = abs((rel[2] - rel_pred[2] + math.pi) % (2.0 * math.pi) - math.pi)
        if off > rp.max_offset_over_d or dth > math.radians(rp.max_heading_deg):
            return None
        return cand, rel


def _revisit_fields(revisit: tuple[StoredAnchor, Pose2] | None) -> dict:
    if revisit is None:
        return {}
    old, rel = revisit
    return {
        "revisit_anchor_id": old.anchor_id,
        "revisit_anchor_t_s": old.t_s,
        "revisit_rel_x_over_d": rel[0],
        "revisit_rel_y_over_d": rel[1],
        "revisit_rel_theta_rad": rel[2],
    }


def _all_inside(pts_px: np.ndarray, rect: Rect) -> bool:
    """Whether every (N, 2) point, N >= 1, lies inside ``rect`` (= inside(...).all(), by
    the extremes: a NaN fails both)."""
    x0, y0, x1, y1 = rect
    (lx, ly), (hx, hy) = pts_px.min(axis=0).tolist(), pts_px.max(axis=0).tolist()
    return lx >= x0 and ly >= y0 and hx < x1 and hy < y1


def _frame_time(frame: object) -> float:
    try:
        return float(frame.t_s)  # type: ignore[attr-defined]
    except (AttributeError, TypeError, ValueError):
        return _NAN
