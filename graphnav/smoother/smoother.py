"""The sliding-window smoother back-end (ARCHITECTURE.md "The smoother, in words").

A thin stateful wrapper over a GTSAM fixed-lag smoother (``IncrementalFixedLagSmoother``
by default, ``BatchFixedLagSmoother`` with ``kind = "batch"``); the factor maths lives
in :mod:`graphnav.smoother.factors`, the sample handling in
:mod:`graphnav.smoother.aggregate`.

Variables per keyframe k: pose x_k (Pose2), body twist v_k = [v_x, v_y, omega]
(Vector3), gyro bias b_k; one depth variable d0 = log(1/d*) for the (single) ceiling
plane (factors.py says why log inverse depth: d* > 0 by construction).

Factors (noise figures shared with the EKF: [sensors.*], [vision] sigma_*,
[estimator.depth], and q_v / q_omega / q_bias of [estimator.ekf]):

* motion (x_{k-1}, v_{k-1}, x_k, v_k): GTSAM's ``WnoaMotionFactorPose2``, white noise
  on acceleration = the EKF's Q of (15a) as discretised in NOTES erratum 6, on SE(2);
  a lateral-velocity prior v_y = 0 per keyframe makes it a unicycle (1a)-(1c).
* bias random walk (b_{k-1}, b_k), variance q_bias dt.
* encoders (v_{k-1}, v_k): one row pair per sample since the previous keyframe,
  std (16a)/(16b) with |.| and floors (NOTES erratum 7), the twist linearly
  interpolated to the sample time (every sample reaches the graph; aggregate.py).
* gyro (v_{k-1}, v_k, b_k): omega_g = omega + b (NOTES erratum 8), one row per
  sample, std = noise_density sqrt(rate).
* continuous homography (v_k, d0): omega_c and v_c / d*.
* discrete homography (x_anchor, x_k, d0): rel_* = anchor-relative pose, translation
  over d* (the camera->robot form of (17a)/(17b) before chaining). This relative form
  is what the smoother gains over the EKF, which uses the chained world pose.
  Fallback: a feature set whose anchor frame is not a keyframe of the window (never
  seen, or marginalised) uses the chained world pose world_* on (x_k, d0).
  Chain event (the new set's anchor is this keyframe, rel = identity): the old set's
  relative pose at the switch frame, inv(W_old anchor) world_*, on (x_old anchor, x_k),
  so consecutive anchors are tied by vision, not by one frame of odometry; the first
  set's anchor gets a prior at world_* (the world origin) as tight as x_0's; after a
  gap (re-seeded world pose) nothing (:meth:`Smoother._chain_link`).
* revisit (x_old anchor, x_new anchor), graphnav addition ([vision.revisit] enabled,
  :mod:`vision.revisit`): a chain-event sample whose new anchor frame saw an OLDER
  anchor's ceiling again carries the pose between the two anchor frames; it is a
  discrete-homography factor between their keys (the same model and kernel as the
  set's own, :meth:`Smoother._revisit_factor`). A loop closure: it bounds the chain's
  random walk on a path that comes back. To have the old anchor to close on, every
  anchor key is then kept in the window (re-stamped like the current anchor), so the
  window holds the anchors' pose graph; each anchor costs 3 variables.
* priors on the first keyframe and on d0: known depth (estimate = false) = tight prior
  at the CALIBRATED d* (graphnav.sim.calibration, never the truth); unknown =
  (initial_m, initial_std_m), estimated jointly (no (20)).
  d* is a constant (no random walk (19)).

Keyframing: a keyframe at every vision sample (valid or not: the camera rate); when
no vision sample has arrived for 1.5 camera periods, a keyframe at the first
encoder/gyro sample at least 1 / keyframe_rate_hz after the previous keyframe.
Reduced mode (EstimatorMode.REDUCED) = no vision factors: the last vision sample is
invalid or older than vision_timeout_s.

Anchor: the keyframe of the chain-event sample of the current feature set (or the
keyframe at its ``anchor_t_s``). Its pose key is re-stamped with the smoother's
newest time at every update so the fixed-lag smoother does not marginalise it while
the set is tracked (depth likewise); a new ``anchor_id`` starts a new anchor and the
old one then leaves the window normally.

Cost (measured; see experiments/bench_smoother.py): iSAM2 re-eliminates and
relinearises the whole window when it marginalises (the marginalised keys are the
deepest cliques), so (a) keyframe keys are stamped with the end of a
``marginalize_every_s`` chunk, making one update in ~8 pay that and the rest cheap;
(b) with a known depth the vision factors are GTSAM built-ins with d0 fixed at d*
(factors.py "known depth"; ``known_depth_builtin_factors = false`` keeps the
custom (x, d0) factors with the tight prior); (c) with an estimated depth and no
robust kernel the two homography factors of a frame are one stacked CustomFactor.
Robust kernels (Huber / Cauchy) apply to each vision factor separately.

Failure: a GTSAM update that throws (IndeterminateSystemException, seen on a real
bag without vision) re-initialises the window from its last estimate with priors
(:meth:`Smoother._reset_window`, counted in ``resets`` / metrics ``smoother_resets``).

Issue 13 (all opt-in, [estimator.smoother] and [estimator.smoother.calibration]):
online calibration variables (graphnav/smoother/calibration.py: gyro scale, wheel
radii, axle track, camera time offset; vision scale = the depth variable with the
calibration's scale std), re-stamped at every update so they are never marginalised;
stamp offsets (every stream on the capture clock, vision held until the odometry has
passed it); late vision inserted at its capture time (``late_vision = "insert"``);
out-of-order samples within [estimator] out_of_order_horizon_s; a chi-square test
at insertion of vision factors (``vision_rejection_threshold``). Counters and the
final calibration: :meth:`Smoother.extra_metrics` (metrics.json).

Covariance: the newest pose's marginal (an iSAM2 Bayes-tree query, ~0.15 ms here;
a full ``gtsam.Marginals`` of the window for the batch smoother) is computed lazily by
``estimate()`` at most once per ``covariance_every_n_keyframes`` keyframes (default 1;
0 = never: P_pose NaN) and reused between; :meth:`Smoother.newest_covariance`
computes it on request. Its extrapolation to
``t_s`` adds no process noise (the newest keyframe is at most one period old).
"""

from __future__ import annotations

import bisect
import contextlib
import dataclasses
import math
import time
from typing import TYPE_CHECKING

import gtsam
import numpy as np

from graphnav.errors import EstimatorError
from graphnav.measurements import (
    EncoderSample,
    EstimatorMode,
    GyroSample,
    LateVisionCounter,
    Sample,
    SampleError,
    StateEstimate,
    VisionSample,
    as_current,
    wrap_angle,
)
from graphnav.sim.calibration import Calibration, calibrated_copy, vision_time_offset_s
from graphnav.smoother import aggregate, factors, samples, snapshot
from graphnav.smoother import calibration as calibvars
from graphnav.smoother.calibration import (
    AXLE_TRACK,
    GYRO_SCALE,
    LEVER_ARM,
    MOUNT_YAW,
    TIME_OFFSET,
    WHEEL_RADII,
)
from graphnav.smoother.keys import (
    bias_key,
    depth_key,
    key_index,
    key_kind,
    pose_key,
    velocity_key,
)

if TYPE_CHECKING:
    from graphnav.config import Config

_SAME_TIME_S = 1e-9
# Longest hold of a vision sample for the odometry to pass its time (stamp_offsets):
# the realistic lab's odometry stamp offsets (9-12 ms) plus a 50 Hz encoder period, x3.
_HOLD_MAX_S = 0.1
_ANCHOR_MATCH_S = 1e-6

Pose2Tuple = tuple[float, float, float]


def _compose(a: Pose2Tuple, b: Pose2Tuple) -> Pose2Tuple:
    """SE(2) a * b on (x, y, theta) tuples (any common translation unit, e.g. / d*)."""
    c, s = math.cos(a[2]), math.sin(a[2])
    return (a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], wrap_angle(a[2] + b[2]))


def _inverse(a: Pose2Tuple) -> Pose2Tuple:
    """SE(2) inverse on an (x, y, theta) tuple."""
    c, s = math.cos(a[2]), math.sin(a[2])
    return (-c * a[0] - s * a[1], s * a[0] - c * a[1], wrap_angle(-a[2]))


def _new_fixed_lag_smoother(sp) -> gtsam.FixedLagSmoother:
    """An empty GTSAM fixed-lag smoother for the [estimator.smoother] settings ``sp``."""
    if sp.kind == "incremental":
        isam = gtsam.ISAM2Params()
        isam.setRelinearizeThreshold(sp.relinearize_threshold)
        isam.relinearizeSkip = sp.relinearize_skip
        isam.findUnusedFactorSlots = True
        if sp.optimizer == "dogleg":
            isam.setOptimizationParams(gtsam.ISAM2DoglegParams())
        return gtsam.IncrementalFixedLagSmoother(sp.lag_s, isam)
    return gtsam.BatchFixedLagSmoother(sp.lag_s, gtsam.LevenbergMarquardtParams())


def _split_at(pending: list, t_max_s: float) -> tuple[list, list]:
    """(the samples of ``pending`` stamped at or before ``t_max_s``, the others), each
    in their order; ``pending`` itself when all are (the usual case, one scan)."""
    if all(x.t_s <= t_max_s for x in pending):
        return pending, []
    return [x for x in pending if x.t_s <= t_max_s], [x for x in pending if x.t_s > t_max_s]


def _first_lines(exc: Exception, n: int = 2) -> str:
    """The first ``n`` non-empty lines of a (multi-line GTSAM) message, on one line."""
    lines = [x.strip() for x in str(exc).splitlines() if x.strip()]
    return " ".join(lines[:n])


class SmootherError(EstimatorError):
    """GTSAM could not solve the window even after re-initialising it (one-line message)."""


class Smoother:
    """GTSAM fixed-lag smoother implementing the Estimator protocol.

    Attributes: ``last_update_latency_s`` wall time of the last keyframe update
    (factor building + smoother update + bookkeeping); ``update_latencies_s`` all of
    them; ``update_cpu_s`` the CPU time of each (robust to machine load): this thread's
    (GTSAM here is built without TBB, so the update runs in the calling thread; the
    process clock cost 13 us per call on an idle machine, milliseconds on a loaded one).
    """

    name = "smoother"

    def __init__(self, cfg: Config, calibration: Calibration | None = None) -> None:
        sp = cfg.estimator.smoother
        calib = calibrated_copy(cfg) if calibration is None else calibration
        self._d_star_known_m = calib.d_star_m  # the calibrated d*, when "known"
        self._sp = sp
        self._cfg = cfg
        enc = cfg.sensors.encoder
        self._enc = (enc.delta_v, enc.delta_omega, enc.v_std_floor_mps, enc.omega_std_floor_radps)
        # A zero-noise gyro config (an error-budget variant) would make the gyro factor
        # singular. Floor 1e-4 rad/s: 350x below the default per-sample std (0.035 rad/s)
        # and below any real gyro's quantisation (ITG-3200 class: 1 LSB = 1/14.375 deg/s
        # = 1.2e-3 rad/s, std LSB/sqrt(12) = 3.5e-4 rad/s). The EKF's 1e-6
        # (graphnav/backend_ekf.py) makes iSAM2's system indeterminate at the first
        # keyframe (measured: `graphnav run` with noise_density 0 and bias_rw 0).
        self._gyro_sigma = max(
            cfg.sensors.gyro.noise_density_radps_sqrthz * math.sqrt(cfg.sensors.gyro.rate_hz),
            1e-4,
        )
        ekf = cfg.estimator.ekf
        self._q_bias = ekf.q_bias
        self._q_psd = np.array([ekf.q_v, sp.q_lateral, ekf.q_omega])
        vis = cfg.vision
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
        # "midpoint": a frame's twist applies half a frame period before it (params.py)
        self._velocity_back_s = (
            0.5 / cfg.sensors.camera.rate_hz if sp.vision_velocity_time == "midpoint" else 0.0
        )
        self._kf_period_s = 1.0 / sp.keyframe_rate_hz

        self._fls: gtsam.FixedLagSmoother = _new_fixed_lag_smoother(sp)
        self.resets = 0  # window re-initialisations after a GTSAM failure (_reset_window)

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
        self._cov: tuple[np.ndarray, float] | None = None
        self._cov_k = 0  # number of keyframes when self._cov was computed
        self.last_update_latency_s = float("nan")
        self.update_latencies_s: list[float] = []
        self.update_cpu_s: list[float] = []
        # Issue 13: online calibration, late / out-of-order samples, gating.
        self._calib = calib
        self._calib_priors = calibvars.priors(cfg, calib)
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
                VisionSample: vision_time_offset_s(cfg, calib),
                EncoderSample: calib.encoder_time_offset_s,
                GyroSample: calib.gyro_time_offset_s,
            }
            if sw.time_offset or sw.stamp_offsets
            else {}
        )
        self._last_vision_arrival_t = -math.inf  # newest time when a vision sample came
        self._held: list[VisionSample] = []  # vision held for the odometry (stamp_offsets)
        self._odometry_newest: dict[str, float] = {}  # newest time per odometry stream
        self.out_of_order: dict[str, int] = {}  # accepted late samples by stream
        self.rejected: dict[str, int] = {}  # rejected samples by reason
        self.vision_rejected: dict[str, int] = {}  # chi-square rejections by factor kind
        self.vision_attached = 0  # late vision samples attached to an existing keyframe
        # (t_s, {name: (value, std)}) after keyframe updates (calibration on)
        self.calibration_history: list[tuple[float, dict[str, tuple[float, float]]]] = []

    # ------------------------------------------------------------------ protocol

    def feed(self, sample: Sample) -> None:
        """Consume one sample.

        Raises SampleError (state unchanged) for a non-finite sample, one more than
        max_gap_s after the newest, or one older than the newest by more than
        [estimator] out_of_order_horizon_s (reason counted in ``rejected``).
        If a GTSAM update fails (IndeterminateSystemException), the window is
        re-initialised from its last estimate (:meth:`_reset_window`, counted in
        ``resets``); SmootherError (one line naming the time) if that fails too.
        A late vision sample (older than the newest sample) is counted in
        ``late_vision`` and, by [estimator.smoother] late_vision, inserted at its
        capture time ("insert", :meth:`_insert_late_vision`) or applied as if current
        at the newest time ("as_current", graphnav.measurements.as_current, the
        paper's behaviour). A late encoder / gyro sample is added to the pending samples
        of the next keyframe if it is newer than the newest keyframe, else rejected
        (reason "<stream>_before_newest_keyframe"): a keyframe's odometry factors are
        final once made.
        """
        if not isinstance(sample, EncoderSample | GyroSample | VisionSample):
            samples.validate(sample, None)  # raises SampleError naming the type
        if not self._stamp_offsets:  # every stream on its own clock (the default)
            return self._feed_checked(sample)
        shift = self._stamp_offsets.get(type(sample), 0.0)
        if shift:
            sample = dataclasses.replace(sample, t_s=sample.t_s - shift)
            if isinstance(sample, VisionSample):
                sample = dataclasses.replace(sample, anchor_t_s=sample.anchor_t_s - shift)
        # On the capture clock an odometry sample can arrive after a vision sample of a
        # later time (its stamp offset is larger): a vision sample is held until every
        # odometry stream seen has passed its time (or _HOLD_MAX_S), so that its keyframe
        # gets all the odometry before it (else rejected "before the newest keyframe").
        if isinstance(sample, VisionSample):
            samples.validate(sample, None)
            self._held.append(sample)
            self._held.sort(key=lambda v: v.t_s)
        else:
            self._feed_checked(sample)
            key = "encoder" if isinstance(sample, EncoderSample) else "gyro"
            self._odometry_newest[key] = max(self._odometry_newest.get(key, -math.inf), sample.t_s)
        self._release_held()

    def _release_held(self) -> None:
        """Feed the held vision samples whose time every odometry stream has passed."""
        while self._held:
            s = self._held[0]
            newest = max(self._odometry_newest.values(), default=math.inf)
            ready = all(t >= s.t_s for t in self._odometry_newest.values())
            if not ready and newest - s.t_s <= _HOLD_MAX_S:
                return
            self._held.pop(0)
            with contextlib.suppress(SampleError):  # counted in ``rejected`` by _reject
                self._feed_checked(s)

    def _feed_checked(self, sample: Sample) -> None:
        """:meth:`feed` after the stamp offsets."""
        newest = self._last_t
        if newest is None or sample.t_s >= newest:
            samples.validate(sample, newest, self._sp.max_gap_s)
            return self._feed_in_order(sample)
        samples.validate(sample, None)  # finite fields; the order is handled here
        stream = samples.stream_name(sample)
        age = newest - sample.t_s
        horizon = self._cfg.estimator.out_of_order_horizon_s
        if age > horizon:
            self._reject(
                f"{stream}_older_than_horizon",
                f"{stream} sample at t={sample.t_s:.6f} s is out of order: {age:.3g} s older "
                f"than the "
                f"newest (t={newest:.6f} s), more than out_of_order_horizon_s = {horizon:g} s",
            )
        if isinstance(sample, VisionSample):
            self.late_vision.add(age)
            if self._sp.late_vision == "as_current" or not self._kf_t:
                return self._feed_in_order(as_current(sample, newest))
            self._last_vision_arrival_t = newest
            return self._insert_late_vision(sample)
        if self._kf_t and sample.t_s <= self._kf_t[-1]:
            self._reject(
                f"{stream}_before_newest_keyframe",
                f"{stream} sample at t={sample.t_s:.6f} s is out of order: older than the "
                f"newest keyframe "
                f"(t={self._kf_t[-1]:.6f} s), whose odometry factors are final",
            )
        self.out_of_order[stream] = self.out_of_order.get(stream, 0) + 1
        if isinstance(sample, EncoderSample):
            self._pending_enc.append(sample)
        else:
            self._pending_gyro.append(sample)

    def _reject(self, reason: str, message: str) -> None:
        """Count ``reason`` and raise SampleError(message) (the state is unchanged)."""
        self.rejected[reason] = self.rejected.get(reason, 0) + 1
        raise SampleError(message)

    def _insert_late_vision(self, s: VisionSample) -> None:
        """A late vision sample at its capture time ``s.t_s`` (< the newest sample):
        after the newest keyframe (by >= min_keyframe_interval_s) a new keyframe there,
        with the pending odometry up to it (the rest stays pending); otherwise on the
        nearest live keyframe, moved to its time with that keyframe's twist
        (samples.shift_to_keyframe, second-order error (twist error) x dt)."""
        t = s.t_s
        self._last_vision_t = max(self._last_vision_t, t)
        self._last_vision_ok = s.pose_valid or s.velocity_valid
        if t - self._kf_t[-1] >= self._sp.min_keyframe_interval_s:
            self._update(t, len(self._kf_t), s)
            return
        j = min(range(len(self._kf_t)), key=lambda i: abs(self._kf_t[i] - t))
        if pose_key(j) not in self._stamps or velocity_key(j) not in self._stamps:
            self._reject(
                "vision_keyframe_left_window",
                f"vision sample at t={t:.6f} s: its nearest keyframe (t={self._kf_t[j]:.6f} s)"
                " has left the window",
            )
        self.vision_attached += 1
        self._update(t, None, s, k_target=j)

    def _feed_in_order(self, sample: Sample) -> None:
        """A sample not older than the newest one (the pre-issue-13 path)."""
        t = sample.t_s
        self._last_t = t
        if isinstance(sample, VisionSample):
            self._last_vision_t = t
            self._last_vision_arrival_t = t
            self._last_vision_ok = sample.pose_valid or sample.velocity_valid
            if self._kf_t and t - self._kf_t[-1] < self._sp.min_keyframe_interval_s:
                self._update(t, None, sample)  # vision factors on the existing keyframe
            else:
                self._update(t, len(self._kf_t), sample)
            return
        if isinstance(sample, EncoderSample):
            self._pending_enc.append(sample)
        else:
            self._pending_gyro.append(sample)
        if not self._kf_t:
            self._update(t, 0, None)
        elif (
            t - self._kf_t[-1] >= self._kf_period_s - _SAME_TIME_S
            and t - self._last_vision_arrival_t > self._vision_gap_s
        ):
            self._update(t, len(self._kf_t), None)

    def estimate(self, t_s: float | None = None) -> StateEstimate:
        """Newest keyframe extrapolated with constant twist (the WNOA mean) to ``t_s``."""
        t_kf = self._kf_t[-1] if self._kf_t else (self._last_t or 0.0)
        t_default = self._last_t if self._last_t is not None else t_kf
        t = t_s if t_s is not None else t_default
        dt = max(t - t_kf, 0.0)
        pose = self._pose.expmap(self._twist * dt) if dt > 0 else self._pose  # X Exp(V dt)
        n = self._sp.covariance_every_n_keyframes
        if n and self._kf_t and (self._cov is None or len(self._kf_t) - self._cov_k >= n):
            # a known depth's variance is reported as 0: not computed (issue 16)
            self.newest_covariance(with_depth=self._depth_estimated)
        if self._cov is not None and (n or self._cov_k == len(self._kf_t)):
            P, d_var = self._cov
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

    def _best_estimate(self) -> gtsam.Values:
        """The window's fully back-substituted solution.

        iSAM2's ``calculateEstimate`` stops back-substitution where the update of a
        variable falls below the wildfire threshold (1e-3 by default), leaving older
        keyframes up to ~1e-3 stale; that is fine for the newest pose (control) but
        not for the smoothed trajectory, so evaluation values come from
        ``calculateBestEstimate`` (tests/test_linear_gaussian_backends.py: equal to a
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
            P_local = self._fls.marginalCovariance(pose_key(k))
            if with_depth:
                l_var = float(self._fls.marginalCovariance(self._dkey)[0, 0])
        else:
            marg = gtsam.Marginals(self._fls.getFactors(), self._fls.calculateEstimate())
            P_local = marg.marginalCovariance(pose_key(k))
            if with_depth:
                l_var = float(marg.marginalCovariance(self._dkey)[0, 0])
        d_var = l_var * self._depth**2
        theta = self._pose.theta()
        c, s = math.cos(theta), math.sin(theta)
        J = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        P = J @ P_local @ J.T
        self._cov = (P, d_var)
        self._cov_k = len(self._kf_t)
        return P, d_var

    def calibration_estimate(self, with_std: bool = True) -> dict[str, tuple[float, float]]:
        """{parameter name (graphnav.sim.calibration): (estimate, std)} of the online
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
        (:func:`graphnav.smoother.calibration.history_columns`)."""
        return calibvars.history_columns(self.calibration_history, t_s)

    def extra_metrics(self) -> dict:
        """metrics.json entries of issue 13 (run_output._estimator_counters): the final
        calibration ("online_calibration": {name: {"estimate", "std"}}; the truth and the
        calibrated copy are under "calibration"), late / out-of-order /
        rejected sample counters and the chi-square rejections per vision factor kind."""
        out: dict = {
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
        :func:`graphnav.smoother.snapshot.graph_snapshot`."""
        return snapshot.graph_snapshot(
            self._fls.getFactors(), self._stamps, self._kf_t, self._registry
        )

    # ------------------------------------------------------------------ internals

    def _add(
        self,
        graph: gtsam.NonlinearFactorGraph,
        factor,
        kind: str,
        keys: tuple[int, ...] | None = None,
    ) -> None:
        """Add ``factor`` to ``graph`` and register its ``kind`` for graph_snapshot.
        ``keys``: the factor's keys in its order, when the caller built it from them
        (issue 16: saves the ``factor.keys()`` call of GTSAM)."""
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
        stamp, kept as ``self._stamp_floor``, is below the cutoff (issue 16)."""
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
        """Recover from a failed GTSAM update (e.g. IndeterminateSystemException on a real
        bag, README "Worked example"): keep every live key's last value for
        ``smoothed()``, start a new fixed-lag smoother whose window is the last good
        keyframe j (pose, twist, bias) and the depth, each with a prior at its last
        estimate and its last marginal (the start-up stds where the marginal cannot be
        had), and apply the failed update's factors on that window; factors on keys
        that left (the feature set's anchor) are dropped, and the current set continues
        in the chained-pose fallback. Counted in ``resets`` (metrics ``smoother_resets``).
        Raises SmootherError (one line) if the fresh window fails too.
        """
        where = f"smoother: GTSAM update at t={t:.6f} s failed"
        j = len(self._kf_t) - (2 if k is not None else 1)
        if j < 0:
            raise SmootherError(f"{where}: {_first_lines(exc)}") from exc
        old = self._fls
        try:
            best = old.calculateEstimate()
        except RuntimeError as exc2:
            raise SmootherError(f"{where}: {_first_lines(exc)}; {_first_lines(exc2)}") from exc
        for key in self._stamps:  # includes this update's new keys: not in the old window
            if best.exists(key) and not values.exists(key):
                kind = key_kind(key)
                self._final[key] = best.atPose2(key) if kind == "pose" else best.atVector(key)
        sp = self._sp
        d0, dstd = self._depth_prior
        start_sigmas = {
            "pose": [sp.initial_pose_std_m] * 2 + [sp.initial_pose_std_rad],
            "velocity": [sp.initial_velocity_std_mps, 1.0, sp.initial_omega_std_radps],
            "bias": [sp.initial_bias_std_radps],
        }
        keep = [pose_key(j), velocity_key(j), bias_key(j), self._dkey, *self._calib_keys]
        fresh = gtsam.NonlinearFactorGraph()
        fresh_values = gtsam.Values()
        # The pose, twist and bias restart with the start-up priors (the pose is
        # re-anchored at its last estimate like x_0 at the origin): their last marginal
        # (after the failed update GTSAM has none; the previous one, used as a prior,
        # made the fresh window fail again on test1.bag: its position variance, grown
        # without vision, against the tight twist is the ill-conditioning). The depth
        # keeps its last marginal (what it has learnt) when there is one.
        d_var = self._cov[1] if self._cov is not None and self._cov_k == j + 1 else math.nan
        for key in keep:
            kind = key_kind(key)
            value = self._final.pop(key)
            if kind == "calibration":  # restarts from its prior's spread at its estimate
                model = gtsam.noiseModel.Gaussian.Covariance(self._calib_priors[key].cov)
            elif kind == "depth" and self._depth_estimated and d_var > 0.0:
                model = factors.gaussian([math.sqrt(d_var) / self._depth])  # var(l) d*^2
            else:
                model = factors.gaussian(start_sigmas.get(kind, [dstd / d0]))
            if kind == "pose":
                self._add(fresh, gtsam.PriorFactorPose2(key, value, model), "prior")
                fresh_values.insert(key, value)
            else:
                self._add(fresh, gtsam.PriorFactorVector(key, value, model), "prior")
                fresh_values.insert(key, np.asarray(value))
        known = set(keep) | set(values.keys())
        for i in range(graph.size()):
            f = graph.at(i)
            f_keys = f.keys()  # a GTSAM KeyVector
            if all(key in known for key in f_keys):
                fresh.add(f)
        fresh_values.insert(values)
        now = self._t_now
        self._stamps = {key: now for key in keep}
        self._stamps.update({key: st for key, st in stamps.items() if key in known})
        self._stamp_floor = min(self._stamps.values())
        if self._anchor_key not in known:
            self._anchor_key = None
        self._fls = _new_fixed_lag_smoother(sp)
        self.resets += 1
        try:
            self._fls.update(fresh, fresh_values, dict(self._stamps))
        except RuntimeError as exc2:
            raise SmootherError(
                f"{where}, and again after a window reset: {_first_lines(exc2)}"
            ) from exc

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
        enc, rest_enc = _split_at(self._pending_enc, t + _SAME_TIME_S)
        gyro, rest_gyro = _split_at(self._pending_gyro, t + _SAME_TIME_S)
        # The initial twist, in floats (issue 16: the same operations as on arrays).
        v0, vy0, omega0 = self._twist.tolist()
        v, omega = v0, omega0
        if enc:
            v = aggregate.mean([s.v_mps for s in enc])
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
            bmodel = factors.gaussian([sp.initial_bias_std_radps])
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
        # one zero linearisation point for the keyframe's linear factors (issue 16)
        lin_dims = {vk: 3, bk: 1} if vk_prev is None else {vk_prev: 3, vk: 3, bk: 1}
        lin = factors.zero_point(lin_dims)
        lateral = factors.lateral_velocity_factor(vk, sp.lateral_velocity_std_mps, lin)
        self._add(graph, lateral, "prior", (vk,))
        odo_calib = WHEEL_RADII in self._calib_priors or AXLE_TRACK in self._calib_priors
        if enc and odo_calib:
            c = self._calib
            radii = (c.wheel_radius_left_m, c.wheel_radius_right_m)
            sig = [aggregate.encoder_sigmas(s, *self._enc) for s in enc]
            w = [factors.interpolation_weight(aggregate.encoder_time_s(s), t_prev, t) for s in enc]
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
            sig = [aggregate.encoder_sigmas(s, *self._enc) for s in enc]
            w = [factors.interpolation_weight(aggregate.encoder_time_s(s), t_prev, t) for s in enc]
            f = factors.encoder_factor(
                vk_prev,
                vk,
                w,
                [s.v_mps for s in enc],
                [s.omega_radps for s in enc],
                [x[0] for x in sig],
                [x[1] for x in sig],
                lin,
            )
            self._add(graph, f, "encoder", (vk,) if vk_prev is None else (vk_prev, vk))
        if gyro:
            w = [factors.interpolation_weight(g.t_s, t_prev, t) for g in gyro]
            z = [g.omega_radps for g in gyro]
            if GYRO_SCALE in self._calib_priors:
                f = calibvars.gyro_scale_factor(vk_prev, vk, bk, GYRO_SCALE, w, z, self._gyro_sigma)
                self._add(graph, f, "gyro")
            else:
                f = factors.gyro_factor(vk_prev, vk, bk, w, z, self._gyro_sigma, lin)
                self._add(graph, f, "gyro", (vk, bk) if vk_prev is None else (vk_prev, vk, bk))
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

    def _vision_factors(
        self,
        s: VisionSample,
        k: int,
        graph: gtsam.NonlinearFactorGraph,
        values: gtsam.Values | None = None,
    ) -> bool:
        """Add the vision factors of ``s`` on keyframe ``k``; True if any was added.
        ``values``: this update's new variables (initial values), for the chi-square
        test at insertion (:meth:`_add_vision`)."""
        self._new_values = values if values is not None else gtsam.Values()
        vis, sp = self._cfg.vision, self._sp
        builtin = self._builtin
        d_star, kern, kw = self._d_star_known_m, sp.robust_kernel, sp.robust_k
        xk, vk = pose_key(k), velocity_key(k)
        # Discrete homography: (anchor key or None for the chained fallback, z) or None.
        pose_meas: tuple[int | None, tuple[float, float, float]] | None = None
        link: tuple[int | None, tuple[float, float, float]] | None = None
        revisit = None
        if not s.pose_valid:
            self._set_world = None  # continuity of the chain broken (gap / lost set)
        else:
            if s.anchor_id != self._anchor_id:
                link = self._chain_link(s, xk)
                if self._anchor_id is None:
                    self._anchor_id_first = s.anchor_id
                self._anchor_id = s.anchor_id
                self._anchor_key = self._find_anchor(s, k)
                if self._anchor_key != xk:  # this frame gets its own rel / chained factor
                    link = None
                elif (s.rel_x_over_d, s.rel_y_over_d, s.rel_theta_rad) != (0.0, 0.0, 0.0):
                    # the set opened on a sample moved to this keyframe's time
                    # (samples.shift_to_keyframe): its rel is now T(t_image)^-1 T(t_kf)
                    self._anchor_shift[xk] = (s.rel_x_over_d, s.rel_y_over_d, s.rel_theta_rad)
                if self._keep_anchors and self._anchor_key is not None:
                    self._kept_anchors[s.anchor_id] = self._anchor_key
                    revisit = self._revisit_factor(s)
                self._set_world = _compose(
                    (s.world_x_over_d, s.world_y_over_d, s.world_theta_rad),
                    _inverse((s.rel_x_over_d, s.rel_y_over_d, s.rel_theta_rad)),
                )
            if self._anchor_key is None:
                pose_meas = (None, (s.world_x_over_d, s.world_y_over_d, s.world_theta_rad))
            elif self._anchor_key != xk:  # at the anchor frame itself rel = identity
                rel = (s.rel_x_over_d, s.rel_y_over_d, s.rel_theta_rad)
                pose_meas = (self._anchor_key, self._from_anchor_keyframe(self._anchor_key, rel))
        if link is not None and self._anchor_id_first == s.anchor_id:
            # The first set's anchor defines the world frame: as tight as x_0's prior.
            z = gtsam.Pose2(link[1][0] * self._depth, link[1][1] * self._depth, link[1][2])
            model = factors.gaussian([sp.initial_pose_std_m] * 2 + [sp.initial_pose_std_rad])
            self._add(graph, gtsam.PriorFactorPose2(xk, z, model), "prior")
        elif link is not None:
            z = link[1] if link[0] is None else self._from_anchor_keyframe(link[0], link[1])
            self._add_vision(graph, self._pose_factor(link[0], xk, z), "discrete_homography")
        if revisit is not None and self._add_vision(graph, revisit, "revisit"):
            self.revisits["added"] += 1
        vel = s.velocity_valid
        # where the twist applies: V_k, or between the keyframes around t - half a frame
        vk, at = self._velocity_at(s.t_s - self._velocity_back_s, k) if vel else (vk, None)
        offset = TIME_OFFSET in self._calib_priors
        mount = self._mount_keys != (None, None)
        if (
            not builtin
            and kern == "none"
            and vel
            and pose_meas is not None
            and not offset
            and not mount
        ):
            # One CustomFactor for both (exactly their sum): half the Python calls.
            sig = [vis.sigma_xy_d_over_d] * 2 + [vis.sigma_theta_d_rad]
            sig += [vis.sigma_omega_c_radps, vis.sigma_v_c_over_d_per_s]
            f = factors.vision_factor(
                pose_meas[0],
                xk,
                vk,
                self._dkey,
                pose_meas[1],
                s.omega_radps,
                s.v_over_d_per_s,
                factors.gaussian(sig),
                at,
            )
            self._add_vision(graph, f, "vision")
            return True
        if vel:
            if builtin:
                f = factors.continuous_homography_factor_known_depth(
                    vk,
                    s.omega_radps,
                    s.v_over_d_per_s,
                    d_star,
                    vis.sigma_omega_c_radps,
                    vis.sigma_v_c_over_d_per_s,
                    kern,
                    kw,
                    at,
                )
            else:
                f = factors.continuous_homography_factor(
                    vk, self._dkey, s.omega_radps, s.v_over_d_per_s, self._m_continuous, at
                )
            self._add_vision(graph, f, "continuous_homography")
        if pose_meas is not None:
            anchor, z = pose_meas
            self._add_vision(graph, self._pose_factor(anchor, xk, z), "discrete_homography")
        return vel or s.pose_valid

    def _velocity_at(self, t_s: float, k: int) -> tuple[int, factors.VelocityAt]:
        """(velocity key, factors.VelocityAt) of the twist at ``t_s`` for a vision sample on
        keyframe ``k``: V_k itself when [estimator.smoother] vision_velocity_time is
        "frame"; else the keyframes around ``t_s`` (at most up to k), interpolated
        linearly as the odometry factors are, V(t) = (1 - w) V_j + w V_j+1. At or after
        keyframe k, before the first keyframe, or when V_j has left the window: the
        nearest keyframe's velocity alone."""
        if self._velocity_back_s == 0.0:
            return velocity_key(k), factors.AT_KEYFRAME
        hi = bisect.bisect_left(self._kf_t, t_s, 0, k + 1)
        if hi > k:
            return velocity_key(k), factors.AT_KEYFRAME
        if hi == 0:
            return velocity_key(0), factors.AT_KEYFRAME
        key_prev = velocity_key(hi - 1)
        w = factors.interpolation_weight(t_s, self._kf_t[hi - 1], self._kf_t[hi])
        if w >= 1.0 or not (key_prev in self._stamps or self._new_values.exists(key_prev)):
            return velocity_key(hi), factors.AT_KEYFRAME
        return velocity_key(hi), (key_prev, w)

    def _add_vision(self, graph: gtsam.NonlinearFactorGraph, factor, kind: str) -> bool:
        """Add a vision factor unless the chi-square test at insertion rejects it
        ([estimator.smoother] vision_rejection_threshold, robot_localization's
        convention: the Mahalanobis distance of the factor's whitened residual at the
        current estimate, the new keyframe at its odometry prediction; counted per kind
        in ``vision_rejected``). Returns True if added."""
        threshold = self._sp.vision_rejection_threshold
        if threshold is not None:
            vals = gtsam.Values()
            for key in list(factor.keys()):  # noqa: SIM118 (a GTSAM KeyVector)
                if self._new_values.exists(key):
                    value = (
                        self._new_values.atPose2(key)
                        if key_kind(key) == "pose"
                        else self._new_values.atVector(key)
                    )
                elif key_kind(key) == "pose":
                    value = self._fls.calculateEstimatePose2(key)
                else:
                    value = self._fls.calculateEstimateVector(key)
                vals.insert(key, value)
            model = factor.noiseModel()
            if isinstance(model, gtsam.noiseModel.Robust):
                model = model.noise()
            distance = float(np.linalg.norm(model.whiten(factor.unwhitenedError(vals))))
            if distance > threshold:
                self.vision_rejected[kind] = self.vision_rejected.get(kind, 0) + 1
                return False
        self._add(graph, factor, kind)
        return True

    def _pose_factor(self, anchor: int | None, xk: int, z: tuple[float, float, float]):
        """Discrete-homography factor anchor -> x_k (rel z), or the chained world pose z
        on x_k when ``anchor`` is None."""
        vis, sp = self._cfg.vision, self._sp
        if TIME_OFFSET in self._calib_priors:
            v_anchor = None if anchor is None else velocity_key(key_index(anchor))
            if v_anchor is None or v_anchor in self._stamps:
                return calibvars.offset_pose_factor(
                    anchor,
                    v_anchor,
                    xk,
                    velocity_key(key_index(xk)),
                    self._dkey,
                    TIME_OFFSET,
                    self._calib.camera_time_offset_s,
                    z,
                    self._m_discrete,
                )
            # The anchor's twist left the window (only after a window reset): no offset.
        if anchor is not None and self._mount_keys != (None, None):
            return calibvars.mount_pose_factor(
                anchor, xk, self._dkey, *self._mount_keys, z, self._m_discrete
            )
        builtin = self._builtin
        d_star = self._d_star_known_m
        sig2 = (vis.sigma_xy_d_over_d, vis.sigma_theta_d_rad, sp.robust_kernel, sp.robust_k)
        if anchor is None and builtin:
            return factors.chained_pose_factor_known_depth(xk, z, d_star, *sig2)
        if anchor is None:
            return factors.chained_pose_factor(xk, self._dkey, z, self._m_discrete)
        if builtin:
            return factors.discrete_homography_factor_known_depth(anchor, xk, z, d_star, *sig2)
        return factors.discrete_homography_factor(anchor, xk, self._dkey, z, self._m_discrete)

    def _revisit_factor(self, s: VisionSample):
        """The revisit factor (module docstring) old anchor -> this set's anchor, or
        None (no revisit on ``s``, or the old anchor's key is no longer in the window:
        only after a window reset; counted)."""
        if not s.has_revisit:
            return None
        old = self._kept_anchors.get(s.revisit_anchor_id)
        if old is None or old not in self._stamps or old == self._anchor_key:
            self.revisits["old_anchor_not_kept"] += 1
            return None
        z = (s.revisit_rel_x_over_d, s.revisit_rel_y_over_d, s.revisit_rel_theta_rad)
        z = self._from_anchor_keyframe(old, z)
        B_new = self._anchor_shift.get(self._anchor_key)
        if B_new is not None:  # the new anchor's keyframe, from its image
            z = _compose(z, B_new)
        return self._pose_factor(old, self._anchor_key, z)

    def _from_anchor_keyframe(
        self, anchor: int, z: tuple[float, float, float]
    ) -> tuple[float, float, float]:
        """A pose ``z`` measured from the anchor IMAGE, expressed from the anchor KEYFRAME.

        A sample that opens a feature set can be attached to an existing keyframe at
        another time (samples.shift_to_keyframe): a late one to the nearest keyframe
        (:meth:`_insert_late_vision`), up to a keyframe period from its capture time,
        and one within min_keyframe_interval_s of the newest keyframe to that keyframe
        (:meth:`_feed_in_order`). That keyframe becomes the set's anchor key. Every
        later measurement of the set is relative to the anchor image, T(t_image)^-1 T(t),
        so it is re-expressed from the keyframe: T(t_kf)^-1 T(t) = B^-1 z, with B = T(t_image)^-1
        T(t_kf) the opening sample's shifted rel (the WNOA mean, second-order error).
        Without it the set's whole chain is rotated by omega (t_kf - t_image): on the
        Table I start's 0.92 rad/s turn, the first set opened on the late first frame,
        attached 20 ms away, left a +0.7 to +1.5 deg heading offset for the run
        (README, issue 13's latency check). Identity for an anchor keyframe made at its
        image's time, the usual case.
        """
        B = self._anchor_shift.get(anchor)
        return z if B is None else _compose(_inverse(B), z)

    def _chain_link(
        self, s: VisionSample, xk: int
    ) -> tuple[int | None, tuple[float, float, float]] | None:
        """The pose measurement that ties the first frame of a new feature set, when it
        is the set's anchor keyframe (rel = identity carries no information there), to
        the rest of the graph. Called before the smoother switches to the new set.

        * First feature set: its world pose (world_*, the identity at t = 0 by the
          sample contract; the front-end sets it, it is not measured): it defines
          the world frame, so it is a prior as tight as the first keyframe's
          (initial_pose_std_*), not a vision-noise factor. With only the vision
          sigma, the start transient (velocity step at the first command, which the
          WNOA prior smooths) rotates the first anchor by ~3 sigma_theta and every
          later relative measurement inherits that heading offset.
        * Chain event continuing the previous set (previous vision sample pose-valid):
          world_* is the old set's chained (17) pose at the switch frame, so the old
          set's relative measurement there is inv(W_old_anchor) world_* (translation
          over d*): a discrete-homography factor old anchor -> x_k (or the chained
          pose if the old set was in the chained fallback). Without it the new anchor
          hangs on one frame period of odometry, and that error is frozen into every
          later relative measurement (a random walk over chain events).
        * After a gap (reacquired: the new anchor's world pose is a re-seed, not a
          measurement): None.
        Returns (anchor key or None, z) or None.
        """
        world = (s.world_x_over_d, s.world_y_over_d, s.world_theta_rad)
        if self._anchor_id is None:
            return (None, world)
        if self._set_world is None:
            return None
        old = self._anchor_key
        if old is None:
            # The old set was in the chained fallback (its anchor frame not in the
            # window): its measurement at the switch frame is the chained world pose
            # itself, not a pose relative to the set's world pose (issue 17: a rejected
            # chain-event frame left set 5 without an anchor key, and the relative z
            # read as a world pose made the pose jump 0.79 m / 0.86 rad).
            return (None, world)
        if old == xk:
            return None
        return (old, _compose(_inverse(self._set_world), world))

    def _find_anchor(self, s: VisionSample, k: int) -> int | None:
        """Pose key of the anchor frame of a new feature set, or None if not in the window."""
        if s.chain_event or abs(s.anchor_t_s - self._kf_t[k]) <= _ANCHOR_MATCH_S:
            return pose_key(k)
        for j in range(k - 1, -1, -1):
            tj = self._kf_t[j]
            if abs(tj - s.anchor_t_s) <= _ANCHOR_MATCH_S:
                key = pose_key(j)
                return key if key in self._stamps else None
            if tj < s.anchor_t_s:
                break
        return None
