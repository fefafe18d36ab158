"""The sliding-window smoother back-end (ARCHITECTURE.md "The smoother, in words").

A stateful wrapper over a GTSAM fixed-lag smoother (incremental, or batch with
``kind = "batch"``). Per keyframe k: pose x_k (Pose2), body twist v_k = [v_x, v_y,
omega] (robot frame), gyro bias b_k; one depth variable d0 = log(1/d*) (factors.py).
Factors, with the sensor model's figures (graphnav.estimators.noise) and fusion masks:
motion (white noise on acceleration, the Q of (15a), erratum 6) with a lateral-velocity
prior ((1a)-(1c)); bias random walk; encoders (16) and gyro (erratum 8) per sample;
continuous homography on (v_k, d0); discrete homography on (x_anchor, x_k, d0); chain
links, revisits; priors on x_0 and d0 (the calibrated d*).

Keyframes: one per vision sample; without vision, one per 1 / keyframe_rate_hz.
REDUCED mode: no vision factors. The window is factorised by QR, well conditioned
without vision at any length; a failed update re-seeds the window from its marginals
(``resets``, the last resort) and a gap longer than max_gap_s restarts it
(``gap_restarts``): reseed.py, docs/design/smoother_conditioning.md.

Mixins by concept: intake.py (feed, stamp offsets, late samples), keyframe.py,
vision_factors.py, readout.py (estimate, smoothed, covariances, metrics), absolute.py
(absolute yaw, ZUPT); this module keeps the state, the update and the window reset.
Design: docs/design/estimators.md "The smoother".
"""

from __future__ import annotations

import math
import time
from typing import TYPE_CHECKING

import gtsam
import numpy as np

from graphnav.core.calibration import Calibration, default_calibration, vision_time_offset_s
from graphnav.core.errors import EstimatorError
from graphnav.core.measurements import (
    EncoderSample,
    EstimatorMode,
    GyroSample,
    LateVisionCounter,
    VisionSample,
)
from graphnav.estimators.noise import MessageCounts, SensorModel, resolve_sensor_model
from graphnav.estimators.reorder import ReorderBuffer
from graphnav.estimators.smoother import calibration as calibvars
from graphnav.estimators.smoother import factors, reseed, samples, snapshot
from graphnav.estimators.smoother.absolute import AbsoluteMixin
from graphnav.estimators.smoother.calibration import LEVER_ARM, MOUNT_YAW, TIME_OFFSET
from graphnav.estimators.smoother.intake import IntakeMixin
from graphnav.estimators.smoother.keyframe import KeyframeMixin
from graphnav.estimators.smoother.keys import (
    bias_key,
    depth_key,
    key_index,
    key_kind,
    pose_key,
    velocity_key,
)
from graphnav.estimators.smoother.readout import ReadoutMixin
from graphnav.estimators.smoother.vision_factors import VisionFactorsMixin

if TYPE_CHECKING:
    from graphnav.config import Config

__all__ = ["Smoother", "SmootherError"]


def _relinearize_thresholds(threshold: float) -> gtsam.ISAM2ThresholdMap:
    """iSAM2's per-variable thresholds: ``threshold`` on the poses (x) and the depth (d),
    none (infinite) on the twists (v) and the gyro biases (b). Only for a window whose
    every factor is linear in the twists and biases for fixed poses (see
    :meth:`Smoother._linear_in_twist`): relinearising them then leaves each factor's
    value and its twist and bias Jacobians as they are (up to rounding); it refreshes
    only the WNOA factor's pose Jacobian, whose J_r^-1(xi) V_k term is bilinear (a
    second-order change). Every key character of such a window is in the map (GTSAM
    requires it)."""
    out = gtsam.ISAM2ThresholdMap()
    for char, dim, value in (("x", 3, threshold), ("d", 1, threshold)):
        out.insert((char, np.full(dim, value)))
    for char, dim in (("v", 3), ("b", 1)):
        out.insert((char, np.full(dim, math.inf)))
    return out


def _new_fixed_lag_smoother(
    sp, factorization: str, linear_in_twist: bool = False
) -> gtsam.FixedLagSmoother:
    """An empty GTSAM fixed-lag smoother for the [estimator.smoother] settings ``sp``,
    factorising by ``factorization`` ("qr" or "cholesky"); with ``linear_in_twist``
    (incremental only) the twists and biases are not relinearised
    (:func:`_relinearize_thresholds`)."""
    if sp.kind == "incremental":
        isam = gtsam.ISAM2Params()
        th = sp.relinearize_threshold
        isam.setRelinearizeThreshold(_relinearize_thresholds(th) if linear_in_twist else th)
        isam.relinearizeSkip = sp.relinearize_skip
        isam.findUnusedFactorSlots = True
        isam.setFactorization(factorization.upper())
        if sp.optimizer == "dogleg":
            isam.setOptimizationParams(gtsam.ISAM2DoglegParams())
        return gtsam.IncrementalFixedLagSmoother(sp.lag_s, isam)
    lm = gtsam.LevenbergMarquardtParams()
    lm.setLinearSolverType(f"MULTIFRONTAL_{factorization.upper()}")
    return gtsam.BatchFixedLagSmoother(sp.lag_s, lm)


def _first_lines(exc: Exception, n: int = 2) -> str:
    """The first ``n`` non-empty lines of a (multi-line GTSAM) message, on one line."""
    lines = [x.strip() for x in str(exc).splitlines() if x.strip()]
    return " ".join(lines[:n])


class SmootherError(EstimatorError):
    """GTSAM could not solve the window even after re-initialising it (one-line message)."""


class Smoother(AbsoluteMixin, IntakeMixin, ReadoutMixin, KeyframeMixin, VisionFactorsMixin):
    """GTSAM fixed-lag smoother implementing the Estimator protocol.

    Attributes: ``last_update_latency_s`` wall time of the last keyframe update
    (factor building + smoother update + bookkeeping) [s]; ``update_latencies_s`` all
    of them; ``update_cpu_s`` this thread's CPU time of each [s] (GTSAM runs the update
    in the calling thread).
    """

    name = "smoother"

    def __init__(
        self, cfg: Config, calibration: Calibration | None = None, model: SensorModel | None = None
    ) -> None:
        sp = cfg.estimator.smoother
        calib = default_calibration(cfg) if calibration is None else calibration
        self._d_star_known_m = calib.d_star_m  # the calibrated d*, when "known"
        self._sp = sp
        self._cfg = cfg
        # The sensor model (figures, sources, masks), the EKF's (registry.py).
        self.sensors = m = resolve_sensor_model(cfg) if model is None else model
        enc = m.encoder
        self._enc = (enc.delta_v, enc.delta_omega, enc.v_std_floor_mps, enc.omega_std_floor_radps)
        # A zero-noise gyro config (an error-budget variant) would make the gyro factor
        # singular: floor 1e-4 rad/s, below any real gyro's quantisation (the EKF's 1e-6
        # is too small for iSAM2; docs/results/estimators.md "Gyro noise floor").
        self._gyro_sigma = max(m.gyro.std_radps, 1e-4)
        self._q_bias = m.gyro.bias_rw_q  # the gyro's figure, as the EKF's Q
        prior = m.gyro.bias_prior_std_radps
        self._bias_prior_std = sp.initial_bias_std_radps if prior is None else prior
        self._message_counts = MessageCounts() if m.per_sample else None
        # [estimator.smoother] encoder_rejection_threshold (keyframe.py): tested, rejected
        self.encoder_gate = {"tested": 0, "rejected": 0}
        ekf = cfg.estimator.ekf
        self._q_psd = np.array([ekf.q_v, sp.q_lateral, ekf.q_omega])
        self._vis = vis = m.vision
        kern, k = sp.robust_kernel, sp.robust_k
        self._m_discrete = factors.robustify(
            factors.gaussian([vis.sigma_xy_d_over_d, vis.sigma_xy_d_over_d, vis.sigma_theta_d_rad]),
            kern,
            k,
        )
        self._m_continuous = factors.robustify(
            factors.gaussian([vis.sigma_omega_c_radps, vis.sigma_v_c_over_d_per_s]), kern, k
        )
        depth = cfg.estimator.depth
        self._depth_estimated = depth.estimate
        if depth.estimate:
            self._depth_prior = (depth.initial_m, depth.initial_std_m)
        elif sp.calibration.vision_scale:
            c = cfg.calibration
            focal_m = self._d_star_known_m * 0.5 * (c.fx_rel_std + c.fy_rel_std)
            self._depth_prior = (self._d_star_known_m, math.hypot(c.d_star_std_m, focal_m))
        else:
            self._depth_prior = (self._d_star_known_m, sp.known_depth_std_m)
        # Known depth: GTSAM built-in vision factors with d* fixed (factors.py), unless
        # the vision scale is estimated ([estimator.smoother.calibration] vision_scale).
        self._builtin = (
            not depth.estimate
            and sp.known_depth_builtin_factors
            and not sp.calibration.vision_scale
        )
        self._vision_gap_s = 1.5 / cfg.sensors.camera.rate_hz
        # "midpoint": a frame's twist applies half a frame period before it
        # (graphnav/config/smoother.py vision_velocity_time)
        self._velocity_back_s = (
            0.5 / cfg.sensors.camera.rate_hz if sp.vision_velocity_time == "midpoint" else 0.0
        )
        self._kf_period_s = 1.0 / sp.keyframe_rate_hz

        # the configured factorisation; "qr" after a window reset (_reset_window)
        self.factorization = sp.factorization
        self.resets = 0  # window re-initialisations after a GTSAM failure (_reset_window)
        self.gap_restarts = 0  # window restarts after a gap (_restart_after_gap)

        self._dkey = depth_key(0)
        self._last_t: float | None = None
        self.late_vision = LateVisionCounter()
        self._t_now = -math.inf  # largest smoother timestamp so far
        self._pending_enc: list[EncoderSample] = []
        self._pending_gyro: list[GyroSample] = []
        self._kf_t: list[float] = []  # time of every keyframe ever made
        self._kf_mode: list[EstimatorMode] = []
        self._stamps: dict[int, float] = {}  # live keys -> smoother timestamp (mirror)
        self._stamp_floor = math.inf  # <= every stamp in self._stamps (_leaving)
        self._final: dict[int, object] = {}  # values of keys that left the window
        # (factor keys, factor class name) -> the types of the factors added with them
        self._registry: dict[tuple[tuple[int, ...], str], list[str]] = {}
        self._anchor_id: int | None = None
        self._anchor_key: int | None = None  # None: chained-pose fallback
        # World pose of the current set's anchor (x/d*, y/d*, theta); None after a
        # pose-invalid vision sample (the next set's world pose is then a re-seed).
        self._set_world: tuple[float, float, float] | None = None
        self._anchor_id_first: int | None = None  # anchor_id of the first feature set
        # Anchor keyframes whose time is not their anchor image's (a late sample that
        # opened its set was attached to an existing keyframe): key -> B = T(t_image)^-1
        # T(t_keyframe) (x/d*, y/d*, theta); see :meth:`_from_anchor_keyframe`.
        self._anchor_shift: dict[int, tuple[float, float, float]] = {}
        # Revisits: every anchor's pose key by anchor_id, kept in the window.
        self._keep_anchors = cfg.vision.revisit.enabled
        self._kept_anchors: dict[int, int] = {}
        self.revisits = {"added": 0, "old_anchor_not_kept": 0}
        self._last_vision_t = -math.inf
        self._last_vision_ok = False
        # Newest keyframe estimate: Pose2, twist (3,), bias, depth.
        self._pose = gtsam.Pose2()
        self._twist = np.zeros(3)
        self._bias = 0.0
        self._depth = self._depth_prior[0]
        # newest keyframe's pose covariance (world), depth variance, twist covariance
        self._cov: tuple[np.ndarray, float, np.ndarray] | None = None
        self._cov_k = 0  # number of keyframes when self._cov was computed
        self.last_update_latency_s = float("nan")
        self.update_latencies_s: list[float] = []
        self.update_cpu_s: list[float] = []
        # Online calibration, late / out-of-order samples, gating.
        self._calib = calib
        self._calib_priors = calibvars.priors(cfg, calib)
        self._fls: gtsam.FixedLagSmoother = _new_fixed_lag_smoother(
            sp, self.factorization, self._linear_in_twist()
        )
        self._calib_keys = list(self._calib_priors)
        # the camera-mount variables the pose factors carry (yaw key, lever key; None = off)
        self._mount_keys = tuple(
            key if key in self._calib_priors else None for key in (MOUNT_YAW, LEVER_ARM)
        )
        sw = sp.calibration
        # Time offsets: with t_d estimated, the smoother's clock is the capture clock:
        # every stream's stamps move back by its calibrated offset (calibration.py), a
        # vision sample's by [estimator] vision_time_before_frame_end_s more (the image's
        # mid-exposure). The t_d variable stays the frame-end offset: a keyframe made at
        # stamp - t_d,cal - that time is the image's time when t_d = t_d,cal, and the
        # offset factors extrapolate by t_d - t_d,cal from there, as before.
        self._stamp_offsets = (
            {
                VisionSample: vision_time_offset_s(
                    calib, cfg.estimator.vision_time_before_frame_end_s
                ),
                EncoderSample: calib.encoder_time_offset_s,
                GyroSample: calib.gyro_time_offset_s,
            }
            if sw.time_offset or sw.stamp_offsets
            else {}
        )
        # odometry streams with different offsets: fed in capture-time order (reorder.py)
        spread = abs(calib.encoder_time_offset_s - calib.gyro_time_offset_s)
        self._reorder = ReorderBuffer(spread) if self._stamp_offsets and spread > 0.0 else None
        self._last_vision_arrival_t = -math.inf  # newest time when a vision sample came
        self._held: list[VisionSample] = []  # vision held for the odometry (stamp_offsets)
        self._odometry_newest: dict[str, float] = {}  # newest time per odometry stream
        self.out_of_order: dict[str, int] = {}  # accepted late samples by stream
        self.rejected: dict[str, int] = {}  # rejected samples by reason
        self.vision_rejected: dict[str, int] = {}  # chi-square rejections by factor kind
        self.vision_attached = 0  # late vision samples attached to an existing keyframe
        # (t_s, {name: (value, std)}) after keyframe updates (calibration on)
        self.calibration_history: list[tuple[float, dict[str, tuple[float, float]]]] = []
        self._absolute_init(cfg)  # absolute yaw and ZUPT (absolute.py)

    # ------------------------------------------------------------------ extras

    @property
    def fixed_lag_smoother(self) -> gtsam.FixedLagSmoother:
        """The underlying GTSAM smoother (for inspection and tests; do not update it)."""
        return self._fls

    @property
    def pending_samples(self) -> int:
        """Encoder + gyro samples received since the newest keyframe (not yet in the graph)."""
        return len(self._pending_enc) + len(self._pending_gyro)

    def graph_snapshot(self) -> tuple[list[tuple[str, str, float]], list[tuple[str, list[str]]]]:
        """The current window as (nodes, edges) for the Rerun factor-graph view; see
        :func:`graphnav.estimators.smoother.snapshot.graph_snapshot`."""
        return snapshot.graph_snapshot(
            self._fls.getFactors(), self._stamps, self._kf_t, self._registry
        )

    # ------------------------------------------------------------------ internals

    def _linear_in_twist(self) -> bool:
        """Whether every factor this window can hold is linear in the twists and the
        gyro biases for fixed poses, so that they need no relinearisation
        (:func:`_relinearize_thresholds`): the known-depth built-in vision factors
        without a robust kernel (a robust weight moves with the twist residual) and no
        online calibration variable (their factors multiply a twist by one). The
        odometry, lateral, bias, yaw and zero-velocity factors and the marginals are
        linear in both; the WNOA factor's errors are linear in both twists for fixed
        poses."""
        return self._builtin and self._sp.robust_kernel == "none" and not self._calib_priors

    def _add(
        self,
        graph: gtsam.NonlinearFactorGraph,
        factor,
        kind: str,
        keys: tuple[int, ...] | None = None,
    ) -> None:
        """Add ``factor`` to ``graph`` and register its ``kind`` for graph_snapshot.
        ``keys``: the factor's keys in its order, when the caller built it from them
        (saves the ``factor.keys()`` call of GTSAM)."""
        graph.add(factor)
        ident = (tuple(factor.keys()) if keys is None else keys, type(factor).__name__)
        self._registry.setdefault(ident, []).append(kind)

    def _update(
        self, t: float, k: int | None, vision: VisionSample | None, k_target: int | None = None
    ) -> None:
        """Make keyframe ``k`` at ``t`` (k None: add vision factors to keyframe
        ``k_target``, default the newest one)."""
        t0 = time.perf_counter()
        c0 = time.thread_time()
        graph = gtsam.NonlinearFactorGraph()
        values = gtsam.Values()
        stamps: dict[int, float] = {}
        if k is not None:
            self._new_keyframe(t, k, graph, values, stamps)
            mode = EstimatorMode.REDUCED
            self._kf_mode.append(mode)
        k_cur = len(self._kf_t) - 1 if k_target is None else k_target
        if vision is not None and k is None:
            dt_back = t - self._kf_t[k_cur]
            twist = (
                self._twist
                if k_cur == len(self._kf_t) - 1
                else np.asarray(self._fls.calculateEstimateVector(velocity_key(k_cur)))
            )
            vision = samples.shift_to_keyframe(vision, dt_back, twist, self._depth)
        if vision is not None and self._vision_factors(vision, k_cur, graph, values):
            self._kf_mode[k_cur] = EstimatorMode.FULL
        # Re-stamp what must stay: depth, the tracked anchor, and (if a gap longer than
        # the lag occurred) the previous keyframe that the new factors still touch.
        # The smoother's "now" is its largest timestamp (FixedLagSmoother).
        now = max([self._t_now, t, *stamps.values()])
        self._t_now = now
        cutoff = now - self._sp.lag_s
        stamps[self._dkey] = now
        for key in self._calib_keys:  # never marginalised (calibration.py)
            stamps[key] = now
        for key in self._kept_anchors.values():  # revisits: the anchors stay
            if key in self._stamps or key in stamps:
                stamps[key] = now
        if self._anchor_key is not None:
            stamps[self._anchor_key] = now
            if TIME_OFFSET in self._calib_priors:  # the offset factors use V_anchor
                v_anchor = velocity_key(key_index(self._anchor_key))
                if v_anchor in self._stamps or v_anchor in stamps:
                    stamps[v_anchor] = now
        if k is not None and k > 0:
            for key in (pose_key(k - 1), velocity_key(k - 1), bias_key(k - 1)):
                if self._stamps.get(key, now) < cutoff:
                    stamps[key] = now
        self._stamps.update(stamps)
        self._stamp_floor = min(self._stamp_floor, *stamps.values())
        # Keys that this update will marginalise (FixedLagSmoother: stamp < now - lag):
        # keep their last smoothed value.
        leaving = self._leaving(cutoff)
        if leaving:
            best = self._best_estimate()
            for key in leaving:
                self._final[key] = (
                    best.atPose2(key) if key_kind(key) == "pose" else best.atVector(key)
                )
                del self._stamps[key]
        try:
            self._fls.update(graph, values, stamps)
        except RuntimeError as exc:
            self._reset_window(t, k, graph, values, stamps, exc)
        k_new = len(self._kf_t) - 1
        self._pose = self._fls.calculateEstimatePose2(pose_key(k_new))
        self._twist = np.asarray(self._fls.calculateEstimateVector(velocity_key(k_new)))
        self._bias = float(self._fls.calculateEstimateVector(bias_key(k_new))[0])
        self._depth = factors.d_star_from_variable(
            float(self._fls.calculateEstimateVector(self._dkey)[0])
        )
        if (self._calib_keys or self._sp.calibration.vision_scale) and k is not None:
            self._record_calibration(t)
        if leaving and len(self._registry) > 4000:
            self._registry = {
                ident: v
                for ident, v in self._registry.items()
                if all(x in self._stamps for x in ident[0])
            }
        self.last_update_latency_s = time.perf_counter() - t0
        self.update_latencies_s.append(self.last_update_latency_s)
        self.update_cpu_s.append(time.thread_time() - c0)

    def _leaving(self, cutoff: float) -> list[int]:
        """The live keys stamped before ``cutoff``, in ``self._stamps`` order. Stamps
        only grow (re-stamping) and keyframes are stamped in ``marginalize_every_s``
        chunks, so most updates have none: the window is scanned only when its lowest
        stamp, kept as ``self._stamp_floor``, is below the cutoff."""
        if self._stamp_floor >= cutoff:
            return []
        leaving = [key for key, st in self._stamps.items() if st < cutoff]
        self._stamp_floor = min(
            (st for st in self._stamps.values() if st >= cutoff), default=math.inf
        )
        return leaving

    def _reset_window(
        self,
        t: float,
        k: int | None,
        graph: gtsam.NonlinearFactorGraph,
        values: gtsam.Values,
        stamps: dict[int, float],
        exc: RuntimeError,
    ) -> None:
        """Recover from a failed GTSAM update, the last resort (the QR factorisation
        makes it rare: docs/design/smoother_conditioning.md): a fresh window of the last
        good keyframe j seeded from the old window's marginals (:meth:`_seed_window`),
        factorised by QR from then on, then the failed update's factors on that window;
        factors on keys that left (the
        feature set's anchor) are dropped, and the current set continues in the
        chained-pose fallback. Counted in ``resets`` (metrics ``smoother_resets``).
        Raises SmootherError (one line) if the fresh window fails too.
        """
        where = f"smoother: GTSAM update at t={t:.6f} s failed"
        j = len(self._kf_t) - (2 if k is not None else 1)
        if j < 0:
            raise SmootherError(f"{where}: {_first_lines(exc)}") from exc
        try:
            best = self._fls.calculateEstimate()
            fresh, fresh_values = self._seed_window(j, self._fls.getFactors(), best, graph, values)
        except (RuntimeError, ValueError, np.linalg.LinAlgError) as exc2:
            raise SmootherError(f"{where}: {_first_lines(exc)}; {_first_lines(exc2)}") from exc
        known = set(fresh_values.keys()) | set(values.keys())
        for i in range(graph.size()):
            f = graph.at(i)
            f_keys = f.keys()  # a GTSAM KeyVector
            if all(key in known for key in f_keys):
                fresh.add(f)
        fresh_values.insert(values)
        self._stamps.update({key: st for key, st in stamps.items() if key in known})
        self._stamp_floor = min(self._stamps.values())
        if self._anchor_key not in known:
            self._anchor_key = None
        # The honest marginal seeds a window that Cholesky could not factorise (a fresh
        # window on test1.bag failed again): QR from here on.
        self.factorization = "qr"
        self._fls = _new_fixed_lag_smoother(self._sp, self.factorization, self._linear_in_twist())
        self.resets += 1
        try:
            self._fls.update(fresh, fresh_values, dict(self._stamps))
        except RuntimeError as exc2:
            raise SmootherError(
                f"{where}, and again after a window reset: {_first_lines(exc2)}"
            ) from exc

    def _seed_window(
        self,
        j: int,
        source: gtsam.NonlinearFactorGraph,
        best: gtsam.Values,
        new_factors: gtsam.NonlinearFactorGraph,
        new_values: gtsam.Values,
    ) -> tuple[gtsam.NonlinearFactorGraph, gtsam.Values]:
        """The priors of a fresh window whose only keyframe is j: its pose, twist and
        bias at their values in ``best`` with their joint marginal in ``source`` (the
        old window's factors at ``best``, without a failed update's ``new_factors``;
        reseed.marginal_prior), the depth and each calibration variable at its value
        with its own marginal. Every live key's value in ``best`` (not in ``new_values``)
        is kept for ``smoothed()``; the window's stamps become the kept keys at the
        smoother's "now". Returns (priors, values)."""
        state = (pose_key(j), velocity_key(j), bias_key(j))
        others = [self._dkey, *self._calib_keys]
        R = reseed.sqrt_information(source, best, [*others, *state], new_factors)
        cov = reseed.covariance_from_sqrt_information(R)
        for key in self._stamps:  # includes this update's new keys: not in the old window
            if best.exists(key) and not new_values.exists(key):
                kind = key_kind(key)
                self._final[key] = best.atPose2(key) if kind == "pose" else best.atVector(key)
        fresh = gtsam.NonlinearFactorGraph()
        fresh_values = gtsam.Values()
        n_state = R.shape[0] - 7  # the pose, twist and bias are the last 3 + 3 + 1 rows
        prior = reseed.marginal_prior(state, best, R[n_state:, n_state:])
        self._add(fresh, prior, "prior", state)
        i = 0
        for key in others:
            value = np.asarray(self._final[key])
            n = value.size
            model = gtsam.noiseModel.Gaussian.Covariance(cov[i : i + n, i : i + n])
            self._add(fresh, gtsam.PriorFactorVector(key, value, model), "prior")
            i += n
        for key in [*others, *state]:
            value = self._final.pop(key)
            fresh_values.insert(key, value if key_kind(key) == "pose" else np.asarray(value))
        self._stamps = {key: self._t_now for key in [*state, *others]}
        return fresh, fresh_values

    def _restart_after_gap(self, t: float) -> None:
        """A sample at ``t`` more than max_gap_s after the newest one: the pending
        odometry gets its keyframe (at the newest sample's time, when that is at least
        min_keyframe_interval_s after the newest keyframe; else it joins the next one),
        then the window restarts from that keyframe seeded from its marginals
        (:meth:`_seed_window`). The next keyframe's motion and bias random-walk factors
        span the gap: its covariance grows by the process noise integrated over the gap.
        The vision chain restarts (no anchor in the window). Counted in
        ``gap_restarts``; raises SmootherError (one line) if GTSAM fails."""
        newest = self._last_t
        if (
            self.pending_samples
            and newest is not None
            and newest - self._kf_t[-1] >= self._sp.min_keyframe_interval_s
        ):
            self._update(newest, len(self._kf_t), None)
        j = len(self._kf_t) - 1
        where = f"smoother: restart after the gap before t={t:.6f} s failed"
        try:
            best = self._best_estimate()
            no_factors, no_values = gtsam.NonlinearFactorGraph(), gtsam.Values()
            fresh, fresh_values = self._seed_window(
                j, self._fls.getFactors(), best, no_factors, no_values
            )
            self._stamp_floor = min(self._stamps.values())
            self._fls = _new_fixed_lag_smoother(
                self._sp, self.factorization, self._linear_in_twist()
            )
            self._fls.update(fresh, fresh_values, dict(self._stamps))
        except (RuntimeError, ValueError, np.linalg.LinAlgError) as exc:
            raise SmootherError(f"{where}: {_first_lines(exc)}") from exc
        self._anchor_key = None
        self._set_world = None
        self._cov = None
        self.gap_restarts += 1
