"""[vision] config section: front-end mode, ROIs, tracker and quality thresholds.

Owned by the ``vision`` package; ``graphnav.config`` composes it into the config.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

__all__ = [
    "IdealVisionParams",
    "RevisitParams",
    "VisionParams",
]


@dataclass(frozen=True)
class IdealVisionParams:
    """``mode = "ideal"``: vision samples synthesised from ground truth
    (graphnav.sim.ideal_vision; docs/design/simulator.md "Ideal vision")."""

    # White noise of the size of the real front-end's measured errors (the [vision]
    # sigma_* figures below), chaining about as often as the real ROI chaining
    # (docs/results/vision.md "Noise figures").
    chain_distance_m: float = field(
        default=0.35,
        metadata={
            "gt": 0.0,
            "unit": "m",
            "doc": "ideal vision chains a new anchor after this travel",
        },
    )
    rel_pos_std_over_d: float = field(
        default=0.00025,
        metadata={
            "ge": 0.0,
            "unit": "d*",
            "doc": "std of the white noise on the anchor-relative translation",
        },
    )
    rel_theta_std_rad: float = field(
        default=0.0004,
        metadata={
            "ge": 0.0,
            "unit": "rad",
            "doc": "std of the white noise on the anchor-relative heading",
        },
    )
    omega_std_radps: float = field(
        default=0.0055,
        metadata={"ge": 0.0, "unit": "rad/s", "doc": "std of the white noise on omega_c"},
    )
    v_std_over_d_per_s: float = field(
        default=0.0035,
        metadata={"ge": 0.0, "unit": "1/s", "doc": "std of the white noise on v_c / d*"},
    )


@dataclass(frozen=True)
class RevisitParams:
    """``[vision.revisit]``: loop closures against older anchors (:mod:`vision.revisit`)."""

    enabled: bool = field(
        default=False,
        metadata={"unit": "dimensionless", "doc": "loop closures against older anchors"},
    )
    # Largest offset between the new anchor's chained pose and a stored anchor's, in
    # units of d*, small enough that the old anchor's points are still in the image
    # (docs/results/vision.md "Revisits"). Also the largest disagreement allowed between
    # the measured and the predicted relative pose.
    max_offset_over_d: float = field(
        default=0.15,
        metadata={
            "gt": 0.0,
            "unit": "d*",
            "doc": "largest offset between the new and a stored anchor's chained pose",
        },
    )
    max_heading_deg: float = field(
        default=30.0,
        metadata={
            "gt": 0.0,
            "le": 180.0,
            "unit": "deg",
            "doc": "largest heading difference between the new and a stored anchor",
        },
    )
    # Anchors younger than this are the recent chain itself, not a revisit.
    min_age_s: float = field(
        default=10.0,
        metadata={"ge": 0.0, "unit": "s", "doc": "anchors younger than this are not revisits"},
    )
    # Inliers of the old anchor -> current homography needed (the set's own minimum,
    # [vision] min_features = 12, is for a tracked set; a revisit ties two anchors for
    # good, so it asks for more).
    min_inliers: int = field(
        default=30,
        metadata={
            "ge": 4,
            "unit": "dimensionless",
            "doc": "inliers of the old anchor -> current homography needed",
        },
    )
    # Pyramid levels of the KLT from the warped old anchor (the prediction is off by the
    # chain's drift: 2 levels above the base with an 11 px window reach ~40 px).
    lk_levels: int = field(
        default=3,
        metadata={
            "ge": 0,
            "unit": "dimensionless",
            "doc": "pyramid levels of the KLT from the warped old anchor",
        },
    )
    # Anchors kept (images of 640x480: 0.3 MB each); the oldest is dropped beyond this.
    max_anchors: int = field(
        default=400,
        metadata={
            "ge": 1,
            "unit": "dimensionless",
            "doc": "anchors kept; the oldest is dropped beyond this",
        },
    )


@dataclass(frozen=True)
class VisionParams:
    mode: Literal["real", "ideal"] = field(
        default="real",
        metadata={
            "unit": "dimensionless",
            "doc": '"real": the front-end on rendered images; "ideal": samples from truth',
        },
    )
    # Fig. 4: pixel margins of the inner and outer ROI from the image border.
    inner_roi_margin_px: int = field(
        default=120,
        metadata={
            "ge": 0,
            "unit": "px",
            "doc": "margin of the inner ROI from the image border (Fig. 4)",
        },
    )
    outer_roi_margin_px: int = field(
        default=30,
        metadata={
            "ge": 0,
            "unit": "px",
            "doc": "margin of the outer ROI from the image border (Fig. 4)",
        },
    )
    max_features: int = field(
        default=200,
        metadata={
            "ge": 4,
            "unit": "dimensionless",
            "doc": "most Shi-Tomasi corners kept per detection",
        },
    )
    quality_level: float = field(
        default=0.01,
        metadata={
            "gt": 0.0,
            "lt": 1.0,
            "unit": "dimensionless",
            "doc": "Shi-Tomasi quality level relative to the best corner",
        },
    )
    min_distance_px: float = field(
        default=8.0,
        metadata={"gt": 0.0, "unit": "px", "doc": "smallest distance between detected features"},
    )
    lk_window_px: int = field(
        default=15, metadata={"ge": 5, "unit": "px", "doc": "KLT window size"}
    )
    lk_max_level: int = field(
        default=2,
        metadata={"ge": 0, "unit": "dimensionless", "doc": "KLT pyramid levels above the base"},
    )
    fb_max_error_px: float = field(
        default=1.0,
        metadata={
            "gt": 0.0,
            "unit": "px",
            "doc": "largest forward-backward KLT error of a kept point",
        },
    )
    min_features: int = field(
        default=12,
        metadata={
            "ge": 4,
            "unit": "dimensionless",
            "doc": "fewest tracked features for a valid homography",
        },
    )
    min_inlier_ratio: float = field(
        default=0.5,
        metadata={
            "ge": 0.0,
            "le": 1.0,
            "unit": "dimensionless",
            "doc": "smallest RANSAC inlier fraction for a valid homography",
        },
    )
    ransac_threshold_px: float = field(
        default=2.0, metadata={"gt": 0.0, "unit": "px", "doc": "RANSAC reprojection threshold"}
    )
    max_reproj_error_px: float = field(
        default=2.5,
        metadata={
            "gt": 0.0,
            "unit": "px",
            "doc": "largest RMS reprojection error of a valid homography",
        },
    )
    continuous_method: Literal["known_normal", "general", "planar"] = field(
        default="known_normal",
        metadata={
            "unit": "dimensionless",
            "doc": "continuous homography: known normal n* = e3 (the paper), general, or planar",
        },
    )
    # Front-end details (vision/frontend.py, vision/tracker.py).
    discrete_method: Literal["known_normal", "general"] = field(
        default="known_normal",
        metadata={
            "unit": "dimensionless",
            "doc": "discrete homography decomposition: known normal n* = e3 (the paper) or general",
        },
    )
    # cv2.RANSAC: deterministic (fixed internal seed), and the cheapest here.
    homography_method: Literal["usac_default", "ransac", "usac_magsac"] = field(
        default="ransac", metadata={"unit": "dimensionless", "doc": "OpenCV homography estimator"}
    )
    # Absolute Shi-Tomasi min-eigenvalue floor (OpenCV's normalised cornerMinEigenVal units):
    # a blank ceiling with 1.5 grey levels of noise gives ~1e-4, textured ~0.03-0.1.
    min_corner_quality: float = field(
        default=0.002,
        metadata={
            "ge": 0.0,
            "unit": "dimensionless",
            "doc": "absolute floor of the Shi-Tomasi min eigenvalue (OpenCV's normalised units)",
        },
    )
    # Chain (as on an ROI exit) when fewer tracked features than this remain.
    refresh_min_features: int = field(
        default=40,
        metadata={
            "ge": 4,
            "unit": "dimensionless",
            "doc": "chain a new anchor when fewer tracked features remain",
        },
    )
    # Track each point from its anchor appearance, warped by the predicted homography
    # (removes frame-to-frame KLT drift; docs/design/vision.md "Tracking against the
    # anchor"), with a KLT window of refine_window_px; a point is dropped when the mean
    # absolute grey difference of its window (warped anchor vs current) exceeds
    # anchor_track_max_residual_grey (docs/results/vision.md "Tracking against the anchor").
    anchor_refine: bool = field(
        default=True,
        metadata={
            "unit": "dimensionless",
            "doc": "track each point from its anchor appearance warped by the predicted homography",
        },
    )
    refine_window_px: int = field(
        default=11, metadata={"ge": 5, "unit": "px", "doc": "KLT window of the anchor refinement"}
    )
    anchor_track_max_residual_grey: float = field(
        default=20.0,
        metadata={
            "gt": 0.0,
            "unit": "grey level",
            "doc": "drop a point whose window's mean absolute grey difference exceeds this",
        },
    )
    # Smallest/largest singular value of the centred points below this: collinear.
    min_spread_ratio: float = field(
        default=0.05,
        metadata={
            "ge": 0.0,
            "lt": 1.0,
            "unit": "dimensionless",
            "doc": "points whose smallest/largest singular value is below this are collinear",
        },
    )
    ideal: IdealVisionParams = field(default_factory=IdealVisionParams)
    revisit: RevisitParams = field(default_factory=RevisitParams)
    # Noise figures (std) the estimators use for vision rows, shared by both back-ends:
    # the measured sample stds of the front-end's errors, rounded up, as the paper did
    # (docs/design/vision.md "Noise figures"; docs/results/vision.md "Noise figures").
    sigma_theta_d_rad: float = field(
        default=0.0004,
        metadata={
            "gt": 0.0,
            "unit": "rad",
            "doc": "std of the anchor-relative heading theta_d told to the estimators",
        },
    )
    sigma_xy_d_over_d: float = field(
        default=0.00025,
        metadata={
            "gt": 0.0,
            "unit": "d*",
            "doc": "std of the anchor-relative translation x_d, y_d told to the estimators",
        },
    )
    sigma_omega_c_radps: float = field(
        default=0.0055,
        metadata={
            "gt": 0.0,
            "unit": "rad/s",
            "doc": "std of the vision yaw rate omega_c told to the estimators",
        },
    )
    sigma_v_c_over_d_per_s: float = field(
        default=0.0035,
        metadata={
            "gt": 0.0,
            "unit": "1/s",
            "doc": "std of the vision speed v_c / d* told to the estimators",
        },
    )
    # Processing time (graphnav.runtime.delivery): each vision sample is delivered at its
    # stamp + processing_latency_s, plus, with processing_latency_measured, the
    # front-end's measured wall time for that frame (real vision only; machine-dependent,
    # so runs are then not reproducible: off by default). 0 = delivered at its stamp.
    # Figure and source: graphnav/configs/lab_realistic.toml.
    processing_latency_s: float = field(
        default=0.0,
        metadata={
            "ge": 0.0,
            "le": 1.0,
            "unit": "s",
            "doc": "each vision sample is delivered this long after its stamp",
        },
    )
    processing_latency_measured: bool = field(
        default=False,
        metadata={
            "unit": "dimensionless",
            "doc": "add the front-end's measured wall time to the delivery (not reproducible)",
        },
    )

    def __post_init__(self) -> None:
        if self.outer_roi_margin_px >= self.inner_roi_margin_px:
            raise ValueError("outer_roi_margin_px: must be smaller than inner_roi_margin_px")
        if self.refresh_min_features < self.min_features:
            raise ValueError("refresh_min_features: must be >= min_features")
        if self.max_features < self.refresh_min_features:
            raise ValueError("max_features: must be >= refresh_min_features")
