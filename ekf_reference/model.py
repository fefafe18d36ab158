"""The paper's EKF model (Section IV-A): state layout, motion model, Jacobian, Q, H rows.

State (15a), world frame for the pose, robot frame for the velocities::

    x = [theta_rad, b_omega_radps, omega_z_radps, x_r_m, y_r_m, v_x_mps]   (n = 6)
    x = [..., d_star_m]                                                     (n = 7, (19))

Everything here is a pure function of numpy arrays / floats. Measurement rows are
returned as :class:`Row` (one scalar measurement each: value ``z``, prediction ``hx``,
sparse Jacobian row ``coeffs``, variance ``var``); :func:`rows_to_dense` turns a list
of rows into (z, hx, H, R) for the dense (15b) form.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

__all__ = [
    "B",
    "D",
    "STATE_NAMES",
    "TH",
    "V",
    "W",
    "X",
    "Y",
    "Row",
    "encoder_rows",
    "encoder_std",
    "gyro_rows",
    "h_encoder",
    "h_gyro",
    "h_vision_pose",
    "h_vision_velocity",
    "motion_jacobian",
    "motion_model",
    "process_noise",
    "rows_to_dense",
    "vision_pose_rows",
    "vision_velocity_rows",
]

# State indices (15a); D only in the 7-state filter (19).
TH, B, W, X, Y, V, D = 0, 1, 2, 3, 4, 5, 6
STATE_NAMES = ("theta_rad", "b_omega_radps", "omega_z_radps", "x_r_m", "y_r_m", "v_x_mps", "d_m")


class Row(NamedTuple):
    """One scalar measurement row of (15b).

    ``z``: measured value; ``hx``: predicted value h(x); ``coeffs``: the non-zero
    entries (state index, dh/dx_i) of the H row; ``var``: the R entry (a VARIANCE);
    ``angle``: the residual z - hx is wrapped to (-pi, pi]. (A NamedTuple: cheap to
    build on the per-sample hot path.)
    """

    name: str
    z: float
    hx: float
    coeffs: tuple[tuple[int, float], ...]
    var: float
    angle: bool = False


# ----------------------------------------------------------------------------- motion


def _read_only_eye(n: int) -> np.ndarray:
    eye = np.eye(n)
    eye.flags.writeable = False
    return eye


# identities of the 6- and 7-state filters (copied by motion_jacobian)
_EYES = {n: _read_only_eye(n) for n in (6, 7)}


def motion_model(x: np.ndarray, dt_s: float, midpoint: bool = True) -> np.ndarray:
    """Nonlinear unicycle prediction (1a)-(1c) over ``dt_s`` (erratum 5).

    theta += omega dt; x += v dt cos(theta_m); y += v dt sin(theta_m) with
    theta_m = theta + omega dt / 2 (midpoint, second order) or theta_m = theta
    (``midpoint=False``: the Euler step that the paper's "F x" form computes).
    Bias, velocities (and d*, (19)) are random walks: mean unchanged. Returns a new
    array; theta is wrapped.
    """
    out = x.copy()
    xs = x.tolist()  # Python floats: the same IEEE arithmetic as numpy's scalars, faster
    th, w, v = xs[TH], xs[W], xs[V]
    th_m = th + 0.5 * w * dt_s if midpoint else th
    out[TH] = math.remainder(th + w * dt_s, 2.0 * math.pi)
    out[X] = xs[X] + v * dt_s * math.cos(th_m)
    out[Y] = xs[Y] + v * dt_s * math.sin(th_m)
    return out


def motion_jacobian(x: np.ndarray, dt_s: float, paper_literal_F: bool = False) -> np.ndarray:
    """F = d(motion_model)/dx, shape (n, n).

    ``paper_literal_F``: the paper's F of (15a) (only the Delta t and cos/sin(theta)
    Delta t entries, no d/dtheta terms; erratum 5); it is the Jacobian of the Euler
    step with theta held fixed. Otherwise the true Jacobian of the midpoint model.
    """
    n = x.shape[0]
    eye = _EYES.get(n)
    F = eye.copy() if eye is not None else np.eye(n)  # a kept identity: cheaper than np.eye
    xs = x.tolist()
    th, w, v = xs[TH], xs[W], xs[V]
    F[TH, W] = dt_s
    if paper_literal_F:
        F[X, V] = math.cos(th) * dt_s
        F[Y, V] = math.sin(th) * dt_s
        return F
    th_m = th + 0.5 * w * dt_s
    c, s = math.cos(th_m), math.sin(th_m)
    F[X, TH] = -v * dt_s * s
    F[X, W] = -v * dt_s * s * 0.5 * dt_s
    F[X, V] = dt_s * c
    F[Y, TH] = v * dt_s * c
    F[Y, W] = v * dt_s * c * 0.5 * dt_s
    F[Y, V] = dt_s * s
    return F


def process_noise(
    x: np.ndarray, dt_s: float, q_omega: float, q_v: float, q_bias: float, q_depth: float = 0.0
) -> np.ndarray:
    """Q of (15a), shape (n, n), white-noise discretisation (erratum 6).

    Per channel q * [[dt^3/3, dt^2/2], [dt^2/2, dt]]: (theta, omega) with q_omega;
    (x_r, v), (y_r, v) with q_v and the paper's cos(theta)/sin(theta) cross terms (the
    paper puts sigma_3^v on both x_r and y_r diagonals, kept as written); b with
    q_bias * dt; d* with q_depth * dt (19).
    """
    n = x.shape[0]
    Q = np.zeros((n, n))
    dt2, dt3 = dt_s * dt_s / 2.0, dt_s**3 / 3.0
    Q[TH, TH] = q_omega * dt3
    Q[TH, W] = Q[W, TH] = q_omega * dt2
    Q[W, W] = q_omega * dt_s
    Q[B, B] = q_bias * dt_s
    th = x.item(TH)
    c, s = math.cos(th), math.sin(th)
    Q[X, X] = Q[Y, Y] = q_v * dt3
    Q[X, V] = Q[V, X] = c * q_v * dt2
    Q[Y, V] = Q[V, Y] = s * q_v * dt2
    Q[V, V] = q_v * dt_s
    if n > D:
        Q[D, D] = q_depth * dt_s
    return Q


# ----------------------------------------------------------------------------- measurements


def encoder_std(delta: float, dt_s: float, omega_w: float, v_w: float, floor: float) -> float:
    """(16a)/(16b) as a standard deviation: delta dt (|omega_w| + |v_w|) + floor.

    Erratum 7: absolute values (the paper's products go negative when turning right)
    and a floor so that S stays well conditioned at rest (the paper's sigma is 0 there).
    """
    return delta * dt_s * (abs(omega_w) + abs(v_w)) + floor


def h_encoder(x: np.ndarray) -> np.ndarray:
    """Encoder rows of H (15b): [omega_w, v_w] = [omega_z, v_x]."""
    return np.array([x[W], x[V]])


def h_gyro(x: np.ndarray) -> np.ndarray:
    """Gyro row (erratum 8): omega_g = b_omega + omega_z."""
    return np.array([x[B] + x[W]])


def h_vision_velocity(x: np.ndarray, d_lin_m: float, coupled: bool) -> np.ndarray:
    """Continuous-homography rows [omega_c, v_c], v_c in m/s = v_over_d * d_hat.

    Paper (``coupled=False``): v_c = v_x. ``coupled=True``: the measurement is
    v/d*, scaled by the linearisation depth d_lin: v_c = v_x d_lin / d*.
    """
    vc = x[V] * d_lin_m / x[D] if coupled else x[V]
    return np.array([x[W], vc])


def h_vision_pose(x: np.ndarray, d_lin_m: float, coupled: bool) -> np.ndarray:
    """Discrete-homography rows [theta_d, x_d, y_d] (world frame, x_d in m).

    x_d = world_x_over_d * d_hat. Paper (``coupled=False``): x_d = x_r;
    ``coupled=True``: x_d = x_r d_lin / d* (the depth enters through the scaling).
    """
    k = d_lin_m / x[D] if coupled else 1.0
    return np.array([x[TH], x[X] * k, x[Y] * k])


def encoder_rows(x: np.ndarray, omega_w: float, v_w: float, dt_s: float, noise) -> list[Row]:
    """Rows omega_w, v_w with the motion-dependent std (16) (``noise``: an EkfNoise)."""
    s_w = encoder_std(noise.delta_omega, dt_s, omega_w, v_w, noise.omega_std_floor_radps)
    s_v = encoder_std(noise.delta_v, dt_s, omega_w, v_w, noise.v_std_floor_mps)
    return [
        Row("omega_w", omega_w, x.item(W), ((W, 1.0),), s_w * s_w),
        Row("v_w", v_w, x.item(V), ((V, 1.0),), s_v * s_v),
    ]


def gyro_rows(x: np.ndarray, omega_g: float, noise) -> list[Row]:
    """Row omega_g = b + omega (erratum 8)."""
    hx = x.item(B) + x.item(W)
    return [Row("omega_g", omega_g, hx, ((B, 1.0), (W, 1.0)), noise.gyro_std_radps**2)]


def vision_velocity_rows(
    x: np.ndarray,
    omega_c: float,
    v_over_d: float,
    d_hat_m: float,
    noise,
    inflation: float = 1.0,
    coupled: bool = False,
) -> list[Row]:
    """Rows omega_c, v_c = v_over_d * d_hat (std sigma_v_c_over_d * d_hat * inflation)."""
    s_v = noise.sigma_v_c_over_d_per_s * d_hat_m * inflation
    coeffs: tuple[tuple[int, float], ...] = ((V, 1.0),)
    if coupled:
        coeffs = ((V, 1.0), (D, -float(x[V]) / d_hat_m))
    return [
        Row("omega_c", omega_c, x.item(W), ((W, 1.0),), noise.sigma_omega_c_radps**2),
        Row("v_c", v_over_d * d_hat_m, x.item(V), coeffs, s_v * s_v),
    ]


def vision_pose_rows(
    x: np.ndarray,
    theta_d: float,
    x_over_d: float,
    y_over_d: float,
    d_hat_m: float,
    noise,
    inflation: float = 1.0,
    coupled: bool = False,
) -> list[Row]:
    """Rows theta_d (wrapped residual), x_d, y_d = world_*_over_d * d_hat.

    sigma_x_d = sigma_y_d = sigma_xy_d_over_d * d_hat * inflation (inflation 10 until
    d* converges, Section IV-B / erratum 10).
    """
    s_xy = noise.sigma_xy_d_over_d * d_hat_m * inflation
    cx: tuple[tuple[int, float], ...] = ((X, 1.0),)
    cy: tuple[tuple[int, float], ...] = ((Y, 1.0),)
    if coupled:
        cx = ((X, 1.0), (D, -float(x[X]) / d_hat_m))
        cy = ((Y, 1.0), (D, -float(x[Y]) / d_hat_m))
    return [
        Row("theta_d", theta_d, x.item(TH), ((TH, 1.0),), noise.sigma_theta_d_rad**2, True),
        Row("x_d", x_over_d * d_hat_m, x.item(X), cx, s_xy * s_xy),
        Row("y_d", y_over_d * d_hat_m, x.item(Y), cy, s_xy * s_xy),
    ]


def rows_to_dense(rows: list[Row], n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Rows -> (z (m,), hx (m,), H (m, n), R (m, m) diagonal) of (15b)."""
    m = len(rows)
    z = np.array([r.z for r in rows], dtype=float)
    hx = np.array([r.hx for r in rows], dtype=float)
    H = np.zeros((m, n))
    for i, r in enumerate(rows):
        for j, c in r.coeffs:
            H[i, j] = c
    R = np.diag([r.var for r in rows]) if m else np.zeros((0, 0))
    return z, hx, H, R
