"""Discrete Euclidean homography (3), (4): robust fit and decomposition.

Convention (paper (3), docs/design/paper_errata.md "Chaining [E9]"): points of the
ANCHOR camera frame ``m*`` map to the CURRENT camera frame as ``m = R m* + T``; the plane
is ``n*^T m* = d*`` with ``n*`` the unit normal in the anchor camera frame pointing from
the camera to the plane (about +e3 for the upward camera). In normalised image
coordinates (K removed)

    H = R + (T / d*) n*^T                                                      (4)

and the pixel homography is ``G ~ K H K^-1``. ``H`` is only known up to scale; the
Euclidean scale is fixed by its middle singular value (= 1 for any R + t n^T), and
the sign by ``det(H) > 0`` (= 1 - n*^T p / d* with p the camera displacement, positive
while the camera stays on its side of the plane). Methods: docs/design/vision.md
"Discrete homography".
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from vision import lapack

__all__ = [
    "PURE_ROTATION_TOL",
    "det3",
    "normalise_homography",
    "proper_procrustes",
    "decompose_known_normal",
    "homography_solutions",
    "decompose_discrete",
    "HomographyFit",
    "collinearity_ratio",
    "reprojection_errors_px",
    "fit_homography",
    "pixels_to_normalised",
]

PURE_ROTATION_TOL = 1e-9  # |H^T H - I| below this: t/d is numerically zero


def det3(M: np.ndarray) -> float:
    """det of a 3x3 matrix by cofactor expansion (only its sign is used, on which it
    agrees with np.linalg.det unless M is near-singular)."""
    (a, b, c), (d, e, f), (g, h, i) = M.tolist()
    return a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)


def normalise_homography(H: np.ndarray) -> np.ndarray:
    """Scale a 3x3 homography so its middle singular value is 1 and det(H) > 0."""
    H = np.asarray(H, dtype=float)
    s = lapack.singular_values(H)
    if not (math.isfinite(s[0]) and math.isfinite(s[2])) or s[1] <= 0.0:
        raise ValueError("homography: singular or non-finite matrix")
    Hn = H / s[1]
    if det3(Hn) < 0.0:
        Hn = -Hn
    return Hn


def proper_procrustes(M: np.ndarray) -> np.ndarray:
    """Closest rotation (det +1) to M in the Frobenius sense."""
    U, _, Vt = lapack.svd(M)
    UVt = U @ Vt
    if det3(UVt) >= 0.0:  # D = I (sign(det) or 1 = 1): U D Vt = U Vt
        return UVt
    return (U * np.array([1.0, 1.0, -1.0])) @ Vt  # U diag(1, 1, -1), exactly


def decompose_known_normal(H: np.ndarray, n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Decompose H = R + t n^T with the plane normal n KNOWN (docs/design/vision.md).

    For m orthogonal to n, H m = R m, so R is the proper Procrustes fit of
    H (I - n n^T) to (I - n n^T) (least squares over R of |H - R - t n^T|_F with t
    free), and t = H n - R n. No pure-rotation branch is needed: t -> 0 is regular.

    Args:
        H: (3, 3) homography in normalised coordinates, any scale.
        n: (3,) unit normal in the anchor camera frame.

    Returns:
        R (3, 3) rotation anchor camera -> current camera; t_over_d (3,) = T / d*.
    """
    Hn = normalise_homography(H)
    n = np.asarray(n, dtype=float)
    n = n / math.sqrt(float(n @ n))  # = np.linalg.norm(n)
    P = np.eye(3) - np.outer(n, n)
    R = proper_procrustes(Hn @ P)
    t_over_d = Hn @ n - R @ n  # (4)
    return R, t_over_d


def _cross3(a: np.ndarray | list[float], b: np.ndarray | list[float]) -> np.ndarray:
    """a x b for two (3,) vectors (np.cross without its argument handling; the same
    IEEE operations on Python floats)."""
    (a0, a1, a2) = a.tolist() if isinstance(a, np.ndarray) else a
    (b0, b1, b2) = b.tolist() if isinstance(b, np.ndarray) else b
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def homography_solutions(
    H: np.ndarray, svd: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """The four (R, t/d, n) with H = R + t n^T (Ma, Soatto, Kosecka, Sastry, ch. 5).

    ``H`` must be normalised (middle singular value 1, det > 0) and not a pure rotation.
    With H = U diag(s1, 1, s3) V^T, v1..v3 the columns of V,
    u+- = (sqrt(1 - s3^2) v1 +- sqrt(s1^2 - 1) v3) / sqrt(s1^2 - s3^2):
    for each sign, U = [v2, u, v2 x u], W = [H v2, H u, H v2 x H u], R = W U^T,
    n = v2 x u, t = (H - R) n; and the same with (n, t) -> (-n, -t).
    Precision is ~1e-15 except when t is nearly along n (s1 or s3 -> 1), where the
    square roots reduce it to ~sqrt(eps) |t|; planar robot motion (t _|_ n) is far from it.
    ``svd``: np.linalg.svd(H) (:func:`vision.lapack.svd`) if the caller has it.
    """
    svd = lapack.svd(np.asarray(H, dtype=float)) if svd is None else svd
    out = []
    for u, _ in _solution_normals(H, svd):
        R, t = _solution_from_u(H, svd[2][1], u)
        n = _cross3(svd[2][1], u)
        out.append((R, t, n))
        out.append((R, -t, -n))
    return out


def decompose_discrete(
    H: np.ndarray,
    n_ref: np.ndarray,
    x_anchor: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Decompose a Euclidean homography H = R + T n^T / d (4), general normal.

    H is normalised by its middle singular value (sign: det > 0; one SVD of H serves
    the normalisation and the decomposition); the four analytic
    solutions of :func:`homography_solutions` are filtered by positive depth
    (``n^T x > 0`` for every anchor point ``x_anchor`` if given, else ``n^T n_ref > 0``)
    and the one whose normal is closest to ``n_ref`` is returned. (Own SVD form rather
    than cv2.decomposeHomographyMat, which returned NaN for some exact inputs, e.g.
    a 180 deg rotation, and treats |H^T H - I| < 1e-3 as a pure rotation.)
    Pure-rotation branch: when H^T H = I (t/d numerically zero) the normal is
    unobservable and the known-normal form with ``n_ref`` is returned.

    Args:
        H: (3, 3) homography in normalised coordinates (anchor -> current), any scale.
        n_ref: (3,) expected unit normal in the anchor camera frame (ceiling: +e3).
        x_anchor: optional (N, 3) normalised anchor points (x3 = 1) for the visibility test.

    Returns:
        R (3, 3) rotation anchor camera -> current camera; t_over_d (3,) = T / d*.

    Raises:
        ValueError: singular/non-finite H, or no solution passes the visibility test.
    """
    n_ref = np.asarray(n_ref, dtype=float)
    n_ref = n_ref / math.sqrt(float(n_ref @ n_ref))  # = np.linalg.norm(n_ref)
    # one SVD for the normalisation, the pure-rotation test and the solutions: H / s2
    # has the singular values s / s2 and the same V (a sign flip of H flips U only)
    U, s, Vt = lapack.svd(np.asarray(H, dtype=float))
    if not (math.isfinite(s[0]) and math.isfinite(s[2])) or s[1] <= 0.0:
        raise ValueError("homography: singular or non-finite matrix")
    Hn = H / s[1]
    if det3(Hn) < 0.0:
        Hn = -Hn
    sv = s / s[1]
    svd = (U, sv, Vt)
    if sv[0] - sv[2] < PURE_ROTATION_TOL:
        return decompose_known_normal(Hn, n_ref)
    x_a = None if x_anchor is None else np.asarray(x_anchor, dtype=float)
    # The candidates in homography_solutions' order: (n+, -n+, n-, -n-); a strictly
    # better score wins. Depth is tested on each normal's products with the points
    # (those of -n are the negated ones), and R, t are built for the winner only.
    best: tuple[float, float, np.ndarray] | None = None  # (score, sign, u)
    have_pts = x_a is not None and x_a.shape[0] > 0
    nr = n_ref.tolist()
    for u, n_i in _solution_normals(Hn, svd):
        ni = n_i.tolist()
        s_i = ni[0] * nr[0] + ni[1] * nr[1] + ni[2] * nr[2]  # (-n_i) . n_ref = -s_i
        if have_pts:
            d = x_a @ n_i
            ok_pos, ok_neg = d.min() > 0.0, d.max() < 0.0
        elif x_a is not None:
            ok_pos = ok_neg = True
        else:
            ok_pos, ok_neg = s_i > 0.0, -s_i > 0.0
        for sign, ok in ((1.0, ok_pos), (-1.0, ok_neg)):
            if ok:
                score = s_i if sign > 0.0 else -s_i
                if best is None or score > best[0]:
                    best = (score, sign, u)
    if best is None:
        raise ValueError("homography: no decomposition has all points in front of the camera")
    R, t = _solution_from_u(Hn, svd[2][1], best[2])
    return (R, t) if best[1] > 0.0 else (R, -t)


def _solution_normals(
    H: np.ndarray, svd: tuple[np.ndarray, np.ndarray, np.ndarray]
) -> list[tuple[np.ndarray, np.ndarray]]:
    """(u, n = v2 x u) for the signs +, - of :func:`homography_solutions`, same values."""
    _, sv, Vt = svd
    s0, _, s2 = sv.tolist()
    s1, s3 = s0 * s0, s2 * s2
    v1, v2, v3 = Vt.tolist()
    a = math.sqrt(max(1.0 - s3, 0.0))
    b = math.sqrt(max(s1 - 1.0, 0.0))
    c = math.sqrt(s1 - s3)
    out = []
    for sgn in (1.0, -1.0):
        k = sgn * b  # (a v1 + sgn b v3) / c per component, the numpy form's operations
        u = [(a * v1[i] + k * v3[i]) / c for i in range(3)]
        out.append((np.array(u), _cross3(v2, u)))
    return out


def _solution_from_u(H: np.ndarray, v2: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(R, t) of :func:`homography_solutions` for the unit vector ``u``, same operations."""
    n = _cross3(v2, u)
    U = np.array([v2, u, n])
    Hv2, Hu = H @ v2, H @ u
    W = np.array([Hv2, Hu, _cross3(Hv2, Hu)]).T
    R = W @ U
    return R, (H - R) @ n


@dataclass(frozen=True)
class HomographyFit:
    """Robust anchor -> current homography fit.

    ``G_px``: (3, 3) pixel homography; ``H``: (3, 3) normalised Euclidean homography
    K^-1 G K scaled to middle singular value 1; ``inlier_mask``: (N,) bool;
    ``inlier_ratio`` in [0, 1]; ``reproj_rms_px``: RMS of |G x* - x| over inliers [px].
    """

    G_px: np.ndarray
    H: np.ndarray
    inlier_mask: np.ndarray
    inlier_ratio: float
    reproj_rms_px: float


def collinearity_ratio(pts: np.ndarray) -> float:
    """Smallest / largest singular value of the centred (N, 2) point cloud (0 = collinear).

    Closed form; cancellation limits it to ~1e-8 near collinearity (far below any
    useful ``min_spread_ratio``)."""
    pts = np.asarray(pts, dtype=float)
    if pts.shape[0] < 3:
        return 0.0
    # Singular values of the centred cloud = square roots of the eigenvalues of its
    # 2x2 scatter matrix [[a, b], [b, c]] (closed form instead of an SVD).
    d = pts - pts.sum(axis=0) / pts.shape[0]  # = pts.mean(axis=0), bit for bit
    a, b, c = float(d[:, 0] @ d[:, 0]), float(d[:, 0] @ d[:, 1]), float(d[:, 1] @ d[:, 1])
    mid, rad = 0.5 * (a + c), math.hypot(0.5 * (a - c), b)
    l_max, l_min = mid + rad, max(mid - rad, 0.0)
    return math.sqrt(l_min / l_max) if l_max > 0 else 0.0


def reprojection_errors_px(G_px: np.ndarray, src_px: np.ndarray, dst_px: np.ndarray) -> np.ndarray:
    """Per-point |G src - dst| [px] for (N, 2) pixel arrays."""
    src_h = np.empty((src_px.shape[0], 3))  # [src, 1] (np.hstack's values)
    src_h[:, :2] = src_px
    src_h[:, 2] = 1.0
    proj = src_h @ G_px.T
    w = proj[:, 2:3]
    if w.all():  # (the usual case: no division by zero to silence)
        proj = proj[:, :2] / w
    else:
        with np.errstate(divide="ignore", invalid="ignore"):
            proj = proj[:, :2] / w
    d = proj - dst_px
    dx, dy = d[:, 0], d[:, 1]
    return np.sqrt(dx * dx + dy * dy)  # = np.linalg.norm(d, axis=1), bit for bit


def fit_homography(
    anchor_px: np.ndarray,
    current_px: np.ndarray,
    K: np.ndarray,
    threshold_px: float,
    method: int = cv2.USAC_DEFAULT,
) -> HomographyFit:
    """Robust homography anchor -> current from matched pixel points.

    Args:
        anchor_px, current_px: (N, 2) matched points in pixels (undistorted), N >= 4.
        K: (3, 3) camera matrix.
        threshold_px: RANSAC reprojection threshold ([vision] ransac_threshold_px).
        method: cv2 robust method; USAC_DEFAULT (deterministic seed, LO-RANSAC)
            by default, cv2.RANSAC or cv2.USAC_MAGSAC also work.

    Raises:
        ValueError: fewer than 4 points or the robust fit failed.
    """
    src = np.ascontiguousarray(anchor_px, dtype=np.float64).reshape(-1, 2)
    dst = np.ascontiguousarray(current_px, dtype=np.float64).reshape(-1, 2)
    if src.shape[0] < 4 or src.shape != dst.shape:
        raise ValueError(f"homography fit: need >= 4 matched points, got {src.shape[0]}")
    G, mask = cv2.findHomography(src, dst, method, float(threshold_px), maxIters=2000)
    if G is None or mask is None or not math.isfinite(float(G.sum())):  # NaN / inf propagate
        raise ValueError("homography fit: robust estimation failed")
    inliers = mask.ravel().astype(bool)
    if inliers.all():  # (the usual case: no selection needed)
        err = reprojection_errors_px(G, src, dst)
    else:
        err = reprojection_errors_px(G, src[inliers], dst[inliers])
    # (sum / n: np.mean's own operations, bit for bit)
    rms = math.sqrt(float((err * err).sum()) / err.size) if err.size else float("inf")
    K = np.asarray(K, dtype=float)
    H = normalise_homography(lapack.solve(K, G) @ K)
    return HomographyFit(
        G_px=G,
        H=H,
        inlier_mask=inliers,
        inlier_ratio=np.count_nonzero(inliers) / inliers.size,
        reproj_rms_px=rms,
    )


def pixels_to_normalised(pts_px: np.ndarray, K: np.ndarray) -> np.ndarray:
    """(N, 2) pixels -> (N, 3) normalised homogeneous points (x3 = 1) with K^-1."""
    pts = np.asarray(pts_px, dtype=float).reshape(-1, 2)
    K = np.asarray(K, dtype=float)
    out = np.empty((pts.shape[0], 3))
    px, py = pts[:, 0], pts[:, 1]
    (fx, sk, cx), (_, fy, cy) = K[0].tolist(), K[1].tolist()
    out[:, 0] = (px - cx - sk * (py - cy) / fy) / fx
    out[:, 1] = (py - cy) / fy
    out[:, 2] = 1.0
    return out
