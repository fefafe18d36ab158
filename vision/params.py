"""[vision] config section: front-end mode, ROIs, tracker and quality thresholds.

Owned by the ``vision`` package; ``graphnav.config`` composes it into the config.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal


@dataclass(frozen=True)
class IdealVisionParams:
    """``mode = "ideal"``: vision samples synthesised from ground truth (issue 4)."""

    # White noise of the same size as the real front-end's measured errors (the
    # [vision] sigma_* figures below; experiments/calibrate_noise.py), chaining about
    # as often as the real ROI chaining (2.9 events per metre measured: every 0.35 m).
    chain_distance_m: float = field(default=0.35, metadata={"gt": 0.0})
    rel_pos_std_over_d: float = field(default=0.00025, metadata={"ge": 0.0})
    rel_theta_std_rad: float = field(default=0.0004, metadata={"ge": 0.0})
    omega_std_radps: float = field(default=0.0055, metadata={"ge": 0.0})
    v_std_over_d_per_s: float = field(default=0.0035, metadata={"ge": 0.0})


@dataclass(frozen=True)
class RevisitParams:
    """``[vision.revisit]``: loop closures against older anchors (:mod:`vision.revisit`)."""

    enabled: bool = False
    # Largest offset between the new anchor's chained pose and a stored anchor's, in
    # units of d* (0.15 d* = 0.33 m at d* = 2.22 m): with f = 500 px that is 75 px, so
    # the old anchor's points (detected in the inner ROI, 120 px from the border) are
    # still inside the image. Also the largest disagreement allowed between the
    # measured and the predicted relative pose.
    max_offset_over_d: float = field(default=0.15, metadata={"gt": 0.0})
    max_heading_deg: float = field(default=30.0, metadata={"gt": 0.0, "le": 180.0})
    # Anchors younger than this are the recent chain itself, not a revisit.
    min_age_s: float = field(default=10.0, metadata={"ge": 0.0})
    # Inliers of the old anchor -> current homography needed (the set's own minimum,
    # [vision] min_features = 12, is for a tracked set; a revisit ties two anchors for
    # good, so it asks for more).
    min_inliers: int = field(default=30, metadata={"ge": 4})
    # Pyramid levels of the KLT from the warped old anchor (the prediction is off by the
    # chain's drift: 2 levels above the base with an 11 px window reach ~40 px).
    lk_levels: int = field(default=3, metadata={"ge": 0})
    # Anchors kept (images of 640x480: 0.3 MB each); the oldest is dropped beyond this.
    max_anchors: int = field(default=400, metadata={"ge": 1})


@dataclass(frozen=True)
class VisionParams:
    mode: Literal["real", "ideal"] = "real"
    # Fig. 4: pixel margins of the inner and outer ROI from the image border.
    inner_roi_margin_px: int = field(default=120, metadata={"ge": 0})
    outer_roi_margin_px: int = field(default=30, metadata={"ge": 0})
    max_features: int = field(default=200, metadata={"ge": 4})
    quality_level: float = field(default=0.01, metadata={"gt": 0.0, "lt": 1.0})
    min_distance_px: float = field(default=8.0, metadata={"gt": 0.0})
    lk_window_px: int = field(default=15, metadata={"ge": 5})
    lk_max_level: int = field(default=2, metadata={"ge": 0})
    fb_max_error_px: float = field(default=1.0, metadata={"gt": 0.0})
    min_features: int = field(default=12, metadata={"ge": 4})
    min_inlier_ratio: float = field(default=0.5, metadata={"ge": 0.0, "le": 1.0})
    ransac_threshold_px: float = field(default=2.0, metadata={"gt": 0.0})
    max_reproj_error_px: float = field(default=2.5, metadata={"gt": 0.0})
    continuous_method: Literal["known_normal", "general", "planar"] = "known_normal"
    # Front-end details (vision/frontend.py, vision/tracker.py).
    discrete_method: Literal["known_normal", "general"] = "known_normal"
    # cv2.RANSAC is deterministic (fixed internal seed) and ~5x faster than USAC here.
    homography_method: Literal["usac_default", "ransac", "usac_magsac"] = "ransac"
    # Absolute Shi-Tomasi min-eigenvalue floor (OpenCV's normalised cornerMinEigenVal units):
    # a blank ceiling with 1.5 grey levels of noise gives ~1e-4, textured ~0.03-0.1.
    min_corner_quality: float = field(default=0.002, metadata={"ge": 0.0})
    # Chain (as on an ROI exit) when fewer tracked features than this remain.
    refresh_min_features: int = field(default=40, metadata={"ge": 4})
    # Re-track each point from the anchor image (removes frame-to-frame KLT drift); points
    # whose anchor track differs from the chained track by more than this are dropped.
    anchor_refine: bool = True
    anchor_refine_max_px: float = field(default=2.0, metadata={"gt": 0.0})
    refine_window_px: int = field(default=11, metadata={"ge": 5})
    # anchor_refine tracks each point directly from its warped anchor appearance, the
    # warp predicted from the last two fits (vision/tracker.py track_against_anchor);
    # this replaced the frame-to-frame KLT + forward-backward check + first fit that
    # only gave it an initial guess (front-end 4.9 -> 2.0 ms/frame, experiments/
    # bench_vision.py; experiments/vision_accuracy.py unchanged within 2 %). A point is
    # dropped when the mean absolute grey-level difference of its KLT window (warped
    # anchor vs current) exceeds this: measured on the sim's default camera (1.5 grey
    # levels of noise), good tracks give median 2.4, max 6.5 over 300 frames; a black
    # frame gives >= 56. anchor_refine_max_px only applies to refine_against_anchor.
    anchor_track_max_residual_grey: float = field(default=20.0, metadata={"gt": 0.0})
    # Smallest/largest singular value of the centred points below this: collinear.
    min_spread_ratio: float = field(default=0.05, metadata={"ge": 0.0, "lt": 1.0})
    ideal: IdealVisionParams = field(default_factory=IdealVisionParams)
    revisit: RevisitParams = field(default_factory=RevisitParams)
    # Noise figures the estimators use for vision rows (std), shared by both back-ends.
    # Measured, not tuned (the paper: "constants determined by the sample variance of
    # each measurement"): `experiments/calibrate_noise.py` on the default scripted
    # drive (seed 0, rendered images, default camera tilt) gave the sample std of the
    # anchor-relative pose error 2.2e-4 (x/d*), 7.9e-5 (y/d*), 3.0e-4 rad (theta, with
    # a mean of -2.7e-4 rad), and of the velocities 5.1e-3 rad/s and 3.2e-3 1/s. The
    # figures below round those up (theta includes its mean). The pose errors are
    # correlated over ~20-28 frames (tau_int, same script), so their white-equivalent
    # stds are ~5x larger (1.2e-3, 3.5e-4, 1.6e-3); using those instead changed the
    # Table I protocol (seed 0) by under 1 mm (EKF 16.8 -> 16.2 mm, smoother 13.1 ->
    # 13.4 mm RMS L2), so the plain sample stds are kept, as in the paper.
    sigma_theta_d_rad: float = field(default=0.0004, metadata={"gt": 0.0})
    sigma_xy_d_over_d: float = field(default=0.00025, metadata={"gt": 0.0})
    sigma_omega_c_radps: float = field(default=0.0055, metadata={"gt": 0.0})
    sigma_v_c_over_d_per_s: float = field(default=0.0035, metadata={"gt": 0.0})
    # Processing time (issue 12 item 2g; graphnav.runtime.delivery): the pipeline delivers each
    # vision sample to the back-end at its stamp + processing_latency_s, plus, with
    # processing_latency_measured, the front-end's measured wall time for that frame
    # (real vision only; it depends on the machine and its load, so runs are then NOT
    # reproducible: off by default). 0 = delivered at its stamp. Figure and source:
    # graphnav/configs/lab_realistic.toml.
    processing_latency_s: float = field(default=0.0, metadata={"ge": 0.0, "le": 1.0})
    processing_latency_measured: bool = False

    def __post_init__(self) -> None:
        if self.outer_roi_margin_px >= self.inner_roi_margin_px:
            raise ValueError("outer_roi_margin_px: must be smaller than inner_roi_margin_px")
        if self.refresh_min_features < self.min_features:
            raise ValueError("refresh_min_features: must be >= min_features")
        if self.max_features < self.refresh_min_features:
            raise ValueError("max_features: must be >= refresh_min_features")
