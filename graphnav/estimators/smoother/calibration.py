"""Online calibration variables of the smoother: keys, priors, factors.

Variables (``[estimator.smoother.calibration]`` switches; each a GTSAM vector key of
character ``c``, :func:`calib_key`), all errors against the calibrated copy:

* ``time_offset`` (c0, [s]): the camera's stamp offset t_d (stamp = capture + t_d);
  pose factors at stamp - t_d, i.e. X_k Exp(-Delta V_k) with Delta = t_d - t_d,cal
  (:func:`offset_pose_residual`), the anchor frame likewise.
* ``gyro_scale`` (c1, [1]): k = s / s_cal (the readings arrive divided by s_cal,
  graphnav.estimators.registry.GyroScaleCorrected): omega_g / s_cal = k omega + b / s_cal.
* ``wheel_radii`` (c2, [m], (left, right)) and ``axle_track`` (c3, [m]): the encoder
  factor (2a)/(2b) as a function of them, in wheel angular rates recovered from the
  sample's (v, omega) and the calibrated copy (:func:`encoder_calibration_residual`).
* ``camera_yaw`` (c4, [rad]): psi; anchor-relative discrete-homography factors predict
  R(-psi) t_rel (:func:`yaw_pose_factor`); reported as yaw_cal + psi.
* ``lever_arm`` (c5, [m], (x, y) robot frame): delta; those factors predict
  t_rel - (I - R(theta_rel)) delta / d* (:func:`mount_pose_factor`); reported as
  lever_cal + delta.

Priors (:func:`priors`): the calibrated copy with the [calibration] std of the
parameter (the wheel radii: the joint common / differential covariance of the draw),
or the ``*_prior_*`` std of the section when [calibration] says 0. The keys are
re-stamped at every update, so the window never marginalises them. Deviations and
observability: docs/design/estimators.md "Online calibration in the smoother".
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import gtsam
import numpy as np

from graphnav.core.measurements import wrap_angle
from graphnav.estimators.smoother.factors import discrete_homography_residual, inverse_depth

__all__ = [
    "AXLE_TRACK",
    "GYRO_SCALE",
    "LEVER_ARM",
    "MOUNT_YAW",
    "NAMES",
    "TIME_OFFSET",
    "WHEEL_RADII",
    "Prior",
    "calib_key",
    "encoder_calibration_factor",
    "encoder_calibration_residual",
    "gyro_scale_factor",
    "history_columns",
    "mount_pose_factor",
    "named_values",
    "offset_pose_factor",
    "offset_pose_residual",
    "priors",
    "wheel_rate_covariance",
    "wheel_rates",
    "yaw_pose_factor",
]

NAMES = ("camera_time_offset_s", "gyro_scale", "wheel_radius_left_m", "wheel_radius_right_m",
         "axle_track_m", "mount_yaw_rad", "lever_arm_x_m", "lever_arm_y_m")  # fmt: skip


def calib_key(index: int) -> int:
    """c0 time offset, c1 gyro scale ratio, c2 wheel radii (L, R), c3 axle track, c4 the
    camera's mount yaw error and c5 its lever arm's error against the calibrated copy."""
    return gtsam.symbol("c", index)


TIME_OFFSET, GYRO_SCALE, WHEEL_RADII, AXLE_TRACK, MOUNT_YAW, LEVER_ARM = (
    calib_key(i) for i in range(6)
)


@dataclass(frozen=True)
class Prior:
    key: int
    mean: np.ndarray
    cov: np.ndarray  # full covariance (the wheel radii are correlated)

    def factor(self) -> gtsam.PriorFactorVector:
        return gtsam.PriorFactorVector(
            self.key, self.mean, gtsam.noiseModel.Gaussian.Covariance(self.cov)
        )


def priors(cfg, calib) -> dict[int, Prior]:
    """Prior of every switched-on calibration variable (module docstring)."""
    sw = cfg.estimator.smoother.calibration
    c = cfg.calibration
    out: dict[int, Prior] = {}
    if sw.time_offset:
        std = c.camera_time_offset_std_s or sw.time_offset_prior_std_s
        out[TIME_OFFSET] = Prior(
            TIME_OFFSET, np.array([calib.camera_time_offset_s]), np.array([[std**2]])
        )
    if sw.gyro_scale:
        std = c.gyro_scale_rel_std or sw.gyro_scale_prior_rel_std
        out[GYRO_SCALE] = Prior(GYRO_SCALE, np.array([1.0]), np.array([[std**2]]))
    if sw.wheel_radii:
        rl, rr = calib.wheel_radius_left_m, calib.wheel_radius_right_m
        s, d = c.wheel_radius_rel_std, c.wheel_radius_diff_rel_std
        if s == 0.0 and d == 0.0:
            s, d = sw.wheel_radius_prior_rel_std, 0.0
            cov = np.diag([(s * rl) ** 2, (s * rr) ** 2])
        else:
            # r_L,R = base (1 + s n_s -+ d n_d / 2), as the calibrated copy is drawn
            var_l, var_r = (s**2 + d**2 / 4) * rl**2, (s**2 + d**2 / 4) * rr**2
            cov_lr = (s**2 - d**2 / 4) * rl * rr
            cov = np.array([[var_l, cov_lr], [cov_lr, var_r]])
        out[WHEEL_RADII] = Prior(WHEEL_RADII, np.array([rl, rr]), cov)
    if sw.axle_track:
        std = (c.axle_track_rel_std or sw.axle_track_prior_rel_std) * calib.axle_track_m
        out[AXLE_TRACK] = Prior(AXLE_TRACK, np.array([calib.axle_track_m]), np.array([[std**2]]))
    if sw.camera_yaw and not sw.time_offset:
        std = c.mount_yaw_std_rad or sw.camera_yaw_prior_std_rad
        out[MOUNT_YAW] = Prior(MOUNT_YAW, np.array([0.0]), np.array([[std**2]]))
    if sw.lever_arm and not sw.time_offset:
        std = c.lever_arm_std_m or sw.lever_arm_prior_std_m
        out[LEVER_ARM] = Prior(LEVER_ARM, np.zeros(2), np.eye(2) * std**2)
    return out


def named_values(
    values: dict[int, np.ndarray],
    cov: dict[int, np.ndarray],
    gyro_scale_cal: float,
    mount_yaw_cal_rad: float = 0.0,
    lever_arm_cal_m: tuple[float, float] = (0.0, 0.0),
) -> dict[str, tuple[float, float]]:
    """{parameter name of graphnav.core.calibration: (estimate, std)} of the variables in
    ``values`` (std NaN where ``cov`` lacks the key); the gyro ratio k times s_cal, the
    mount yaw and the lever arm as the calibrated values plus the estimated errors."""
    out: dict[str, tuple[float, float]] = {}

    def std(key: int, i: int = 0) -> float:
        c = cov.get(key)
        return math.sqrt(max(float(c[i, i]), 0.0)) if c is not None else float("nan")

    if TIME_OFFSET in values:
        out["camera_time_offset_s"] = (float(values[TIME_OFFSET][0]), std(TIME_OFFSET))
    if GYRO_SCALE in values:
        k = float(values[GYRO_SCALE][0])
        out["gyro_scale"] = (k * gyro_scale_cal, std(GYRO_SCALE) * gyro_scale_cal)
    if WHEEL_RADII in values:
        r = values[WHEEL_RADII]
        out["wheel_radius_left_m"] = (float(r[0]), std(WHEEL_RADII, 0))
        out["wheel_radius_right_m"] = (float(r[1]), std(WHEEL_RADII, 1))
    if AXLE_TRACK in values:
        out["axle_track_m"] = (float(values[AXLE_TRACK][0]), std(AXLE_TRACK))
    if MOUNT_YAW in values:
        out["mount_yaw_rad"] = (mount_yaw_cal_rad + float(values[MOUNT_YAW][0]), std(MOUNT_YAW))
    if LEVER_ARM in values:
        d = values[LEVER_ARM]
        out["lever_arm_x_m"] = (lever_arm_cal_m[0] + float(d[0]), std(LEVER_ARM, 0))
        out["lever_arm_y_m"] = (lever_arm_cal_m[1] + float(d[1]), std(LEVER_ARM, 1))
    return out


# ----------------------------------------------------------------------------- encoders


def wheel_rates(v_mps: float, omega_radps: float, radii_cal_m: tuple[float, float],
                track_cal_m: float) -> tuple[float, float]:  # fmt: skip
    """(phi_L, phi_R) [rad/s]: the wheel angular rates that (2a)/(2b) with the calibrated
    radii and track turned into (v, omega) (the inverse of the simulator's encoder model)."""
    half = 0.5 * omega_radps * track_cal_m
    return (v_mps - half) / radii_cal_m[0], (v_mps + half) / radii_cal_m[1]


def encoder_calibration_residual(
    twist_prev: Sequence[float] | None,
    twist_k: Sequence[float],
    weight: float,
    phi_lr_radps: tuple[float, float],
    radii_m: tuple[float, float],
    track_m: float,
) -> tuple[np.ndarray, np.ndarray | None, np.ndarray, np.ndarray, np.ndarray]:
    """One encoder sample in the wheels' domain (the ticks over dt, as angular rates):

        e = [ (v - omega b / 2) / r_L - phi_L ; (v + omega b / 2) / r_R - phi_R ]   (2,)

    the inverse of (2a)/(2b) (erratum 1), [v, omega](t_i) = (1 - a) V_{k-1} + a V_k
    (aggregate.py). Written in wheel rates, not in (v, omega): a residual
    v - r phi scales with a common scale of (v, r), so a fit whose encoder residuals are
    larger than their stds (slip, quantisation) lowers its cost by shrinking v and both
    radii together (docs/results/estimators.md "Online calibration"); phi_pred = v / r is
    invariant to it, so the scale comes from vision and gyro only.
    Returns (e, J_prev (2,3) or None, J_k (2,3), J_radii (2,2), J_track (2,1)).
    """
    pl, pr = phi_lr_radps
    rl, rr = radii_m
    a = weight
    if twist_prev is None:
        v_t, w_t, a = float(twist_k[0]), float(twist_k[2]), 1.0
    else:
        v_t = (1 - a) * float(twist_prev[0]) + a * float(twist_k[0])
        w_t = (1 - a) * float(twist_prev[2]) + a * float(twist_k[2])
    half_b = 0.5 * track_m
    pred_l, pred_r = (v_t - w_t * half_b) / rl, (v_t + w_t * half_b) / rr
    e = np.array([pred_l - pl, pred_r - pr])
    d_twist = np.array([[1.0 / rl, 0.0, -half_b / rl], [1.0 / rr, 0.0, half_b / rr]])
    j_prev = None if twist_prev is None else d_twist * (1 - a)
    j_r = np.array([[-pred_l / rl, 0.0], [0.0, -pred_r / rr]])
    j_b = np.array([[-0.5 * w_t / rl], [0.5 * w_t / rr]])
    return e, j_prev, d_twist * a, j_r, j_b


def wheel_rate_covariance(
    sigma_v: float, sigma_omega: float, radii_m: tuple[float, float], track_m: float
) -> np.ndarray:
    """(2, 2) covariance of (phi_L, phi_R) for the (16a)/(16b) stds of (v, omega): the
    same Gaussian mapped through phi = J [v, omega], J at the calibrated copy, so that at
    the calibrated values the factor's cost equals the (v, omega) encoder factor's."""
    rl, rr = radii_m
    j = np.array([[1.0 / rl, -0.5 * track_m / rl], [1.0 / rr, 0.5 * track_m / rr]])
    return j @ np.diag([sigma_v**2, sigma_omega**2]) @ j.T


def encoder_calibration_factor(
    key_vel_prev: int | None,
    key_vel: int,
    weights: Sequence[float],
    phis: Sequence[tuple[float, float]],
    sigma_v: Sequence[float],
    sigma_omega: Sequence[float],
    radii_key: int | None,
    track_key: int | None,
    radii_fixed_m: tuple[float, float],
    track_fixed_m: float,
) -> gtsam.CustomFactor:
    """All encoder samples since the previous keyframe (:func:`encoder_calibration_residual`),
    with the wheel radii and / or the axle track as variables (``*_key`` None: that
    parameter fixed at ``*_fixed``, the calibrated copy, which also sets the noise model,
    :func:`wheel_rate_covariance`)."""
    keys = [k for k in (key_vel_prev, key_vel, radii_key, track_key) if k is not None]
    n = len(weights)
    cov = np.zeros((2 * n, 2 * n))
    for i, (sv, sw) in enumerate(zip(sigma_v, sigma_omega, strict=True)):
        cov[2 * i : 2 * i + 2, 2 * i : 2 * i + 2] = wheel_rate_covariance(
            sv, sw, radii_fixed_m, track_fixed_m
        )

    def error(_: gtsam.CustomFactor, values: gtsam.Values, H: list | None) -> np.ndarray:
        tw_p = values.atVector(key_vel_prev) if key_vel_prev is not None else None
        tw_k = values.atVector(key_vel)
        r = tuple(values.atVector(radii_key)) if radii_key is not None else radii_fixed_m
        b = float(values.atVector(track_key)[0]) if track_key is not None else track_fixed_m
        e = np.empty(2 * n)
        jp, jk = np.zeros((2 * n, 3)), np.zeros((2 * n, 3))
        jr, jb = np.zeros((2 * n, 2)), np.zeros((2 * n, 1))
        for i, (w, phi) in enumerate(zip(weights, phis, strict=True)):
            ei, j_p, j_k, j_r, j_b = encoder_calibration_residual(tw_p, tw_k, w, phi, r, b)
            e[2 * i : 2 * i + 2] = ei
            if j_p is not None:
                jp[2 * i : 2 * i + 2] = j_p
            jk[2 * i : 2 * i + 2], jr[2 * i : 2 * i + 2], jb[2 * i : 2 * i + 2] = j_k, j_r, j_b
        if H is not None:
            blocks = ([jp] if key_vel_prev is not None else []) + [jk]
            blocks += [jr] if radii_key is not None else []
            blocks += [jb] if track_key is not None else []
            for i, blk in enumerate(blocks):
                H[i] = blk
        return e

    return gtsam.CustomFactor(gtsam.noiseModel.Gaussian.Covariance(cov), keys, error)


# ----------------------------------------------------------------------------- gyro


def gyro_scale_factor(
    key_vel_prev: int | None,
    key_vel: int,
    key_bias: int,
    key_scale: int,
    weights: Sequence[float],
    omega_g_radps: Sequence[float],
    sigma: float,
) -> gtsam.CustomFactor:
    """All gyro samples since the previous keyframe: omega_g = k omega(t_i) + b
    (H row 2 with a scale factor, erratum 8), omega interpolated as the encoders'."""
    keys = [k for k in (key_vel_prev, key_vel, key_bias, key_scale) if k is not None]
    a = np.asarray(weights, dtype=float)
    z = np.asarray(omega_g_radps, dtype=float)
    n = len(a)

    def error(_: gtsam.CustomFactor, values: gtsam.Values, H: list | None) -> np.ndarray:
        wk = float(values.atVector(key_vel)[2])
        if key_vel_prev is None:
            w = np.full(n, wk)
            a_eff = np.ones(n)
        else:
            w = (1 - a) * float(values.atVector(key_vel_prev)[2]) + a * wk
            a_eff = a
        k = float(values.atVector(key_scale)[0])
        b = float(values.atVector(key_bias)[0])
        if H is not None:
            i = 0
            if key_vel_prev is not None:
                jp = np.zeros((n, 3))
                jp[:, 2] = k * (1 - a)
                H[0] = jp
                i = 1
            jk = np.zeros((n, 3))
            jk[:, 2] = k * a_eff
            H[i], H[i + 1], H[i + 2] = jk, np.ones((n, 1)), w.reshape(n, 1)
        return k * w + b - z

    return gtsam.CustomFactor(gtsam.noiseModel.Isotropic.Sigma(n, sigma), keys, error)


# ----------------------------------------------------------------------------- time offset


def _shifted(pose: gtsam.Pose2, twist: np.ndarray, delta_s: float):
    """X' = X Exp(-Delta V) and its Jacobians w.r.t. X (local), V and Delta."""
    h_exp = np.zeros((3, 3), order="F")
    step = gtsam.Pose2.Expmap(-delta_s * np.asarray(twist, dtype=float), h_exp)
    h1, h2 = np.zeros((3, 3), order="F"), np.zeros((3, 3), order="F")
    out = pose.compose(step, h1, h2)
    d_step = h2 @ h_exp
    return out, h1, -delta_s * d_step, (d_step @ (-np.asarray(twist, dtype=float))).reshape(3, 1)


def offset_pose_residual(
    anchor: tuple[gtsam.Pose2, np.ndarray] | None,
    pose_k: gtsam.Pose2,
    twist_k: np.ndarray,
    rho_per_m: float,
    delta_s: float,
    z: tuple[float, float, float],
) -> tuple[np.ndarray, list[np.ndarray]]:
    """Discrete-homography residual (factors.discrete_homography_residual's form) with
    both frames taken Delta before their keyframes: T_rel = (X_a Exp(-Delta V_a))^-1
    X_k Exp(-Delta V_k); ``anchor`` None = the chained world pose (X_a = identity).
    e = [t_rel rho - z_xy ; wrap(theta_rel - z_theta)].
    Returns (e, [J_Xa, J_Va] (if anchor) + [J_Xk, J_Vk, J_rho (3,1), J_Delta (3,1)])."""
    xk, jxk, jvk, jdk = _shifted(pose_k, twist_k, delta_s)
    if anchor is not None:
        xa, jxa, jva, jda = _shifted(anchor[0], anchor[1], delta_s)
        hb1, hb2 = np.zeros((3, 3), order="F"), np.zeros((3, 3), order="F")
        rel = xa.between(xk, hb1, hb2)
    else:
        rel, hb2 = xk, np.eye(3)
    c, s = math.cos(rel.theta()), math.sin(rel.theta())
    de = np.array([[rho_per_m * c, -rho_per_m * s, 0.0], [rho_per_m * s, rho_per_m * c, 0.0],
                   [0.0, 0.0, 1.0]])  # fmt: skip
    e = np.array(
        [rel.x() * rho_per_m - z[0], rel.y() * rho_per_m - z[1], wrap_angle(rel.theta() - z[2])]
    )
    j_rho = np.array([[rel.x()], [rel.y()], [0.0]])
    jac: list[np.ndarray] = []
    j_delta = de @ hb2 @ jdk
    if anchor is not None:
        jac += [de @ hb1 @ jxa, de @ hb1 @ jva]
        j_delta = j_delta + de @ hb1 @ jda
    jac += [de @ hb2 @ jxk, de @ hb2 @ jvk, j_rho, j_delta]
    return e, jac


def offset_pose_factor(
    key_anchor: int | None,
    key_anchor_vel: int | None,
    key_pose: int,
    key_vel: int,
    key_depth: int,
    key_offset: int,
    offset_cal_s: float,
    z: tuple[float, float, float],
    model: gtsam.noiseModel.Base,
) -> gtsam.CustomFactor:
    """(X_a, V_a, X_k, V_k, D, t_d) factor of :func:`offset_pose_residual`, Delta =
    t_d - ``offset_cal_s`` (the keyframe was made at stamp - offset_cal_s)."""
    anchored = key_anchor is not None
    keys = ([key_anchor, key_anchor_vel] if anchored else []) + [
        key_pose, key_vel, key_depth, key_offset,
    ]  # fmt: skip

    def error(_: gtsam.CustomFactor, values: gtsam.Values, H: list | None) -> np.ndarray:
        rho = math.exp(float(values.atVector(key_depth)[0]))  # factors.inverse_depth
        delta = float(values.atVector(key_offset)[0]) - offset_cal_s
        anchor = (values.atPose2(key_anchor), values.atVector(key_anchor_vel)) if anchored else None
        e, jac = offset_pose_residual(
            anchor, values.atPose2(key_pose), values.atVector(key_vel), rho, delta, z
        )
        if H is not None:
            jac[-2] = jac[-2] * rho  # d rho / d l = rho
            for i, j in enumerate(jac):
                H[i] = j
        return e

    return gtsam.CustomFactor(model, keys, error)


# ----------------------------------------------------------------------------- mount yaw


def yaw_pose_factor(
    key_anchor: int,
    key_pose: int,
    key_depth: int,
    key_yaw: int,
    z: tuple[float, float, float],
    model: gtsam.noiseModel.Base,
) -> gtsam.CustomFactor:
    """:func:`mount_pose_factor` with the mount yaw error only."""
    return mount_pose_factor(key_anchor, key_pose, key_depth, key_yaw, None, z, model)


def mount_pose_factor(
    key_anchor: int,
    key_pose: int,
    key_depth: int,
    key_yaw: int | None,
    key_lever: int | None,
    z: tuple[float, float, float],
    model: gtsam.noiseModel.Base,
) -> gtsam.CustomFactor:
    """(X_a, X_k, D[, psi][, delta]) discrete-homography factor with the camera mount's
    errors against the calibrated copy (module docstring):

    * the yaw error psi = yaw_true - yaw_cal: the front-end turns camera motion into
      robot motion with the calibrated yaw, so the measured translation is the true one
      rotated by R(-psi) (the rotation about the vertical optical axis commutes with the
      robot's yaw; the relative rotation is unchanged);
    * the lever-arm error delta = l_true - l_cal [m]: the front-end adds
      (I - R(theta_rel)) l_cal / d* for the camera's offset (vision/chain.py), short of
      the true (I - R(theta_rel)) l_true / d* by (I - R(theta_rel)) delta rho:

        e = [R(-psi) t_rel rho - (I - R(theta_rel)) delta rho - z_xy ; wrap(theta_rel - z_theta)]

    with t_rel, theta_rel = theta_k - theta_a of factors.discrete_homography_residual
    and rho = 1 / d*. At least one of ``key_yaw``, ``key_lever``."""
    if key_yaw is None and key_lever is None:
        raise ValueError("mount_pose_factor: neither a yaw nor a lever-arm key")
    keys = [key_anchor, key_pose, key_depth]
    keys += [k for k in (key_yaw, key_lever) if k is not None]

    def error(_: gtsam.CustomFactor, values: gtsam.Values, H: list | None) -> np.ndarray:
        rho, drho = inverse_depth(float(values.atVector(key_depth)[0]))
        pa, pk = values.atPose2(key_anchor), values.atPose2(key_pose)
        e0, j_a, j_k, j_d = discrete_homography_residual(
            (pa.x(), pa.y(), pa.theta()), (pk.x(), pk.y(), pk.theta()), rho, (0.0, 0.0, z[2])
        )
        psi = float(values.atVector(key_yaw)[0]) if key_yaw is not None else 0.0
        c, s = math.cos(psi), math.sin(psi)
        rot = np.array([[c, s], [-s, c]])  # R(-psi)
        pred = e0[:2]  # t_rel rho (the residual with z_xy = 0)
        xy = rot @ pred
        lever = np.zeros(2)
        if key_lever is not None:
            delta = np.asarray(values.atVector(key_lever), dtype=float)
            th = pk.theta() - pa.theta()
            ct, st = math.cos(th), math.sin(th)
            i_minus_r = np.array([[1.0 - ct, st], [-st, 1.0 - ct]])  # I - R(theta_rel)
            d_r = np.array([[-st, -ct], [ct, -st]])  # d R(theta_rel) / d theta_rel
            lever = i_minus_r @ delta * rho
        e = np.array([*(xy - lever - np.asarray(z[:2])), e0[2]])
        if H is not None:
            js = [np.array(j) for j in (j_a, j_k, j_d * drho)]
            for j in js:
                j[:2] = rot @ j[:2]
            if key_lever is not None:
                # d(-(I - R) delta rho)/d theta_rel = dR delta rho; theta_rel = th_k - th_a
                # (the Pose2 tangent's third component is the heading itself)
                g = d_r @ delta * rho
                js[1][:2, 2] += g
                js[0][:2, 2] -= g
                js[2][:2, 0] -= i_minus_r @ delta * drho
            H[0], H[1], H[2] = js
            n = 3
            if key_yaw is not None:
                d_rot = np.array([[-s, c], [-c, -s]])  # d R(-psi) / d psi
                dv = d_rot @ pred
                H[n] = np.array([[dv[0]], [dv[1]], [0.0]])
                n += 1
            if key_lever is not None:
                H[n] = np.vstack([-i_minus_r * rho, np.zeros((1, 2))])
        return e

    return gtsam.CustomFactor(model, keys, error)


# ----------------------------------------------------------------------------- outputs


def history_columns(
    history: Sequence[tuple[float, dict[str, tuple[float, float]]]], t_s: np.ndarray
) -> dict[str, np.ndarray]:
    """Columns ``calib_<name>`` and ``calib_<name>_std`` at the times ``t_s`` (estimate.npz):
    the newest estimate made at or before each time (NaN before the first), the std the
    newest one computed (stds are computed every 10th keyframe)."""
    t_s = np.asarray(t_s, dtype=float)
    if not history:
        return {}
    t_h = np.array([t for t, _ in history])
    idx = np.searchsorted(t_h, t_s, side="right") - 1
    out: dict[str, np.ndarray] = {}
    for name in history[-1][1]:
        val = np.array([h.get(name, (math.nan, math.nan))[0] for _, h in history])
        std = np.array([h.get(name, (math.nan, math.nan))[1] for _, h in history])
        # forward-fill the stds between the keyframes that computed one
        ok = np.isfinite(std)
        last = np.where(ok, np.arange(std.size), -1)
        np.maximum.accumulate(last, out=last)
        std = np.where(last >= 0, std[np.maximum(last, 0)], math.nan)
        out[f"calib_{name}"] = np.where(idx >= 0, val[np.maximum(idx, 0)], math.nan)
        out[f"calib_{name}_std"] = np.where(idx >= 0, std[np.maximum(idx, 0)], math.nan)
    return out
