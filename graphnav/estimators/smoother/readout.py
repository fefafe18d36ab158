"""The smoother's read-out: the newest estimate and its covariance, the smoothed
trajectory, the online calibration estimate and the metrics.json counters (a mixin
of :class:`graphnav.estimators.smoother.smoother.Smoother`, whose ``__init__`` holds the state;
"Covariance" in the docstring of graphnav/estimators/smoother/smoother.py).
"""

from __future__ import annotations

import contextlib
import math

import gtsam
import numpy as np

from graphnav.core.measurements import EstimatorMode, StateEstimate, wrap_angle
from graphnav.estimators.smoother import calibration as calibvars
from graphnav.estimators.smoother import factors
from graphnav.estimators.smoother.keys import bias_key, key_kind, pose_key, velocity_key

__all__ = ["ReadoutMixin"]


def _body_to_world(theta_rad: float) -> np.ndarray:
    """J = blockdiag(R(theta_rad), 1): a Pose2 tangent (body x, y, theta) to world axes."""
    c, s = math.cos(theta_rad), math.sin(theta_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


class ReadoutMixin:
    """:meth:`estimate`, :meth:`smoothed` and the extras that read the window."""

    # ------------------------------------------------------------------ protocol

    def estimate(self, t_s: float | None = None) -> StateEstimate:
        """Newest keyframe extrapolated with constant twist (the WNOA mean) to ``t_s``;
        its pose covariance grown over the interval dt (:meth:`_extrapolated_cov`)."""
        t_kf = self._kf_t[-1] if self._kf_t else (self._last_t or 0.0)
        t_default = self._last_t if self._last_t is not None else t_kf
        t = t_s if t_s is not None else t_default
        dt = max(t - t_kf, 0.0)
        pose = self._pose.expmap(self._twist * dt) if dt > 0 else self._pose  # X Exp(V dt)
        n = self._sp.covariance_every_n_keyframes
        if n and self._kf_t and (self._cov is None or len(self._kf_t) - self._cov_k >= n):
            # a known depth's variance is reported as 0: not computed
            try:
                self.newest_covariance(with_depth=self._depth_estimated)
            except RuntimeError:
                # GTSAM cannot marginalise this window (an indeterminate system: the slow
                # fuzz profile's absurd sequences): this keyframe's covariance is
                # unknown, NaN as when it is not computed; the estimate itself stands
                self._cov = (np.full((3, 3), np.nan), math.nan, np.full((3, 3), np.nan))
                self._cov_k = len(self._kf_t)
        if self._cov is not None and (n or self._cov_k == len(self._kf_t)):
            P, d_var, twist_cov = self._cov
            if dt > 0:
                P = self._extrapolated_cov(P, twist_cov, dt, pose.theta())
        else:
            P, d_var = np.full((3, 3), np.nan), math.nan
        recent = t - self._last_vision_t <= self._sp.vision_timeout_s
        mode = EstimatorMode.FULL if (recent and self._last_vision_ok) else EstimatorMode.REDUCED
        return StateEstimate(
            t_s=t,
            x_m=pose.x(),
            y_m=pose.y(),
            theta_rad=wrap_angle(pose.theta()),
            v_mps=float(self._twist[0]),
            omega_radps=float(self._twist[2]),
            gyro_bias_radps=self._bias,
            d_star_m=self._depth,
            P_pose=P,
            d_star_var_m2=d_var if self._depth_estimated else 0.0,
            mode=mode,
        )

    def _extrapolated_cov(
        self, P_world: np.ndarray, twist_cov: np.ndarray, dt_s: float, theta_rad: float
    ) -> np.ndarray:
        """The pose covariance [world x, y, theta] dt_s [s] after the newest keyframe, of
        X Exp(V dt): P + J (dt^2 Sigma_V + dt^3 / 3 diag(q)) J^T, Sigma_V the twist's
        marginal (body frame), q the motion prior's white-noise intensities (its
        pose-pose block, factors.motion_factor), J = blockdiag(R(theta_rad), 1). The
        pose-twist cross-covariance is left out (:meth:`newest_covariance` keeps the two
        diagonal blocks of its joint query); the start prior's pose and twist are
        independent, so there it is exact. A
        twist marginal that is not known (NaN) leaves P as it is."""
        if not np.all(np.isfinite(twist_cov)):
            return P_world
        grow = dt_s * dt_s * twist_cov + (dt_s**3 / 3.0) * np.diag(self._q_psd)
        J = _body_to_world(theta_rad)
        return P_world + J @ grow @ J.T

    def _best_estimate(self) -> gtsam.Values:
        """The window's fully back-substituted solution.

        iSAM2's ``calculateEstimate`` stops back-substitution where the update of a
        variable falls below the wildfire threshold (1e-3 by default), leaving older
        keyframes up to ~1e-3 stale; that is fine for the newest pose (control) but
        not for the smoothed trajectory, so evaluation values come from
        ``calculateBestEstimate`` (tests/estimators/test_linear_gaussian_backends.py: equal to a
        batch solution to 1e-12).
        """
        if isinstance(self._fls, gtsam.IncrementalFixedLagSmoother):
            return self._fls.getISAM2().calculateBestEstimate()
        return self._fls.calculateEstimate()

    def smoothed(self) -> list[StateEstimate]:
        """Every keyframe's final smoothed value (values kept as keys leave the window)."""
        live = self._best_estimate() if self._kf_t else gtsam.Values()

        def get(key: int):
            if key in self._final:
                return self._final[key]
            if key_kind(key) == "pose":
                return live.atPose2(key)
            return live.atVector(key)

        depth = self._depth
        if self._kf_t:
            depth = factors.d_star_from_variable(float(get(self._dkey)[0]))
        out = []
        for k, t in enumerate(self._kf_t):
            p = get(pose_key(k))
            tw = get(velocity_key(k))
            out.append(
                StateEstimate(
                    t_s=t,
                    x_m=p.x(),
                    y_m=p.y(),
                    theta_rad=wrap_angle(p.theta()),
                    v_mps=float(tw[0]),
                    omega_radps=float(tw[2]),
                    gyro_bias_radps=float(get(bias_key(k))[0]),
                    d_star_m=depth,
                    mode=self._kf_mode[k],
                )
            )
        return out

    # ------------------------------------------------------------------ extras

    def newest_covariance(self, with_depth: bool = True) -> tuple[np.ndarray, float]:
        """Marginal covariance of the newest pose (3x3, world-frame x, y, theta) and the
        depth variance [m^2] (NaN with ``with_depth`` false: one marginal query less).
        GTSAM's Pose2 marginal is in body-frame local coordinates;
        it is rotated to the world frame: P_w = J P J^T, J = blockdiag(R(theta), 1). The
        depth variable is l = log(1/d*) (factors.py): d* = exp(-l), so
        var(d*) = var(l) d*^2 (first order)."""
        if not self._kf_t:
            raise RuntimeError("smoother: no keyframe yet, no covariance")
        k = len(self._kf_t) - 1
        l_var = math.nan
        if isinstance(self._fls, gtsam.IncrementalFixedLagSmoother):
            # One joint query of (x_k, v_k): the Bayes tree is walked once, not twice
            # (about half the time of two marginalCovariance calls; the same blocks to
            # ~1e-15 relative: tests/estimators/smoother/test_smoother.py).
            x_k, v_k = pose_key(k), velocity_key(k)
            joint = self._fls.getISAM2().jointMarginalCovariance([x_k, v_k])
            P_local = joint.at(x_k, x_k)
            twist_cov = joint.at(v_k, v_k)
            if with_depth:
                l_var = float(self._fls.marginalCovariance(self._dkey)[0, 0])
        else:
            marg = gtsam.Marginals(self._fls.getFactors(), self._fls.calculateEstimate())
            P_local = marg.marginalCovariance(pose_key(k))
            twist_cov = np.asarray(marg.marginalCovariance(velocity_key(k)))
            if with_depth:
                l_var = float(marg.marginalCovariance(self._dkey)[0, 0])
        d_var = l_var * self._depth**2
        J = _body_to_world(self._pose.theta())
        P = J @ P_local @ J.T
        self._cov = (P, d_var, twist_cov)
        self._cov_k = len(self._kf_t)
        return P, d_var

    def calibration_estimate(self, with_std: bool = True) -> dict[str, tuple[float, float]]:
        """{parameter name (graphnav.core.calibration): (estimate, std)} of the online
        calibration variables (empty when none is on); std NaN if ``with_std`` is
        false or the marginal cannot be had."""
        if not (self._calib_keys or self._sp.calibration.vision_scale) or not self._kf_t:
            return {}
        vals = {key: np.asarray(self._fls.calculateEstimateVector(key)) for key in self._calib_keys}
        cov: dict[int, np.ndarray] = {}
        if with_std and isinstance(self._fls, gtsam.IncrementalFixedLagSmoother):
            for key in self._calib_keys:
                with contextlib.suppress(RuntimeError):
                    cov[key] = np.asarray(self._fls.marginalCovariance(key))
        out = calibvars.named_values(
            vals, cov, self._calib.gyro_scale, self._calib.mount_yaw_rad, self._calib.lever_arm_m
        )
        if self._sp.calibration.vision_scale:  # d* with the vision scale: d* = exp(-l)
            d = factors.d_star_from_variable(
                float(self._fls.calculateEstimateVector(self._dkey)[0])
            )
            std = float("nan")
            if with_std and isinstance(self._fls, gtsam.IncrementalFixedLagSmoother):
                with contextlib.suppress(RuntimeError):
                    std = math.sqrt(float(self._fls.marginalCovariance(self._dkey)[0, 0])) * d
            out["d_star_m"] = (d, std)
        return out

    def _record_calibration(self, t: float) -> None:
        """Append the calibration estimate (stds every 10th keyframe) to the history."""
        n = len(self._kf_t)
        self.calibration_history.append((t, self.calibration_estimate(with_std=n % 10 == 0)))

    def calibration_columns(self, t_s: np.ndarray) -> dict[str, np.ndarray]:
        """estimate.npz columns of the calibration history at the estimate times ``t_s``
        (:func:`graphnav.estimators.smoother.calibration.history_columns`)."""
        return calibvars.history_columns(self.calibration_history, t_s)

    def extra_metrics(self) -> dict:
        """metrics.json entries (graphnav/runtime/output.py): the final
        calibration ("online_calibration": {name: {"estimate", "std"}}; the truth and the
        calibrated copy are under "calibration"), late / out-of-order /
        rejected sample counters, the chi-square rejections per vision factor kind, the
        encoder gate ("gating": {"encoder": {"threshold_sigma", "tested", "rejected"}},
        the EKF's layout), the sensor model ("sensor_model", as the EKF's), the restarts
        after a gap ("gap_restarts") and the factorisation in use (the resets are
        ``resets``, which graphnav/runtime/output.py reports as smoother_resets)."""
        report = self.sensors.report()
        if self._message_counts is not None:
            report["message_variances"] = self._message_counts.counts
        k = self._sp.encoder_rejection_threshold
        out: dict = {
            "sensor_model": report,
            "gating": {"encoder": {"threshold_sigma": k, **self.encoder_gate}},
            "gap_restarts": self.gap_restarts,
            "smoother_factorization": self.factorization,
            "out_of_order_accepted": dict(self.out_of_order),
            "out_of_order_rejected": dict(self.rejected),
            "vision_rejected_chi2": dict(self.vision_rejected),
            "late_vision_attached": self.vision_attached,
        }
        if self._keep_anchors:
            out["revisits"] = {**self.revisits, "anchors_kept": len(self._kept_anchors)}
        est = self.calibration_estimate()
        if est:
            out["online_calibration"] = {
                n: {"estimate": v, "std": sd} for n, (v, sd) in est.items()
            }
        return out
