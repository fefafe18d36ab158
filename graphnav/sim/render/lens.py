"""True lens distortion of the simulated camera: OpenCV radial-tangential model.

Normalised image coordinates (x, y) = (X_c / Z_c, Y_c / Z_c) of a camera-frame point
are distorted to (x_d, y_d) and then mapped by the pinhole K to pixels
(OpenCV ``projectPoints``, coefficients (k1, k2, p1, p2, k3)):

    r^2 = x^2 + y^2,   radial = 1 + k1 r^2 + k2 r^4 + k3 r^6
    x_d = x radial + 2 p1 x y + p2 (r^2 + 2 x^2)
    y_d = y radial + p1 (r^2 + 2 y^2) + 2 p2 x y
    u = fx x_d + cx,   v = fy y_d + cy

Not a paper equation (the paper's camera model is the pinhole; it undistorted feature
points with its calibration, as the front-end does with the CALIBRATED copy). The
renderer needs the inverse, pixel -> undistorted ray, which has no closed form: it is
solved by Newton's method on the 2x2 Jacobian of the model (to 1e-12 in normalised
coordinates) once per camera, on the pixel grid of the render maps
(graphnav.sim.render.maps).

Units: coefficients dimensionless (normalised coordinates), pixels px. With all five
coefficients 0 the model is the identity and every caller takes the pinhole path.
"""

from __future__ import annotations

import numpy as np

from graphnav.config.sim import CameraParams

__all__ = [
    "dist_coeffs",
    "is_distorted",
    "distort_normalized",
    "undistort_pixels",
]


def dist_coeffs(cam: CameraParams) -> np.ndarray:
    """(5,) TRUE coefficients (k1, k2, p1, p2, k3) of [sensors.camera]."""
    return np.array(
        [cam.distortion_k1, cam.distortion_k2, cam.distortion_p1, cam.distortion_p2,
         cam.distortion_k3],
        dtype=float,
    )  # fmt: skip


def is_distorted(coeffs: np.ndarray) -> bool:
    """True unless every coefficient is exactly 0."""
    return bool(np.any(np.asarray(coeffs) != 0.0))


def distort_normalized(xy: np.ndarray, coeffs: np.ndarray) -> np.ndarray:
    """(..., 2) undistorted normalised coordinates -> (..., 2) distorted ones (model above)."""
    k1, k2, p1, p2, k3 = (float(c) for c in coeffs)
    x, y = xy[..., 0], xy[..., 1]
    r2 = x * x + y * y
    radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
    yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
    return np.stack([xd, yd], axis=-1)


def _jacobian(xy: np.ndarray, coeffs: np.ndarray) -> np.ndarray:
    """(N, 2, 2) d(x_d, y_d) / d(x, y) of :func:`distort_normalized`."""
    k1, k2, p1, p2, k3 = (float(c) for c in coeffs)
    x, y = xy[:, 0], xy[:, 1]
    r2 = x * x + y * y
    radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    d_radial_dr2 = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2)
    J = np.empty((len(xy), 2, 2))
    J[:, 0, 0] = radial + 2.0 * x * x * d_radial_dr2 + 2.0 * p1 * y + 6.0 * p2 * x
    J[:, 0, 1] = 2.0 * x * y * d_radial_dr2 + 2.0 * p1 * x + 2.0 * p2 * y
    J[:, 1, 0] = 2.0 * x * y * d_radial_dr2 + 2.0 * p1 * x + 2.0 * p2 * y
    J[:, 1, 1] = radial + 2.0 * y * y * d_radial_dr2 + 6.0 * p1 * y + 2.0 * p2 * x
    return J


def undistort_pixels(uv_px: np.ndarray, K: np.ndarray, coeffs: np.ndarray) -> np.ndarray:
    """(N, 2) distorted pixels -> (N, 2) undistorted normalised coordinates (x, y).

    Newton iteration on :func:`distort_normalized` from x = x_d (at most 50 steps, to
    1e-12); the residual is checked (a lens model that folds over inside the image
    cannot be inverted and is reported as a config error).
    """
    uv = np.asarray(uv_px, dtype=np.float64).reshape(-1, 2)
    xd = (uv - K[:2, 2]) / np.array([K[0, 0], K[1, 1]])
    if not is_distorted(coeffs):
        return xd
    xy = xd.copy()
    for _ in range(50):
        r = distort_normalized(xy, coeffs) - xd
        if len(r) == 0 or float(np.max(np.abs(r))) < 1e-12:
            break
        xy -= np.linalg.solve(_jacobian(xy, coeffs), r[:, :, None])[:, :, 0]
    err = float(np.max(np.abs(distort_normalized(xy, coeffs) - xd))) if len(xy) else 0.0
    if not err < 1e-9:
        raise ValueError(
            f"sensors.camera.distortion_*: the lens model cannot be inverted over the image "
            f"(residual {err:.3g}; coefficients {np.asarray(coeffs).tolist()})"
        )
    return xy
