"""Shi-Tomasi corners in an ROI and pyramidal KLT with a forward-backward check.

Section IV-A: ceiling features are gradient-based corners, matched frame to frame by
their optical flow with a (pyramidal) Kanade-Lucas tracker. "Tracked feature points
tend to drift ... detected by monitoring the tracking error for each point between
time steps": here that per-point error is the forward-backward distance (Kalal et al.
2010): track prev -> cur, then cur -> prev, and drop points that do not come back
within ``fb_max_error_px``. (The front-end additionally drops points that become
outliers of the anchor homography.)

Rectangles are ``(x0, y0, x1, y1)`` in pixels, half-open: x0 <= x < x1.
"""

from __future__ import annotations

import cv2
import numpy as np

from vision.params import VisionParams

Rect = tuple[int, int, int, int]


def roi_rects(width_px: int, height_px: int, params: VisionParams) -> tuple[Rect, Rect]:
    """Inner and outer ROI rectangles of Fig. 4 from the [vision] pixel margins."""
    mi, mo = params.inner_roi_margin_px, params.outer_roi_margin_px
    inner = (mi, mi, width_px - mi, height_px - mi)
    outer = (mo, mo, width_px - mo, height_px - mo)
    return inner, outer


def inside(pts_px: np.ndarray, rect: Rect) -> np.ndarray:
    """(N,) bool: which (N, 2) points lie inside ``rect``."""
    x0, y0, x1, y1 = rect
    p = np.asarray(pts_px).reshape(-1, 2)
    return (p[:, 0] >= x0) & (p[:, 0] < x1) & (p[:, 1] >= y0) & (p[:, 1] < y1)


def detect_corners(gray: np.ndarray, rect: Rect, params: VisionParams) -> np.ndarray:
    """Shi-Tomasi corners inside ``rect`` (cv2.goodFeaturesToTrackWithQuality).

    Keeps at most ``max_features`` corners with relative quality ``quality_level`` AND
    absolute min-eigenvalue >= ``min_corner_quality`` (so that sensor noise on a
    texture-less ceiling does not yield corners), spaced ``min_distance_px`` apart.

    Returns:
        (N, 2) float32 pixel coordinates (N may be 0).
    """
    x0, y0, x1, y1 = rect
    if x1 <= x0 or y1 <= y0:
        return np.zeros((0, 2), np.float32)
    sub = np.ascontiguousarray(gray[y0:y1, x0:x1])
    corners, quality = cv2.goodFeaturesToTrackWithQuality(
        sub, params.max_features, params.quality_level, params.min_distance_px, None
    )
    if corners is None or len(corners) == 0:
        return np.zeros((0, 2), np.float32)
    keep = np.asarray(quality).ravel() >= params.min_corner_quality
    pts = corners.reshape(-1, 2)[keep].astype(np.float32)
    pts += np.array([x0, y0], np.float32)
    return pts


def build_pyramid(gray: np.ndarray, params: VisionParams) -> list[np.ndarray]:
    """Image pyramid for KLT, built once per frame and reused forward and backward."""
    win = (params.lk_window_px, params.lk_window_px)
    _, pyr = cv2.buildOpticalFlowPyramid(gray, win, params.lk_max_level)
    return list(pyr)


_LK_CRITERIA = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 30, 0.01)


def track_forward_backward(
    prev_pyr: list[np.ndarray],
    cur_pyr: list[np.ndarray],
    pts_px: np.ndarray,
    params: VisionParams,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pyramidal KLT prev -> cur with a forward-backward check.

    Args:
        prev_pyr, cur_pyr: pyramids from :func:`build_pyramid`.
        pts_px: (N, 2) points in the previous frame [px].

    Returns:
        new_pts (N, 2) float32 [px]; keep (N,) bool (both directions converged, the
        point came back within ``fb_max_error_px`` and stays inside the image);
        fb_error_px (N,) forward-backward distance (inf where tracking failed).
    """
    p0 = np.ascontiguousarray(pts_px, dtype=np.float32).reshape(-1, 1, 2)
    n = p0.shape[0]
    if n == 0:
        return np.zeros((0, 2), np.float32), np.zeros(0, bool), np.zeros(0)
    win = (params.lk_window_px, params.lk_window_px)
    kw = {"winSize": win, "maxLevel": params.lk_max_level, "criteria": _LK_CRITERIA}
    p1, st1, _ = cv2.calcOpticalFlowPyrLK(prev_pyr, cur_pyr, p0, None, **kw)
    p0b, st2, _ = cv2.calcOpticalFlowPyrLK(cur_pyr, prev_pyr, p1, None, **kw)
    fb = np.linalg.norm((p0b - p0).reshape(-1, 2), axis=1).astype(float)
    ok = (st1.ravel() == 1) & (st2.ravel() == 1) & np.isfinite(fb)
    fb[~ok] = np.inf
    new = p1.reshape(-1, 2)
    h, w = cur_pyr[0].shape[:2]
    in_img = inside(new, (0, 0, w, h))
    keep = ok & (fb <= params.fb_max_error_px) & in_img
    return new, keep, fb
