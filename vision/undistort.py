"""Lens distortion on the front-end side: undistort tracked points, warp through the lens.

The front-end tracks features in the raw (distorted) image and, as the paper did,
undistorts the tracked POINTS (not the image) with the CALIBRATED camera matrix and
OpenCV radial-tangential coefficients (k1, k2, p1, p2, k3) before both homographies
(``cv2.undistortPoints`` with ``P = K``, iterated to convergence: undistorted points in
pixel units, so the homography code and its pixel thresholds stay as they are).

OpenCV model (normalised x = (u - cx)/fx, y = (v - cy)/fy, r^2 = x^2 + y^2):

    x_d = x (1 + k1 r^2 + k2 r^4 + k3 r^6) + 2 p1 x y + p2 (r^2 + 2 x^2)
    y_d = y (1 + k1 r^2 + k2 r^4 + k3 r^6) + p1 (r^2 + 2 y^2) + 2 p2 x y

Tracking against the anchor (:func:`vision.tracker.track_against_anchor`) warps the
anchor image into the current view. With a distorted lens the anchor -> current map of
RAW pixels is not the homography G of the undistorted ones but
distort o G o undistort; :meth:`Lens.warp_anchor` builds it with ``cv2.remap``
(a per-pixel map: undistort a coarse grid of current pixels once, apply G^-1, distort,
interpolate).
"""

from __future__ import annotations

from collections import OrderedDict

import cv2
import numpy as np

from vision import lapack

__all__ = [
    "Lens",
]

# Iterated to convergence: OpenCV's default 5 fixed-point iterations leave a residual at
# the corners of a strong lens (docs/results/vision.md "Lens distortion").
_UNDISTORT_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-10)
_MAP_STEP_PX = 8  # grid step of the anchor-warp map (Lens.warp_map)
_MEMO_SETS = 4  # undistorted point sets kept (Lens.undistort_px)


def _distort_xy(
    x: np.ndarray, y: np.ndarray, k1: float, k2: float, p1: float, p2: float, k3: float
) -> tuple[np.ndarray, np.ndarray]:
    """The OpenCV model above on (N,) coordinate arrays: (x_d, y_d)."""
    r2 = x * x + y * y
    radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
    yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
    return xd, yd


class Lens:
    """Calibrated pinhole K (3, 3) plus distortion coefficients (5,)."""

    def __init__(self, K: np.ndarray, dist_coeffs: np.ndarray, image_size: tuple[int, int]):
        self.K = np.asarray(K, dtype=float)
        self.dist_coeffs = np.asarray(dist_coeffs, dtype=float).reshape(5)
        if not np.all(np.isfinite(self.dist_coeffs)):
            raise ValueError(f"dist_coeffs: expected 5 finite numbers, got {dist_coeffs!r}")
        self.width_px, self.height_px = int(image_size[0]), int(image_size[1])
        self._coeffs = tuple(float(c) for c in self.dist_coeffs)  # k1, k2, p1, p2, k3
        self._fx, self._fy = float(self.K[0, 0]), float(self.K[1, 1])
        self._cx, self._cy = float(self.K[0, 2]), float(self.K[1, 2])
        self._grid_n: np.ndarray | None = None  # undistorted coarse pixel grid (N, 3)
        # the last few undistorted point sets, by the bytes of their raw float64 pixels,
        # for callers that pass the same points again (a revisit match: predict_px, then
        # the fit). (The front-end's tracking path keeps per-point undistorted copies.)
        self._memo: OrderedDict[bytes, np.ndarray] = OrderedDict()

    def undistort_px(self, pts_px: np.ndarray, memo: bool = True) -> np.ndarray:
        """(N, 2) raw pixels -> (N, 2) undistorted pixels (same K).

        Each point is undistorted on its own (cv2.undistortPoints iterates per point), so
        a memoised result is the one a fresh call returns, bit for bit; a copy is returned.
        ``memo=False``: neither looked up nor kept (points seen once, e.g. fresh tracks).
        """
        pts = np.ascontiguousarray(pts_px, dtype=np.float64).reshape(-1, 1, 2)
        if pts.shape[0] == 0:
            return np.zeros((0, 2), np.float32)
        if not memo:
            return (
                cv2.undistortPoints(
                    pts, self.K, self.dist_coeffs, None, None, self.K, _UNDISTORT_CRITERIA
                )
                .reshape(-1, 2)
                .astype(np.float32)
            )
        key = pts.tobytes()
        hit = self._memo.get(key)
        if hit is not None:
            self._memo.move_to_end(key)
            return hit.copy()
        out = cv2.undistortPoints(
            pts, self.K, self.dist_coeffs, None, None, self.K, _UNDISTORT_CRITERIA
        )
        res = out.reshape(-1, 2).astype(np.float32)
        self._memo[key] = res.copy()
        while len(self._memo) > _MEMO_SETS:
            self._memo.popitem(last=False)
        return res

    def distort_px(self, pts_px: np.ndarray) -> np.ndarray:
        """(N, 2) undistorted pixels -> (N, 2) raw (distorted) float32 pixels.

        Per coordinate: ((u - c) / f, distorted by the OpenCV model above) f + c, on
        contiguous columns."""
        pts = np.asarray(pts_px, dtype=float).reshape(-1, 2)
        out = np.empty((pts.shape[0], 2), np.float32)
        out[:, 0], out[:, 1] = self._distort_uv(pts[:, 0], pts[:, 1])
        return out

    def _distort_uv(self, u: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`distort_px` on (N,) float64 pixel coordinate arrays: float32 (u_d, v_d)."""
        x = (u - self._cx) / self._fx
        y = (v - self._cy) / self._fy
        xd, yd = _distort_xy(x, y, *self._coeffs)
        # float64 -> float32 rounds as astype does
        return (xd * self._fx + self._cx).astype(np.float32), (yd * self._fy + self._cy).astype(
            np.float32
        )

    def predict_px(
        self, anchor_px: np.ndarray, G_px: np.ndarray, anchor_und_px: np.ndarray | None = None
    ) -> np.ndarray:
        """Raw current-frame positions of raw anchor points under the undistorted-pixel
        homography ``G_px``: distort(G undistort(anchor)). ``anchor_und_px``: the
        caller's copy of undistort_px(anchor_px) (the same values; not recomputed)."""
        if anchor_und_px is None:
            anchor_und_px = self.undistort_px(anchor_px)
        und = anchor_und_px.astype(np.float64).reshape(-1, 1, 2)
        return self.distort_px(cv2.perspectiveTransform(und, G_px).reshape(-1, 2))

    def warp_map(
        self, G_px: np.ndarray, roi: tuple[int, int, int, int] | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """(map_x, map_y) float32: the raw anchor pixel seen at each raw current pixel,
        distort(G^-1 undistort(pixel)), over the whole image (H, W) or over the pixel
        box ``roi`` = (x0, y0, x1, y1) (rows y0..y1-1, columns x0..x1-1).

        The map is smooth, so it is evaluated exactly on a grid of every
        ``_MAP_STEP_PX``-th pixel centre (u = step i + (step - 1)/2, the sample positions
        of ``cv2.resize``) and interpolated bilinearly by ``cv2.resize``; interpolation
        error ~ step^2 / 8 |d2 map / du2| (docs/results/vision.md "Lens distortion"), the
        border half-step clamped. With ``roi`` only the grid nodes around the box are
        evaluated and enlarged: the enlargement by exactly ``step`` gives every pixel the
        same two nodes and weights as in the whole-image map, so the box equals that
        map's crop bit for bit (tests/vision/test_frontend_distorted_render.py).
        """
        w, h, step = self.width_px, self.height_px, _MAP_STEP_PX
        gw, gh = -(-w // step), -(-h // step)
        if self._grid_n is None:
            off = 0.5 * (step - 1)
            u, v = np.meshgrid(np.arange(gw) * step + off, np.arange(gh) * step + off)
            raw = np.stack([u.ravel(), v.ravel()], axis=1).reshape(-1, 1, 2)
            und = cv2.undistortPoints(
                raw, self.K, self.dist_coeffs, None, None, self.K, _UNDISTORT_CRITERIA
            ).reshape(-1, 2)
            self._grid_n = np.column_stack([und, np.ones(und.shape[0])])
        x0, y0, x1, y1 = (0, 0, w, h) if roi is None else roi
        # nodes i0..i1-1 (j0..j1-1): the nodes at or left of x0 and right of x1 - 1,
        # clipped to the grid (cv2.resize clamps at the grid's own border as before)
        i0, j0 = max((x0 - step // 2) // step, 0), max((y0 - step // 2) // step, 0)
        i1 = min((x1 - 1 + step // 2) // step + 2, gw)
        j1 = min((y1 - 1 + step // 2) // step + 2, gh)
        nodes = self._grid_n.reshape(gh, gw, 3)[j0:j1, i0:i1].reshape(-1, 3)
        Hinv = lapack.inv(np.asarray(G_px, dtype=float))
        q = nodes @ Hinv.T
        # = distort_px(q[:, :2] / q[:, 2:3]) by columns (the same values)
        anchor_u, anchor_v = self._distort_uv(q[:, 0] / q[:, 2], q[:, 1] / q[:, 2])
        bw, bh = i1 - i0, j1 - j0
        size = (bw * step, bh * step)
        map_x = cv2.resize(anchor_u.reshape(bh, bw), size, interpolation=cv2.INTER_LINEAR)
        map_y = cv2.resize(anchor_v.reshape(bh, bw), size, interpolation=cv2.INTER_LINEAR)
        ox, oy = x0 - step * i0, y0 - step * j0
        return map_x[oy : oy + y1 - y0, ox : ox + x1 - x0], map_y[
            oy : oy + y1 - y0, ox : ox + x1 - x0
        ]

    def warp_anchor(
        self, anchor_img: np.ndarray, G_px: np.ndarray, roi: tuple[int, int, int, int] | None = None
    ) -> np.ndarray:
        """The raw anchor image seen from the current view: for each raw current pixel
        (of the box ``roi`` = (x0, y0, x1, y1), default the whole image), the anchor
        image at distort(G^-1 undistort(pixel)) (:meth:`warp_map`)."""
        map_x, map_y = self.warp_map(G_px, roi)
        return cv2.remap(anchor_img, map_x, map_y, cv2.INTER_LINEAR)
