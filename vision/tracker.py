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

import math
from collections.abc import Callable

import cv2
import numpy as np

from vision.params import VisionParams

__all__ = [
    "Rect",
    "roi_rects",
    "inside",
    "detect_corners",
    "track_forward_backward",
    "track_against_anchor",
]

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


_LK_CRITERIA = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 30, 0.01)


def track_forward_backward(
    prev_img: np.ndarray,
    cur_img: np.ndarray,
    pts_px: np.ndarray,
    params: VisionParams,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pyramidal KLT prev -> cur with a forward-backward check.

    Args:
        prev_img, cur_img: (H, W) uint8 frames. (OpenCV's Python binding does not take
            prebuilt pyramids here, so each call builds them internally.)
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
    p1, st1, _ = cv2.calcOpticalFlowPyrLK(prev_img, cur_img, p0, None, **kw)
    # Backward pass started at the original points (a good track comes back there), so
    # no pyramid is needed (building one costs more than the tracking itself); a point
    # that drifted does not converge back to p0 and fails the check.
    p0b, st2, _ = cv2.calcOpticalFlowPyrLK(
        cur_img, prev_img, p1, p0.copy(), winSize=win, maxLevel=0,
        criteria=_LK_CRITERIA, flags=cv2.OPTFLOW_USE_INITIAL_FLOW,
    )  # fmt: skip
    fb = np.linalg.norm((p0b - p0).reshape(-1, 2), axis=1).astype(float)
    ok = (st1.ravel() == 1) & (st2.ravel() == 1) & np.isfinite(fb)
    fb[~ok] = np.inf
    new = p1.reshape(-1, 2)
    h, w = cur_img.shape[:2]
    in_img = inside(new, (0, 0, w, h))
    keep = ok & (fb <= params.fb_max_error_px) & in_img
    return new, keep, fb


def track_against_anchor(
    anchor_img: np.ndarray,
    cur_img: np.ndarray,
    anchor_pts_px: np.ndarray,
    G_pred_px: np.ndarray,
    params: VisionParams,
    max_level: int = 0,
    *,
    warped_anchor: np.ndarray | None = None,
    pred_px: np.ndarray | None = None,
    warp_box: Callable[[tuple[int, int, int, int]], np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Track each point from its ANCHOR appearance, warped by a PREDICTED homography.

    The anchor image is warped into the current view with ``G_pred_px`` (anchor ->
    current, predicted by the front-end from the last two fits), and each predicted
    point G_pred x* is tracked from the warped anchor into the current image
    (translational KLT, window ``refine_window_px``, ``max_level`` pyramid levels).
    The warp absorbs the rotation (no rotation bias, no random-walk drift) and the
    residual motion is the prediction error, so one level-0 KLT suffices when the
    prediction is good; the caller asks for ``lk_max_level`` levels when it is not
    (docs/design/vision.md "Tracking against the anchor").

    Through a distorting lens the raw-pixel warp is not ``G_pred_px`` itself (G acts
    on undistorted pixels): the caller then passes ``warped_anchor`` (the whole anchor
    image warped into the current view, :meth:`vision.undistort.Lens.warp_anchor`) and
    ``pred_px`` (distort(G undistort(x*)), :meth:`vision.undistort.Lens.predict_px`),
    or instead of ``warped_anchor`` ``warp_box``: the anchor warped into a pixel box
    (x0, y0, x1, y1) only (the same pixels bit for bit; the box the KLT reads).

    Returns:
        tracked (N, 2) float32 current-frame points [px]; keep (N,) bool (converged,
        finite, inside the image, window residual <= ``anchor_track_max_residual_grey``);
        predicted (N, 2) float32 points G_pred x* [px].
        No gate on |tracked - predicted| (docs/results/vision.md); the front-end drops
        drifting points as outliers of the anchor homography instead.
    """
    n = np.asarray(anchor_pts_px).reshape(-1, 2).shape[0]
    if n == 0:
        z = np.zeros((0, 2), np.float32)
        return z, np.zeros(0, bool), z
    h, w = cur_img.shape[:2]
    if pred_px is None:
        src = np.ascontiguousarray(anchor_pts_px, dtype=np.float64).reshape(-1, 1, 2)
        pred = cv2.perspectiveTransform(src, G_pred_px).astype(np.float32)
    else:
        pred = np.ascontiguousarray(pred_px, dtype=np.float32).reshape(-1, 1, 2)
    # Only the bounding box of the predicted points (plus a margin for the window, the
    # prediction error and the pyramid) is warped and tracked in: the KLT reads nothing
    # else (a crop of both images, offset o; ~half the image on average).
    win = (params.refine_window_px, params.refine_window_px)
    margin = (params.refine_window_px + 8) << max_level
    pred2 = pred.reshape(-1, 2)
    (lx, ly), (hx, hy) = pred2.min(axis=0).tolist(), pred2.max(axis=0).tolist()
    if not math.isfinite(lx + ly + hx + hy):  # (NaN and inf reach the extremes)
        fin = pred2[np.isfinite(pred2).all(axis=1)]
        if fin.shape[0] == 0:
            return pred2, np.zeros(n, bool), pred2
        (lx, ly), (hx, hy) = fin.min(axis=0).tolist(), fin.max(axis=0).tolist()
    x0, y0 = max(math.floor(lx) - margin, 0), max(math.floor(ly) - margin, 0)
    x1, y1 = min(math.ceil(hx) + margin + 1, w), min(math.ceil(hy) + margin + 1, h)
    if x1 - x0 < 2 * win[0] or y1 - y0 < 2 * win[1]:  # all predicted outside the image
        return pred2, np.zeros(n, bool), pred2
    if warp_box is not None and max_level == 0:
        # A level-0 KLT reads the warped anchor only in each point's window (from
        # floor(p - (win - 1) / 2), win + 1 px for the bilinear weights, 1 px more each
        # side for the Scharr derivative): only the points' box plus win // 2 + 3 px is
        # warped, the rest of the crop left 0 (the same tracks, bit for bit).
        r = params.refine_window_px // 2 + 3
        ix0, iy0 = max(math.floor(lx) - r, x0), max(math.floor(ly) - r, y0)
        ix1, iy1 = min(math.ceil(hx) + r + 1, x1), min(math.ceil(hy) + r + 1, y1)
        warped = np.zeros((y1 - y0, x1 - x0), np.uint8)
        warped[iy0 - y0 : iy1 - y0, ix0 - x0 : ix1 - x0] = warp_box((ix0, iy0, ix1, iy1))
    elif warp_box is not None:
        warped = warp_box((x0, y0, x1, y1))
    elif warped_anchor is None:
        T_crop = np.array([[1.0, 0.0, -x0], [0.0, 1.0, -y0], [0.0, 0.0, 1.0]])
        warped = cv2.warpPerspective(
            anchor_img, T_crop @ G_pred_px, (x1 - x0, y1 - y0), flags=cv2.INTER_LINEAR
        )
    else:
        warped = warped_anchor[y0:y1, x0:x1]
    o = np.array([x0, y0], np.float32)
    p1, st, err = cv2.calcOpticalFlowPyrLK(
        warped, cur_img[y0:y1, x0:x1], pred - o, None, winSize=win, maxLevel=max_level,
        criteria=_LK_CRITERIA,
    )  # fmt: skip
    tracked = p1.reshape(-1, 2) + o
    ok = st.ravel() == 1
    # Appearance check (the per-point failure monitor of this path): the mean absolute
    # grey-level difference between the warped anchor window and the current window.
    # (NaN fails it as it fails the finite check; inside() is False for NaN too.)
    ok &= err.ravel() <= params.anchor_track_max_residual_grey
    ok &= inside(tracked, (0, 0, w, h))
    return tracked, ok, pred2
