"""A new keyframe's variables and odometry factors: the start-up priors, motion,
bias random walk, lateral velocity, encoder and gyro factors, in their calibrated
forms when [estimator.smoother.calibration] asks, with the sensor model's figures and
fusion masks, the samples' own variances (noise_from = "message") and the encoder
gate (a mixin of
:class:`graphnav.estimators.smoother.smoother.Smoother`, whose ``__init__`` holds the state; the
factor maths is in :mod:`graphnav.estimators.smoother.factors` and
:mod:`graphnav.estimators.smoother.calibration`).
"""

from __future__ import annotations

import math

import gtsam
import numpy as np

from graphnav.core.measurements import EncoderSample, GyroSample
from graphnav.estimators import zupt
from graphnav.estimators.noise import encoder_stds, message_var
from graphnav.estimators.smoother import aggregate, factors
from graphnav.estimators.smoother import calibration as calibvars
from graphnav.estimators.smoother.calibration import AXLE_TRACK, GYRO_SCALE, WHEEL_RADII
from graphnav.estimators.smoother.keys import bias_key, pose_key, velocity_key

__all__ = ["SAME_TIME_S", "KeyframeMixin"]

SAME_TIME_S = 1e-9


def _split_at(pending: list, t_max_s: float) -> tuple[list, list]:
    """(the samples of ``pending`` stamped at or before ``t_max_s``, the others), each
    in their order; ``pending`` itself when all are (the usual case, one scan)."""
    if all(x.t_s <= t_max_s for x in pending):
        return pending, []
    return [x for x in pending if x.t_s <= t_max_s], [x for x in pending if x.t_s > t_max_s]


class KeyframeMixin:
    """:meth:`_new_keyframe` (called by Smoother's :meth:`_update`)."""

    def _new_keyframe(
        self,
        t: float,
        k: int,
        graph: gtsam.NonlinearFactorGraph,
        values: gtsam.Values,
        stamps: dict[int, float],
    ) -> None:
        xk, vk, bk = pose_key(k), velocity_key(k), bias_key(k)
        sp = self._sp
        t_prev = self._kf_t[-1] if k > 0 else t
        vk_prev = velocity_key(k - 1) if k > 0 else None
        # The pending odometry up to t (all of it unless a late vision sample makes this
        # keyframe before the newest encoder / gyro samples: those stay pending).
        enc, rest_enc = _split_at(self._pending_enc, t + SAME_TIME_S)
        gyro, rest_gyro = _split_at(self._pending_gyro, t + SAME_TIME_S)
        m = self.sensors
        fuse_v, fuse_omega = m.encoder.fuse_v, m.encoder.fuse_omega
        gyro = gyro if m.gyro.fuse else []
        enc_sig = [self._encoder_sigmas(s) for s in enc]
        if enc and k > 0 and sp.encoder_rejection_threshold is not None:
            enc, enc_sig = self._gate_encoders(enc, enc_sig, t_prev, k)
        # The initial twist, in floats (the same operations as on arrays), from the
        # fused fields only.
        v0, vy0, omega0 = self._twist.tolist()
        v, omega = v0, omega0
        if enc and fuse_v:
            v = aggregate.mean([s.v_mps for s in enc])
        if enc and fuse_omega:
            omega = aggregate.mean([s.omega_radps for s in enc])
        elif gyro:
            omega = aggregate.mean([g.omega_radps for g in gyro]) - self._bias
        twist = np.array([v, 0.0, omega])
        if k == 0:
            pose = gtsam.Pose2()
            model = factors.gaussian([sp.initial_pose_std_m] * 2 + [sp.initial_pose_std_rad])
            self._add(graph, gtsam.PriorFactorPose2(xk, pose, model), "prior")
            vmodel = factors.gaussian(
                [sp.initial_velocity_std_mps, 1.0, sp.initial_omega_std_radps]
            )
            self._add(graph, gtsam.PriorFactorVector(vk, np.zeros(3), vmodel), "prior")
            bmodel = factors.gaussian([self._bias_prior_std])
            self._add(graph, gtsam.PriorFactorVector(bk, np.zeros(1), bmodel), "prior")
            # The depth variable is l = log(1/d*) (factors.py): the configured prior on
            # d* (mean d0, std s) becomes l ~ N(-log d0, s/d0), its first-order image.
            d0, dstd = self._depth_prior
            l0 = np.array([factors.depth_variable(d0)])
            dmodel = factors.gaussian([dstd / d0])
            self._add(graph, gtsam.PriorFactorVector(self._dkey, l0, dmodel), "prior")
            values.insert(self._dkey, l0)
            for prior in self._calib_priors.values():
                self._add(graph, prior.factor(), "prior")
                values.insert(prior.key, prior.mean)
            bias0 = 0.0
        else:
            dt = t - t_prev
            # 0.5 (V_{k-1} + V_k) dt elementwise, as on the arrays (V_k's v_y is 0.0)
            mid = [0.5 * (v0 + v) * dt, 0.5 * (vy0 + 0.0) * dt, 0.5 * (omega0 + omega) * dt]
            pose = self._pose.expmap(np.array(mid))  # = compose(Expmap(mid)), one call
            xp, vp, bp = pose_key(k - 1), vk_prev, bias_key(k - 1)
            motion = factors.motion_factor(xp, vp, t_prev, xk, vk, t, self._q_psd)
            self._add(graph, motion, "motion", (xp, vp, xk, vk))
            bias_rw = factors.bias_random_walk_factor(bp, bk, dt, self._q_bias)
            self._add(graph, bias_rw, "motion", (bp, bk))
            bias0 = self._bias
        # one zero linearisation point for the keyframe's linear factors
        lin_dims = {vk: 3, bk: 1} if vk_prev is None else {vk_prev: 3, vk: 3, bk: 1}
        lin = factors.zero_point(lin_dims)
        lateral = factors.lateral_velocity_factor(vk, sp.lateral_velocity_std_mps, lin)
        self._add(graph, lateral, "prior", (vk,))
        odo_calib = WHEEL_RADII in self._calib_priors or AXLE_TRACK in self._calib_priors
        at_stamp = self.sensors.encoder_twist_at_stamp
        w = [
            factors.interpolation_weight(aggregate.encoder_time_s(s, at_stamp), t_prev, t)
            for s in enc
        ]
        if enc and odo_calib:
            c = self._calib
            radii = (c.wheel_radius_left_m, c.wheel_radius_right_m)
            sig = enc_sig
            f = calibvars.encoder_calibration_factor(
                vk_prev,
                vk,
                w,
                [calibvars.wheel_rates(s.v_mps, s.omega_radps, radii, c.axle_track_m) for s in enc],
                [x[0] for x in sig],
                [x[1] for x in sig],
                WHEEL_RADII if WHEEL_RADII in self._calib_priors else None,
                AXLE_TRACK if AXLE_TRACK in self._calib_priors else None,
                radii,
                c.axle_track_m,
            )
            self._add(graph, f, "encoder")
        elif enc:
            sig = enc_sig
            f = factors.encoder_factor(
                vk_prev,
                vk,
                w,
                [s.v_mps for s in enc],
                [s.omega_radps for s in enc],
                [x[0] for x in sig],
                [x[1] for x in sig],
                lin,
                (fuse_v, fuse_omega),
            )
            self._add(graph, f, "encoder", (vk,) if vk_prev is None else (vk_prev, vk))
        if gyro:
            w = [factors.interpolation_weight(g.t_s, t_prev, t) for g in gyro]
            z = [g.omega_radps for g in gyro]
            if GYRO_SCALE in self._calib_priors:
                f = calibvars.gyro_scale_factor(vk_prev, vk, bk, GYRO_SCALE, w, z, self._gyro_sigma)
                self._add(graph, f, "gyro")
            else:
                sigma = self._gyro_sigmas(gyro) if m.per_sample else self._gyro_sigma
                if self._bias_observable(t):
                    f = factors.gyro_factor(vk_prev, vk, bk, w, z, sigma, lin)
                    keys = (vk, bk) if vk_prev is None else (vk_prev, vk, bk)
                else:  # the bias held at its estimate: omega = omega_g - b
                    zb = [zi - self._bias for zi in z]
                    f = factors.gyro_factor(vk_prev, vk, None, w, zb, sigma, lin)
                    keys = (vk,) if vk_prev is None else (vk_prev, vk)
                self._add(graph, f, "gyro", keys)
        self._pending_enc = rest_enc
        self._pending_gyro = rest_gyro
        values.insert(xk, pose)
        values.insert(vk, twist)
        values.insert(bk, np.array([bias0]))
        chunk = sp.marginalize_every_s
        stamp = math.ceil(t / chunk - 1e-9) * chunk if chunk > 0 else t
        for key in (xk, vk, bk):
            stamps[key] = stamp
        self._kf_t.append(t)

    def _bias_observable(self, t: float) -> bool:
        """Whether a sensor besides the gyro measures omega by keyframe time ``t``: the
        encoder's omega or absolute yaw fused, a fused vision sample received, or a
        zero-velocity update made (at ``t`` or before). Otherwise omega and the bias
        are separated by the priors only, and the gyro factor holds the bias at its
        estimate (docs/design/estimators.md "The bias without a second rate sensor")."""
        m = self.sensors
        vision = m.vision.fuse_velocity or m.vision.fuse_pose
        zupt_seen = self._zupt.enabled and (
            self.zupt_updates > 0 or zupt.at_standstill(self._standstill, t, self._zupt)
        )
        return (
            m.encoder.fuse_omega
            or self._orient.enabled
            or zupt_seen
            or (vision and self._last_vision_t > -math.inf)
        )

    def _encoder_sigmas(self, s: EncoderSample) -> tuple[float, float]:
        """(sigma_v, sigma_omega) of an encoder sample: (16), aggregate.encoder_sigmas,
        with every field fused and no own variances; else
        graphnav.estimators.noise.encoder_stds (the EKF's)."""
        m = self.sensors
        if not m.per_sample and m.encoder.fuse_v and m.encoder.fuse_omega:
            return aggregate.encoder_sigmas(s, *self._enc)
        return encoder_stds(m, s)

    def _gyro_sigmas(self, gyro: list[GyroSample]) -> list[float]:
        """Each gyro sample's own std where it gives one (noise_from = "message"), else
        the model's, both with the smoother's 1e-4 rad/s floor (smoother.py)."""
        floor = self.sensors.message_var_floor
        out = []
        for g in gyro:
            var = message_var(g.omega_var_rad2ps2, floor)
            out.append(self._gyro_sigma if var is None else max(math.sqrt(var), 1e-4))
        return out

    def _gate_encoders(
        self, enc: list[EncoderSample], sig: list[tuple[float, float]], t_prev: float, k: int
    ) -> tuple[list[EncoderSample], list[tuple[float, float]]]:
        """The encoder samples (and their stds) that pass [estimator.smoother]
        encoder_rejection_threshold k [sigma]: y = z - V_{k-1} over the fused fields,
        S = P_V (the newest keyframe's twist marginal) + q dt + R, the EKF's innovation
        test with the constant-twist prediction; d = sqrt(y' S^-1 y) > k: not added,
        counted in ``encoder_gate``."""
        m = self.sensors
        idx = [i for i, on in ((0, m.encoder.fuse_v), (2, m.encoder.fuse_omega)) if on]
        try:  # iSAM2's marginal; none for the batch smoother (prediction + R only)
            P_v = np.asarray(self._fls.marginalCovariance(velocity_key(k - 1)))[np.ix_(idx, idx)]
        except (AttributeError, RuntimeError):
            P_v = np.zeros((len(idx), len(idx)))
        pred = self._twist[idx]
        q = self._q_psd[idx]
        k2 = self._sp.encoder_rejection_threshold**2
        keep, keep_sig = [], []
        for s, (sv, sw) in zip(enc, sig, strict=True):
            dt = max(aggregate.encoder_time_s(s, self.sensors.encoder_twist_at_stamp) - t_prev, 0.0)
            z = np.array([s.v_mps, 0.0, s.omega_radps])[idx]
            r = np.array([sv * sv, 0.0, sw * sw])[idx]
            y = z - pred  # y = z - h(x)
            S = P_v + np.diag(q * dt + r)  # S = H P H' + R
            self.encoder_gate["tested"] += 1
            if float(y @ np.linalg.solve(S, y)) > k2:
                self.encoder_gate["rejected"] += 1
                continue
            keep.append(s)
            keep_sig.append((sv, sw))
        return keep, keep_sig
