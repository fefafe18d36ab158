"""Continuous Euclidean homography (5): camera velocity from points and optical flow.

Camera frame (docs/design/vision.md "Continuous homography"): a static scene point seen
from a camera with body rates (Omega, V) moves as  Xdot = [w]x X + v  with  w = -Omega,
v = -V  (5). For points on the plane N^T X = d (N from the camera to the plane,
|N| = 1, d > 0):

    Xdot = Hc X,   Hc = [w]x + v N^T / d            (paper's Hc, Section II-D)

and a normalised image point x (x3 = 1) has image velocity u (u3 = 0)

    u = (I - x e3^T) Hc x  =  (I - x e3^T)(-[x]x w + (N^T x) v / d).

The functions below return ``omega = w`` and ``v_over_d = v / d`` in the CAMERA frame
(the scene's apparent motion); the camera's own velocity is (-w, -v/d).
"""

from __future__ import annotations

import math

import numpy as np

from vision import lapack

__all__ = [
    "skew",
    "estimate_continuous_homography",
    "decompose_continuous",
    "estimate_velocity_known_normal",
    "estimate_velocity_planar",
    "known_normal_system",
    "continuous_normal_equations",
]


def skew(a: np.ndarray) -> np.ndarray:
    """[a]x for a (3,) vector."""
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def _check_xu(x: np.ndarray, u: np.ndarray, n_min: int) -> tuple[np.ndarray, np.ndarray]:
    x = np.asarray(x, dtype=float)
    u = np.asarray(u, dtype=float)
    if x.ndim != 2 or x.shape[1] != 3 or u.shape != x.shape:
        raise ValueError(f"x, u: expected two (N, 3) arrays, got {x.shape} and {u.shape}")
    if x.shape[0] < n_min:
        raise ValueError(f"x: need >= {n_min} points, got {x.shape[0]}")
    if not math.isfinite(float(x.sum()) + float(u.sum())):  # NaN / inf propagate
        raise ValueError("x, u: non-finite values")
    return x, u


def estimate_continuous_homography(x: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Linear estimate of Hc from normalised points and their image velocities.

    Each point gives [x]x Hc x = [x]x u, i.e. (x^T kron [x]x) vec(Hc) = [x]x u
    (column-stacked vec). vec(I) is always in the null space, and the component of
    the solution along it is removed afterwards: xi in Hc = H_L + xi I is fixed by
    the middle eigenvalue of Hc + Hc^T being zero (its eigenvalues are
    (v^T N +- |v|)/d and 0):  Hc = H_L - 0.5 * gamma2(H_L + H_L^T) I. The least
    squares are solved by their 9x9 normal equations, summed in closed form
    (:func:`continuous_normal_equations`; equal to the SVD least squares within
    rounding), with vec(I) vec(I)^T / 3 added to make them regular (it moves H_L
    along I only).

    Args:
        x: (N, 3) normalised image points (x3 = 1), N >= 4 in general position.
        u: (N, 3) image velocities (u3 = 0) [1/s].

    Returns:
        (3, 3) continuous homography Hc [1/s].
    """
    x, u = _check_xu(x, u, 4)
    M, g = continuous_normal_equations(x, u)
    Mf = M.reshape(81)  # (a view: M is a fresh contiguous array)
    for k in _VEC_I_FLAT:
        Mf[k] += 1.0 / 3.0
    h = lapack.solve(M, g)
    H_L = h.reshape(3, 3, order="F")
    gamma = lapack.eigvalsh(H_L + H_L.T)
    return H_L - 0.5 * gamma[1] * np.eye(3)


# the entries of vec(I) vec(I)^T in a 9x9, as flat indices
_VEC_I_FLAT = tuple(9 * i + j for i in (0, 4, 8) for j in (0, 4, 8))
# column pairs (a, b) of kron(x, x): entry 3 a + b is x_a x_b
_KRON_A, _KRON_B = np.repeat(np.arange(3), 3), np.tile(np.arange(3), 3)
_I3 = np.eye(3)


def continuous_normal_equations(x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A^T A (9, 9) and A^T b (9,) of the stacked rows [x_j]x Hc x_j = [x_j]x u_j.

    Row block j of A is x_j^T kron S_j (S_j = [x_j]x), so with S^T S = |x|^2 I - x x^T:
    A^T A = sum_j kron(x x^T, |x|^2 I - x x^T) = kron(sum |x|^2 x x^T, I) - Z^T Z with
    Z_j = kron(x_j, x_j), and A^T b = sum_j kron(x_j, |x_j|^2 u_j - (x_j . u_j) x_j).
    """
    n2 = np.einsum("ij,ij->i", x, x)
    Z = x.take(_KRON_A, axis=1) * x.take(_KRON_B, axis=1)
    W = (x * n2[:, None]).T @ x
    M = (W[:, None, :, None] * _I3[None, :, None, :]).reshape(9, 9) - Z.T @ Z  # kron(W, I)
    w = u * n2[:, None] - x * np.einsum("ij,ij->i", x, u)[:, None]
    return M, (x.T @ w).reshape(9)


def _symmetric_split(Hc: np.ndarray, n_ref: np.ndarray) -> tuple:
    """(Hc, unit n_ref, eigenvectors V of Hc + Hc^T, l3 = min(lambda_min, 0),
    l1 = max(lambda_max, 0), alpha = (l1 - l3) / 2, scale = max(1, max |Hc|)): the
    eigen-split both forms of :func:`decompose_continuous` start from."""
    Hc = np.asarray(Hc, dtype=float)
    n_ref = np.asarray(n_ref, dtype=float)
    n_ref = n_ref / math.sqrt(float(n_ref @ n_ref))  # = np.linalg.norm(n_ref)
    lam, V = lapack.eigh(Hc + Hc.T)
    l3, l1 = min(lam[0], 0.0), max(lam[2], 0.0)
    scale = max(1.0, *(abs(h) for row in Hc.tolist() for h in row))
    return Hc, n_ref, V, l3, l1, 0.5 * (l1 - l3), scale


def decompose_continuous(Hc: np.ndarray, n_ref: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Decompose Hc = [w]x + vt N^T into (w, vt = v/d), camera frame.

    H + H^T = V diag(l1, 0, l3) V^T, l1 >= 0 >= l3, alpha = |vt| = (l1 - l3)/2,
    a = sqrt(l1) v1, b = sqrt(-l3) v3. The four solutions are
    (vt, N) = +-(sqrt(alpha/2)(a + b), (a - b)/sqrt(2 alpha)) and the same with b -> -b;
    the one whose N is closest to ``n_ref`` is returned, and [w]x = H - vt N^T (its
    skew part, for robustness to noise). Pure rotation (alpha ~ 0): vt = 0, w from
    the skew part of H.

    Args:
        Hc: (3, 3) continuous homography [1/s].
        n_ref: (3,) expected plane normal (camera frame).

    Returns:
        omega (3,) = w [rad/s], v_over_d (3,) = v / d [1/s], camera frame.
    """
    Hc, n_ref, V, l3, l1, alpha, scale = _symmetric_split(Hc, n_ref)
    # 3-vectors as Python floats: the same operations in the same order as the numpy
    # form of tests/vision/test_continuous.py, so the same values
    h = Hc.tolist()
    vt = [0.0, 0.0, 0.0]
    if alpha > 1e-12 * scale:
        sl1, sl3 = math.sqrt(l1), math.sqrt(-l3)
        Vl = V.tolist()
        a = [sl1 * Vl[i][2] for i in range(3)]
        b = [sl3 * Vl[i][0] for i in range(3)]
        c_v, c_n = math.sqrt(alpha / 2.0), math.sqrt(2.0 * alpha)
        nr = n_ref.tolist()
        best = None
        for bb in (b, [-c for c in b]):
            for sgn in (1.0, -1.0):
                k = sgn * c_v
                vt_i = [k * (a[i] + bb[i]) for i in range(3)]
                N_i = [sgn * (a[i] - bb[i]) / c_n for i in range(3)]
                score = N_i[0] * nr[0] + N_i[1] * nr[1] + N_i[2] * nr[2]
                if best is None or score > best[0]:
                    best = (score, vt_i, N_i)
        _, vt, N = best
        h = [[h[i][j] - vt[i] * N[j] for j in range(3)] for i in range(3)]
    # w from the skew part: [w]x = (H - H^T) / 2
    omega = np.array(
        [0.5 * (h[2][1] - h[1][2]), 0.5 * (h[0][2] - h[2][0]), 0.5 * (h[1][0] - h[0][1])]
    )
    return omega, np.array(vt)


def estimate_velocity_known_normal(
    x: np.ndarray, u: np.ndarray, n: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares (w, v/d) from flow with the plane normal n KNOWN.

    u_j = (I - x_j e3^T)(-[x_j]x w + (n^T x_j) vt) is linear in (w, vt): two
    equations per point (the third row is identically zero), six unknowns, N >= 3
    non-collinear points.

    Args:
        x: (N, 3) normalised image points (x3 = 1).
        u: (N, 3) image velocities (u3 = 0) [1/s].
        n: (3,) unit plane normal in the camera frame (from camera to plane).

    Returns:
        omega (3,) = w [rad/s], v_over_d (3,) = v / d [1/s], camera frame.
    """
    A, b = known_normal_system(*_check_xu(x, u, 3), n)
    sol, *_ = np.linalg.lstsq(A, b, rcond=None)
    return sol[:3], sol[3:]


def estimate_velocity_planar(
    x: np.ndarray, u: np.ndarray, n: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Known-normal least squares restricted to planar motion: w || n, v/d _|_ n.

    For a level camera on a ground robot under a level ceiling the only rotation is
    about the plane normal and the translation is parallel to the plane. Imposing this
    (3 unknowns: w along n, v/d in the plane) removes the near-ambiguity between
    translation parallel to the image and rotation about a parallel axis, which in a
    ~65 deg field of view amplifies flow noise into v/d. A deviation from the paper
    (which decomposes the general Hc, Section II-D); selected by
    ``[vision] continuous_method = "planar"``.

    Returns:
        omega (3,) = w [rad/s], v_over_d (3,) = v / d [1/s], camera frame.
    """
    x, u = _check_xu(x, u, 2)
    n = np.asarray(n, dtype=float)
    n = n / np.linalg.norm(n)
    A, b = known_normal_system(x, u, n)
    # Orthonormal basis of the plane orthogonal to n.
    e = np.eye(3)[int(np.argmin(np.abs(n)))]
    b1 = np.cross(n, e)
    b1 /= np.linalg.norm(b1)
    b2 = np.cross(n, b1)
    C = np.zeros((6, 3))
    C[:3, 0] = n
    C[3:, 1], C[3:, 2] = b1, b2
    sol, *_ = np.linalg.lstsq(A @ C, b, rcond=None)
    full = C @ sol
    return full[:3], full[3:]


def known_normal_system(
    x: np.ndarray, u: np.ndarray, n: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Stacked (2N, 6) design matrix A and (2N,) right side b of the known-normal flow
    model A (w, v/d) = b, for normalised points x (N, 3), flows u (N, 3), normal n (3,).

    Rows 0, 1 of (I - x e3^T) [-[x]x | (n^T x) I] written out, with s = n^T x:
    row 0 = (-x0 x1, x3 + x0^2, -x1, s, 0, -x0 s), row 1 = (-x3 - x1^2, x1 x0, x0, 0, s,
    -x1 s). Each entry has at most two non-zero terms, so the values are those of the
    batched 3x3 products bit for bit, signed zeros included
    (tests/vision/test_continuous.py).
    """
    n = np.asarray(n, dtype=float)
    n = n / np.linalg.norm(n)
    N = x.shape[0]
    s = x @ n
    x0, x1, x2 = x[:, 0], x[:, 1], x[:, 2]
    A = np.empty((N, 2, 6))
    A[:, 0, 0] = -x0 * x1
    A[:, 0, 1] = x2 + x0 * x0
    A[:, 0, 2] = -x1
    A[:, 0, 3] = s
    A[:, 0, 4] = 0.0
    A[:, 0, 5] = -x0 * s
    A[:, 1, 0] = -x2 - x1 * x1
    A[:, 1, 1] = x1 * x0
    A[:, 1, 2] = x0
    A[:, 1, 3] = 0.0
    A[:, 1, 4] = s
    A[:, 1, 5] = -x1 * s
    A += 0.0  # -0 -> +0, as the batched sums (which start from +0) give
    return A.reshape(-1, 6), u[:, :2].reshape(-1)
