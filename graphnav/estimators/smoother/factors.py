"""Factors of the sliding-window smoother: pure residuals with analytic Jacobians,
and builders that wrap them (or GTSAM built-ins) as GTSAM factors.

Variables (GTSAM keys, see :mod:`graphnav.estimators.smoother.keys`):

* ``x_k``: ``gtsam.Pose2`` T_world_robot at keyframe k (x_m, y_m, theta_rad).
* ``v_k``: ``Vector3`` body twist [v_x_mps, v_y_mps, omega_radps] in the robot frame
  (the WNOA velocity of ``gtsam.WnoaMotionFactorPose2``; v_y is held at zero).
* ``b_k``: ``Vector1`` gyro bias [rad/s].
* ``d0``: ``Vector1`` LOG inverse ceiling depth l = log(rho) = -log(d*), rho = 1 / d*
  [1/m] (:func:`inverse_depth`): a deviation from the paper's d* (19), so that every
  vision model (x / d*, v / d*) is bilinear in rho and every value of l a positive
  depth. The residuals below are written in rho (J_rho); the builders apply
  d rho / d l = rho, and the smoother converts at its edges (prior, estimate,
  covariance) with :func:`depth_variable` and :func:`d_star_from_variable`.

Pose2 Jacobians are w.r.t. GTSAM's local coordinates: a right perturbation
``X * Exp([dx, dy, dtheta])`` with (dx, dy) in the robot frame. Vector variables
are perturbed additively. Only the vision factors with an estimated depth are Python
``CustomFactor`` s (at most one per keyframe, :func:`vision_factor`); the others are
GTSAM built-ins or ``LinearContainerFactor`` s (exact for linear models over
vector-space variables). Why: docs/design/estimators.md "The smoother's depth variable".
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence

import gtsam
import numpy as np

from graphnav.core.measurements import wrap_angle

__all__ = [
    "AT_KEYFRAME",
    "VelocityAt",
    "bias_random_walk_factor",
    "cached_model",
    "chained_pose_factor",
    "chained_pose_factor_known_depth",
    "chained_pose_residual",
    "continuous_homography_factor",
    "continuous_homography_factor_known_depth",
    "continuous_homography_residual",
    "d_star_from_variable",
    "depth_variable",
    "discrete_homography_factor",
    "discrete_homography_factor_known_depth",
    "discrete_homography_residual",
    "encoder_factor",
    "gaussian",
    "gyro_factor",
    "interpolation_weight",
    "inverse_depth",
    "lateral_velocity_factor",
    "linear_factor",
    "motion_factor",
    "robustify",
    "vision_factor",
    "zero_point",
]

# ----------------------------------------------------------------------------- pure maths


def inverse_depth(log_rho: float) -> tuple[float, float]:
    """The depth variable l = log(1/d*) -> (rho = 1/d* [1/m], d rho / d l = rho)."""
    rho = math.exp(log_rho)
    return rho, rho


def depth_variable(d_star_m: float) -> float:
    """The depth variable l = log(1/d*) of a depth d* > 0 [m]."""
    return -math.log(d_star_m)


def d_star_from_variable(log_rho: float) -> float:
    """d* [m] (> 0 for every finite l) of the depth variable l = log(1/d*)."""
    return math.exp(-log_rho)


def discrete_homography_residual(
    pose_anchor: tuple[float, float, float],
    pose_k: tuple[float, float, float],
    rho_per_m: float,
    z_rel: tuple[float, float, float],
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Residual of an anchor-relative discrete-homography measurement.

    The measurement (VisionSample.rel_*) is the robot pose now in the robot frame
    at the anchor, translation over d*: the camera->robot form of R^k_j, T^k_j of
    (17a)/(17b) before chaining. Model: T_rel = T_world_anchor^-1 T_world_k, so
    ``t_rel = R_a^T (t_k - t_a)``, ``theta_rel = theta_k - theta_a``, and

        e = [t_rel * rho - z_xy ; wrap(theta_rel - z_theta)]      (3,)

    Args: poses as (x_m, y_m, theta_rad) in the world frame, ``rho_per_m`` inverse
    depth 1/d* [1/m], ``z_rel`` = (rel_x_over_d, rel_y_over_d, rel_theta_rad).
    Returns (e (3,), J_anchor (3, 3), J_k (3, 3), J_rho (3, 1)).
    """
    xa, ya, tha = pose_anchor
    xk, yk, thk = pose_k
    ca, sa = math.cos(tha), math.sin(tha)
    dx, dy = xk - xa, yk - ya
    tx = ca * dx + sa * dy
    ty = -sa * dx + ca * dy
    th_rel = thk - tha
    cr, sr = math.cos(th_rel), math.sin(th_rel)
    inv_d = rho_per_m
    # One numpy allocation (the Python cost of a CustomFactor is the point here); the
    # blocks are contiguous views of it.
    buf = np.array(
        [
            tx * inv_d - z_rel[0],
            ty * inv_d - z_rel[1],
            wrap_angle(th_rel - z_rel[2]),
            # J_anchor: d t_rel / d(anchor local) = [-I, (ty, -tx)]; d theta_rel = -1.
            -inv_d, 0.0, ty * inv_d,
            0.0, -inv_d, -tx * inv_d,
            0.0, 0.0, -1.0,
            # J_k: d t_rel / d(k local) = [R(theta_rel), 0]; d theta_rel = +1.
            cr * inv_d, -sr * inv_d, 0.0,
            sr * inv_d, cr * inv_d, 0.0,
            0.0, 0.0, 1.0,
            # J_rho
            tx, ty, 0.0,
        ]
    )  # fmt: skip
    return buf[0:3], buf[3:12].reshape(3, 3), buf[12:21].reshape(3, 3), buf[21:24].reshape(3, 1)


def chained_pose_residual(
    pose_k: tuple[float, float, float], rho_per_m: float, z_world: tuple[float, float, float]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Residual of the chained world pose (VisionSample.world_*), the EKF's form.

    Used only as a fallback when the anchor frame of a feature set is not a keyframe
    of the window (e.g. the set was acquired before the smoother started). It is the
    discrete-homography residual with the identity as anchor pose:
    e = [t_k * rho - z_xy ; wrap(theta_k - z_theta)].
    Returns (e (3,), J_k (3, 3), J_rho (3, 1)).
    """
    e, _, j_k, j_d = discrete_homography_residual((0.0, 0.0, 0.0), pose_k, rho_per_m, z_world)
    return e, j_k, j_d


def continuous_homography_residual(
    twist: Sequence[float], rho_per_m: float, z_omega_radps: float, z_v_over_d_per_s: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Residual of the continuous-homography velocity: omega_c and v_c / d*.

    ``twist`` = [v_x_mps, v_y_mps, omega_radps] (robot frame), ``rho_per_m`` = 1/d*.
    e = [omega - z_omega ; v_x * rho - z_v]   (2,). Returns (e, J_twist (2, 3), J_rho (2, 1)).
    """
    v, omega = float(twist[0]), float(twist[2])
    inv_d = rho_per_m
    buf = np.array(
        [
            omega - z_omega_radps, v * inv_d - z_v_over_d_per_s,
            0.0, 0.0, 1.0, inv_d, 0.0, 0.0,  # J_twist
            0.0, v,  # J_rho
        ]
    )  # fmt: skip
    return buf[0:2], buf[2:8].reshape(2, 3), buf[8:10].reshape(2, 1)


def _pose_tuple(p: gtsam.Pose2) -> tuple[float, float, float]:
    return (p.x(), p.y(), p.theta())


# ----------------------------------------------------------------------------- noise models


def gaussian(sigmas: Sequence[float]) -> gtsam.noiseModel.Base:
    return gtsam.noiseModel.Diagonal.Sigmas(np.asarray(sigmas, dtype=float))


@functools.lru_cache(maxsize=256)
def cached_model(
    sigmas: tuple[float, ...], kernel: str = "none", k: float = 1.345
) -> gtsam.noiseModel.Base:
    """``robustify(gaussian(sigmas), kernel, k)``, built once per distinct argument
    (several per keyframe, most of them constant). GTSAM noise models are immutable, so
    factors can share one. Equal floats are equal bits here (a sigma is > 0, never
    -0.0; a NaN misses the cache)."""
    return robustify(gaussian(sigmas), kernel, k)


def robustify(model: gtsam.noiseModel.Base, kernel: str, k: float) -> gtsam.noiseModel.Base:
    """Wrap ``model`` in a Huber / Cauchy M-estimator (``kernel`` in none|huber|cauchy)."""
    if kernel == "none":
        return model
    if kernel == "huber":
        return gtsam.noiseModel.Robust.Create(gtsam.noiseModel.mEstimator.Huber.Create(k), model)
    if kernel == "cauchy":
        return gtsam.noiseModel.Robust.Create(gtsam.noiseModel.mEstimator.Cauchy.Create(k), model)
    raise ValueError(f"robust_kernel: unknown kernel {kernel!r}")


# ----------------------------------------------------------------------------- custom factors


def discrete_homography_factor(
    key_anchor: int,
    key_pose: int,
    key_depth: int,
    z_rel: tuple[float, float, float],
    model: gtsam.noiseModel.Base,
) -> gtsam.CustomFactor:
    """(X_anchor, X_k, D) factor of :func:`discrete_homography_residual`."""

    def error(_: gtsam.CustomFactor, values: gtsam.Values, H: list | None) -> np.ndarray:
        rho, drho = inverse_depth(float(values.atVector(key_depth)[0]))
        e, j_a, j_k, j_d = discrete_homography_residual(
            _pose_tuple(values.atPose2(key_anchor)),
            _pose_tuple(values.atPose2(key_pose)),
            rho,
            z_rel,
        )
        if H is not None:
            H[0], H[1], H[2] = j_a, j_k, j_d * drho
        return e

    return gtsam.CustomFactor(model, [key_anchor, key_pose, key_depth], error)


def chained_pose_factor(
    key_pose: int, key_depth: int, z_world: tuple[float, float, float], model: gtsam.noiseModel.Base
) -> gtsam.CustomFactor:
    """(X_k, D) factor of :func:`chained_pose_residual` (fallback, see there)."""

    def error(_: gtsam.CustomFactor, values: gtsam.Values, H: list | None) -> np.ndarray:
        rho, drho = inverse_depth(float(values.atVector(key_depth)[0]))
        e, j_k, j_d = chained_pose_residual(_pose_tuple(values.atPose2(key_pose)), rho, z_world)
        if H is not None:
            H[0], H[1] = j_k, j_d * drho
        return e

    return gtsam.CustomFactor(model, [key_pose, key_depth], error)


VelocityAt = tuple[int | None, float]
"""Where a twist measurement applies between two keyframes: (the previous keyframe's
velocity key or None, the weight w of the newer one), V(t) = (1 - w) V_prev + w V_key
(:func:`interpolation_weight`, the odometry factors' interpolation). (None, 1.0): at
the keyframe itself (Smoother._velocity_at)."""

AT_KEYFRAME: VelocityAt = (None, 1.0)


def _twist_at(values: gtsam.Values, key: int, at: VelocityAt) -> np.ndarray:
    """The twist V(t) of ``at`` (see VelocityAt) from the velocity variables."""
    key_prev, w = at
    v = values.atVector(key)
    if key_prev is None:
        return v
    return (1.0 - w) * values.atVector(key_prev) + w * v


def continuous_homography_factor(
    key_velocity: int,
    key_depth: int,
    z_omega_radps: float,
    z_v_over_d_per_s: float,
    model: gtsam.noiseModel.Base,
    at: VelocityAt = AT_KEYFRAME,
) -> gtsam.CustomFactor:
    """(V_k, D) factor of :func:`continuous_homography_residual`; with ``at`` =
    (V_prev key, w): (V_prev, V_k, D) on the interpolated twist (1 - w) V_prev + w V_k,
    whose Jacobians are (1 - w) and w times the twist's."""
    key_prev, w = at

    def error(_: gtsam.CustomFactor, values: gtsam.Values, H: list | None) -> np.ndarray:
        rho, drho = inverse_depth(float(values.atVector(key_depth)[0]))
        e, j_v, j_d = continuous_homography_residual(
            _twist_at(values, key_velocity, at), rho, z_omega_radps, z_v_over_d_per_s
        )
        if H is not None:
            if key_prev is None:
                H[0], H[1] = j_v, j_d * drho
            else:
                H[0], H[1], H[2] = (1.0 - w) * j_v, w * j_v, j_d * drho
        return e

    keys = ([] if key_prev is None else [key_prev]) + [key_velocity, key_depth]
    return gtsam.CustomFactor(model, keys, error)


def vision_factor(
    key_anchor: int | None,
    key_pose: int,
    key_velocity: int,
    key_depth: int,
    z_pose: tuple[float, float, float],
    z_omega_radps: float,
    z_v_over_d_per_s: float,
    model: gtsam.noiseModel.Base,
    at: VelocityAt = AT_KEYFRAME,
) -> gtsam.CustomFactor:
    """Discrete AND continuous homography of one frame in one CustomFactor.

    Residual (5,) = [discrete (3) ; continuous (2)], i.e. the two factors above
    stacked: with a diagonal Gaussian ``model`` (5 sigmas) this is exactly their sum,
    at half the Python calls (the cost that matters when iSAM2 relinearises the
    window). ``key_anchor`` None: the discrete part is the chained world pose
    (:func:`chained_pose_residual`), ``z_pose`` then holds world_*, else rel_*.
    Keys: [anchor,] pose, [velocity_prev,] velocity, depth (``at``: where the twist
    applies, :func:`continuous_homography_factor`). Not for robust kernels (one kernel
    weight would couple the two measurements); the smoother keeps them separate then.
    """
    key_prev, w = at
    keys = ([] if key_anchor is None else [key_anchor]) + [key_pose]
    keys += ([] if key_prev is None else [key_prev]) + [key_velocity, key_depth]
    zero3 = np.zeros((2, 3))

    def error(_: gtsam.CustomFactor, values: gtsam.Values, H: list | None) -> np.ndarray:
        d, drho = inverse_depth(float(values.atVector(key_depth)[0]))  # rho = 1/d* [1/m]
        pose_k = _pose_tuple(values.atPose2(key_pose))
        if key_anchor is None:
            e_p, j_k, j_dp = chained_pose_residual(pose_k, d, z_pose)
            j_a = None
        else:
            pose_a = _pose_tuple(values.atPose2(key_anchor))
            e_p, j_a, j_k, j_dp = discrete_homography_residual(pose_a, pose_k, d, z_pose)
        e_c, j_v, j_dc = continuous_homography_residual(
            _twist_at(values, key_velocity, at), d, z_omega_radps, z_v_over_d_per_s
        )
        if H is not None:
            i = 0
            if j_a is not None:
                H[0] = np.vstack([j_a, zero3])
                i = 1
            H[i] = np.vstack([j_k, zero3])
            if key_prev is not None:
                H[i + 1] = np.vstack([np.zeros((3, 3)), (1.0 - w) * j_v])
                i += 1
                j_v = w * j_v
            H[i + 1] = np.vstack([np.zeros((3, 3)), j_v])
            H[i + 2] = np.vstack([j_dp, j_dc]) * drho
        return np.concatenate([e_p, e_c])

    return gtsam.CustomFactor(model, keys, error)


# ----------------------------------------------------------------------------- known depth
#
# With d* known (estimator.depth.estimate = false) the vision models are the same with
# D fixed at d*, and GTSAM built-ins (C++, no Python call when relinearised) express
# them: the discrete homography becomes a BetweenFactorPose2 on the metric relative
# pose, the chained pose a PriorFactorPose2, the continuous homography a prior on the
# twist. Between/Prior use the Pose2 logarithm at the measurement instead of
# [t_rel - z_t ; theta_rel - z_theta]; the two agree to first order in the residual
# and exactly in the noise (isotropic in x, y). The depth variable keeps its tight
# prior. Stds are scaled by d*: sigma_xy_m = d* sigma_xy_over_d, sigma_v = d* sigma_v/d.

_UNCONSTRAINED_STD = 1e3  # std of a component that a "prior" does not measure


def _scaled_model(sigmas: Sequence[float], kernel: str, k: float) -> gtsam.noiseModel.Base:
    return cached_model(tuple(sigmas), kernel, k)  # constant for a run (d* fixed)


def _metric_pose(
    z_over_d: tuple[float, float, float],
    d_star_m: float,
    sigma_xy_over_d: float,
    sigma_theta_rad: float,
    kernel: str,
    k: float,
) -> tuple[gtsam.Pose2, gtsam.noiseModel.Base]:
    """A pose measured in units of d* (x/d, y/d, theta) in metres, and its noise model."""
    z = gtsam.Pose2(z_over_d[0] * d_star_m, z_over_d[1] * d_star_m, z_over_d[2])
    s_xy = sigma_xy_over_d * d_star_m
    return z, _scaled_model([s_xy, s_xy, sigma_theta_rad], kernel, k)


def discrete_homography_factor_known_depth(
    key_anchor: int,
    key_pose: int,
    z_rel: tuple[float, float, float],
    d_star_m: float,
    sigma_xy_over_d: float,
    sigma_theta_rad: float,
    kernel: str = "none",
    k: float = 1.345,
) -> gtsam.NonlinearFactor:
    """Known-d* form of :func:`discrete_homography_factor`: BetweenFactorPose2."""
    z, model = _metric_pose(z_rel, d_star_m, sigma_xy_over_d, sigma_theta_rad, kernel, k)
    return gtsam.BetweenFactorPose2(key_anchor, key_pose, z, model)


def chained_pose_factor_known_depth(
    key_pose: int,
    z_world: tuple[float, float, float],
    d_star_m: float,
    sigma_xy_over_d: float,
    sigma_theta_rad: float,
    kernel: str = "none",
    k: float = 1.345,
) -> gtsam.NonlinearFactor:
    """Known-d* form of :func:`chained_pose_factor`: PriorFactorPose2."""
    z, model = _metric_pose(z_world, d_star_m, sigma_xy_over_d, sigma_theta_rad, kernel, k)
    return gtsam.PriorFactorPose2(key_pose, z, model)


def continuous_homography_factor_known_depth(
    key_velocity: int,
    z_omega_radps: float,
    z_v_over_d_per_s: float,
    d_star_m: float,
    sigma_omega_radps: float,
    sigma_v_over_d_per_s: float,
    kernel: str = "none",
    k: float = 1.345,
    at: VelocityAt = AT_KEYFRAME,
) -> gtsam.NonlinearFactor:
    """Known-d* form of :func:`continuous_homography_factor`: a prior on the twist
    [v_x, v_y, omega] = [d* z_v, (unmeasured), z_omega]; with ``at`` = (V_prev key, w)
    on the interpolated twist (1 - w) V_prev + w V_k: a linear factor (C++), or with a
    robust kernel a CustomFactor (a JacobianFactor takes no robust model)."""
    z = np.array([z_v_over_d_per_s * d_star_m, 0.0, z_omega_radps])
    sig = [sigma_v_over_d_per_s * d_star_m, _UNCONSTRAINED_STD, sigma_omega_radps]
    key_prev, w = at
    if key_prev is None:
        return gtsam.PriorFactorVector(key_velocity, z, _scaled_model(sig, kernel, k))
    j_prev, j_key = (1.0 - w) * np.eye(3), w * np.eye(3)  # constant: built once
    if kernel == "none":
        return linear_factor([(key_prev, j_prev), (key_velocity, j_key)], z, sig)

    def error(_: gtsam.CustomFactor, values: gtsam.Values, H: list | None) -> np.ndarray:
        if H is not None:
            H[0], H[1] = j_prev, j_key
        return _twist_at(values, key_velocity, at) - z

    return gtsam.CustomFactor(_scaled_model(sig, kernel, k), [key_prev, key_velocity], error)


# ----------------------------------------------------------------------------- built-ins


def zero_point(dims: dict[int, int]) -> gtsam.Values:
    """The linearisation point of :func:`linear_factor`: a zero vector per key
    (``dims`` = {key: dimension})."""
    lin = gtsam.Values()
    for key, n in dims.items():
        lin.insert(key, np.zeros(n))
    return lin


def linear_factor(
    terms: Sequence[tuple[int, np.ndarray]],
    z: Sequence[float],
    sigmas: Sequence[float],
    model: gtsam.noiseModel.Base | None = None,
    lin: gtsam.Values | None = None,
) -> gtsam.LinearContainerFactor:
    """Exact nonlinear factor for a LINEAR model ``sum_i A_i x_i = z`` over vector keys.

    A ``JacobianFactor`` linearised at x = 0 inside a ``LinearContainerFactor``: for
    vector-space variables re-linearisation is exact (the container shifts b by A dx).
    ``terms`` = [(key, A_i (m, n_i))] (1 to 3 terms), ``z`` (m,), ``sigmas`` (m,);
    ``model``: the noise model of ``sigmas`` if the caller has it (:func:`cached_model`);
    ``lin``: a :func:`zero_point` holding (at least) the terms' keys, which several
    factors can share: the container copies its own keys' values from it.
    """
    if model is None:
        model = gaussian(sigmas)
    z_arr = np.asarray(z, dtype=float)
    if lin is None:
        lin = zero_point({key: a.shape[1] for key, a in terms})
    flat = [x for term in terms for x in term]
    if not 1 <= len(terms) <= 3:
        raise ValueError("linear_factor: 1 to 3 terms supported")
    return gtsam.LinearContainerFactor(gtsam.JacobianFactor(*flat, z_arr, model), lin)


def _const(rows: list[list[float]]) -> np.ndarray:
    a = np.array(rows, dtype=float)
    a.setflags(write=False)  # module constants stay constant
    return a


_ROW_V = _const([[1.0, 0.0, 0.0]])
_ROW_VY = _const([[0.0, 1.0, 0.0]])
_ROW_OMEGA = _const([[0.0, 0.0, 1.0]])
_ROWS_V_OMEGA = _const([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
_ZERO1 = _const([0.0])


def _weighted_rows(rows: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """``np.vstack([rows * w for w in weights])`` in one broadcast (the same products,
    so the same bits)."""
    return (weights[:, None, None] * rows).reshape(-1, rows.shape[1])


def interpolation_weight(t_s: float, t_prev_s: float, t_key_s: float) -> float:
    """Weight a of the newer keyframe for a sample at ``t_s`` in [t_prev, t_key] (clipped)."""
    if t_key_s <= t_prev_s:
        return 1.0
    return min(max((t_s - t_prev_s) / (t_key_s - t_prev_s), 0.0), 1.0)


def encoder_factor(
    key_vel_prev: int | None,
    key_vel: int,
    weights: Sequence[float],
    v_mps: Sequence[float],
    omega_radps: Sequence[float],
    sigma_v: Sequence[float],
    sigma_omega: Sequence[float],
    lin: gtsam.Values | None = None,
    fuse: tuple[bool, bool] = (True, True),
) -> gtsam.LinearContainerFactor:
    """All encoder samples (2a)/(2b) since the previous keyframe, one row pair each.

    Sample i (time t_i, weight a_i = :func:`interpolation_weight`) measures the twist
    at t_i, linearly interpolated between the keyframes:
    [v_w, omega_w]_i = (1 - a_i) [v_x, omega]_{k-1} + a_i [v_x, omega]_k.
    ``key_vel_prev`` None (first keyframe): the samples measure V_k directly.
    ``lin``: see :func:`linear_factor`. ``fuse`` (v, omega): the rows kept
    ([estimator.fuse] encoder; one of the two at least).
    """
    a = np.asarray(weights, dtype=float)
    n = len(a)
    if fuse == (True, True):
        rows = _ROWS_V_OMEGA
        # interleaved per sample: [v_0, omega_0, v_1, omega_1, ...] (lists:
        # linear_factor makes the arrays)
        z = [x for pair in zip(v_mps, omega_radps, strict=True) for x in pair]
        sig = [x for pair in zip(sigma_v, sigma_omega, strict=True) for x in pair]
    elif fuse[0] or fuse[1]:
        rows = _ROW_V if fuse[0] else _ROW_OMEGA
        z, sig = (list(v_mps), list(sigma_v)) if fuse[0] else (list(omega_radps), list(sigma_omega))
    else:
        raise ValueError("encoder_factor: fuse at least one of v, omega")
    if key_vel_prev is None:
        return linear_factor([(key_vel, np.tile(rows, (n, 1)))], z, sig, lin=lin)
    a_p = _weighted_rows(rows, 1.0 - a)
    terms = [(key_vel_prev, a_p), (key_vel, _weighted_rows(rows, a))]
    return linear_factor(terms, z, sig, lin=lin)


def gyro_factor(
    key_vel_prev: int | None,
    key_vel: int,
    key_bias: int | None,
    weights: Sequence[float],
    omega_g_radps: Sequence[float],
    sigma: float | Sequence[float],
    lin: gtsam.Values | None = None,
) -> gtsam.LinearContainerFactor:
    """All gyro samples since the previous keyframe: omega_g = omega + b (H row 2,
    erratum 8), omega interpolated as in :func:`encoder_factor`, bias b_k (None: the
    rates already have the bias taken off, omega_g - b = omega). ``sigma``: one std for
    all, or one per sample. ``lin``: see :func:`linear_factor`."""
    a = np.asarray(weights, dtype=float)
    n = len(a)
    z = np.asarray(omega_g_radps, dtype=float)
    if isinstance(sigma, float):
        sig = (sigma,) * n
        model = cached_model(sig)  # one per sample count
    else:
        sig = tuple(sigma)
        model = gaussian(sig)
    bias = [] if key_bias is None else [(key_bias, np.ones((n, 1)))]
    if key_vel_prev is None:
        terms = [(key_vel, np.tile(_ROW_OMEGA, (n, 1))), *bias]
        return linear_factor(terms, z, sig, model, lin)
    a_p = _weighted_rows(_ROW_OMEGA, 1.0 - a)
    a_k = _weighted_rows(_ROW_OMEGA, a)
    terms = [(key_vel_prev, a_p), (key_vel, a_k), *bias]
    return linear_factor(terms, z, sig, model, lin)


def lateral_velocity_factor(
    key_velocity: int, sigma: float, lin: gtsam.Values | None = None
) -> gtsam.LinearContainerFactor:
    """Unicycle non-holonomic constraint: body lateral velocity v_y = 0 (``lin``: see
    :func:`linear_factor`)."""
    model = cached_model((sigma,))
    return linear_factor([(key_velocity, _ROW_VY)], _ZERO1, (sigma,), model, lin)


def motion_factor(
    key_pose_prev: int,
    key_vel_prev: int,
    t_prev_s: float,
    key_pose: int,
    key_vel: int,
    t_s: float,
    q_psd: Sequence[float],
) -> gtsam.NonlinearFactor:
    """White-noise-on-acceleration motion prior between consecutive keyframes.

    GTSAM 4.3's ``WnoaMotionFactorPose2``: e = [Log(X_1^-1 X_2) - dt V_1 ;
    J_r^-1 V_2 - V_1] with covariance q (x) [[dt^3/3, dt^2/2], [dt^2/2, dt]] per
    body-twist channel. That is the EKF's Q of erratum 6 (pose / velocity
    random walk pair per channel), on the manifold; ``q_psd`` = [q_v, q_lateral,
    q_omega]. Constant twist (v, 0, omega) gives the unicycle arc exactly.
    """
    return gtsam.WnoaMotionFactorPose2(
        gtsam.StateData(key_pose_prev, key_vel_prev, t_prev_s),
        gtsam.StateData(key_pose, key_vel, t_s),
        np.asarray(q_psd, dtype=float),
    )


def bias_random_walk_factor(
    key_prev: int, key: int, dt_s: float, q_bias: float
) -> gtsam.NonlinearFactor:
    """Gyro bias random walk: b_k - b_{k-1} ~ N(0, q_bias dt) (the EKF's Q bias entry)."""
    sigma = math.sqrt(max(q_bias * dt_s, 1e-18))
    return gtsam.BetweenFactorVector(key_prev, key, _ZERO1, cached_model((sigma,)))
