"""The stateful EKF of Section IV: a thin wrapper over the pure model and filter.

:class:`Ekf` implements the ``graphnav.core.measurements.Estimator`` protocol:

* ``feed(sample)``: asynchronous multi-rate fusion. Each sample is predicted to its
  own time and updated with only its own rows of (15b). Samples must come in
  non-decreasing time; equal timestamps are fine (the dt = 0 predict is skipped); an
  older encoder or gyro sample, a non-finite value, a non-positive encoder ``dt_s`` or an unknown
  sample type raise :class:`SampleError` naming the stream and time, and leave the
  filter unchanged (validation happens before any state is touched). Samples older
  than the newest: see "Late and out-of-order samples" below.
* ``estimate(t_s)``: the current estimate extrapolated with the motion model to
  ``t_s`` (>= the last sample's time); the filter state is not changed.
* Encoder samples carry the mean velocity over (t_s - dt_s, t_s]; the filter uses it
  as the velocity at t_s (the paper does the same: no interval model).
* ``smoothed()``: the filtered history, one StateEstimate after every vision sample
  (``history = "vision"``, default), after every sample (``"all"``) or none.

Late and out-of-order samples (issue 13 items 3, 4). A sample is LATE when its stamp
is older than the newest sample the filter has applied (``t_s``); by how much is its
lateness. A sample later than ``out_of_order_horizon_s`` is rejected with a
:class:`SampleError` naming the reason ("beyond the out-of-order horizon") and counted
(``out_of_order["rejected_too_old"]``); the state is unchanged. Within the horizon:

* paper mode (``history_length_s = 0``, the default): a late vision sample is applied
  as if current (``graphnav.core.measurements.as_current``, the paper's behaviour: Section IV
  processes each frame when it comes) and counted in ``late_vision`` and
  ``out_of_order["accepted_as_current"]``. A late encoder or gyro sample is REJECTED
  (``out_of_order["rejected_out_of_order"]``): the paper's filter has no way to place
  it, the simulator never produces one (each stream is released in stamp order), and
  applying a stale rate as current would silently mix times. A choice, documented here.
* history mode (``history_length_s > 0``, robot_localization's ``history_length``): the
  filter keeps, for ``history_length_s`` of stamps, every applied sample with the
  filter's full state just before it (mean, covariance, depth, mode, anchor, gate
  counts). A late sample of any stream rewinds to the saved state just before its
  stamp, is applied there (predict to its stamp, its rows of (15b)), and every later
  saved sample is applied again in stamp order (predict/update again), so the result
  equals the in-order result exactly (tests/ekf_reference/test_ekf_history.py). Counted
  in ``out_of_order["accepted"]`` (and ``late_vision`` for vision). A late sample older
  than the oldest saved state (``history_length_s`` shorter than the horizon) is
  rejected (``out_of_order["rejected_before_history"]``). Samples with the same stamp
  keep their arrival order (a late one goes after those already applied). The history
  is pruned by time after every sample, so its length and the cost of a rewind are
  bounded by ``history_length_s`` times the total sample rate. A rewind re-applies the
  later samples with the filter's current logic; if one of them (or the late sample)
  is rejected on the way, the whole insertion is undone and the late sample rejected.

Known stamp offsets (``time_offsets_s``, history mode only; off by default): a host that
stamps on arrival stamps a sample late by its transport delay (graphnav/sim/stamps.py);
with the calibrated offsets of gyro, encoder and camera (a Kalibr-style calibration,
[calibration] *_time_offset_s of the calibrated copy) each sample is placed at stamp -
offset, its capture time. The corrected streams interleave differently from the stamps,
so this needs the history mode; the random part of the delay (jitter) stays. Without
it, history mode corrects DELIVERY lateness only (a sample is placed at its stamp, and
a stamp that is itself late stays late).

Outlier gating (issue 13 item 5), robot_localization's ``*_rejection_threshold``
convention: per sensor group (gyro row; encoder rows omega_w, v_w; vision velocity rows
omega_c, v_c; vision pose rows theta_d, x_d, y_d with the depth row (20) of the same
sample) the innovation y = z - h(x) of (15b) at the predicted state, its covariance
S = H P H^T + R (H the group's rows of (15b), R their variances: (16) for the
encoders, the [vision] and gyro figures for the others) and the Mahalanobis distance
sqrt(y^T S^-1 y) are computed; a group whose distance exceeds its threshold [sigma] is
not applied (its rows are dropped, the others of the same sample are applied) and
counted in ``gating``. With a consistent filter y^T S^-1 y ~ chi-square(m), m the
group's rows, so a threshold k passes a fraction chi2.cdf(k^2, m) of good samples.
All groups of one sample are tested against the same predicted state (a wrong pose does
not take its velocity rows down with it). Threshold inf = off (the default: the
paper's filter takes every measurement). A rejected pose leaves the mode REDUCED for
that sample (its pose rows did not bound the drift); the anchor bookkeeping of the
feature set is unchanged. Not a re-localisation scheme: a filter whose estimate is
wrong rejects the poses that would correct it; graphnav/runtime/vision_gate.py
([estimator.gate]) is the pipeline's pose gate in front of any back-end, on the pose
NIS against the estimate's pose covariance, with a re-acceptance rule after a run of
rejections, and it tests a late sample against the newest estimate (the pipeline
cannot query the past); this gate is inside the EKF, on the exact innovation of every
sensor, after the predict to the sample's stamp (in history mode: the rewound state
at its stamp), depth inflation and depth row included, and its threshold is a distance
in sigma (robot_localization), not a squared NIS. A caveat this gate shares with any
chi-square test: it presumes a consistent filter. Where the filter is overconfident
(NEES far above its band, as the paper's filter is on the realistic lab) it rejects
good measurements; a manoeuvre outside the process model (a step in the yaw rate
larger than q_omega allows) makes every sensor's innovation large at once.

Reduced system (Section IV-A): the paper copies the state into a second EKF without
vision rows and back. Here there is ONE filter whose measurement set shrinks: the
reduced filter's state and covariance would be the copied ones, its model and the
remaining rows are identical, so the two are equivalent and the state stays
continuous. ``pose_valid`` and ``velocity_valid`` gate the discrete (theta_d, x_d,
y_d) and continuous (omega_c, v_c) rows independently. ``mode`` is REDUCED until the
first valid vision pose and whenever the latest vision sample has ``pose_valid``
false (the pose rows are what bound the drift); FULL otherwise.

Depth (Section IV-B): d* known (a constant), the 7th state (19)/(20), or the separate
1-D Kalman filter (``depth_filter``). The anchor pose for (20) is the filter's pose at
the anchor time, stored on a chain event or when ``anchor_id`` changes (looked up in a
short pose buffer when ``anchor_t_s`` lies in the past). "Converged" means the depth
std <= ``depth_converged_std_m``, latched once reached; until then sigma_x_d, sigma_y_d
(and, a documented addition, sigma_v_c) are inflated (erratum 10).

A property of the paper's choice (depth independent of the other states;
``depth_coupled_jacobian = false``, not the default, see ekf_reference/params.py):
once sigma_x_d is no longer inflated, the filter's pose follows the vision pose
world_x_over_d * d_hat, so the estimated T in (20) scales with d_hat and y_d carries
little information about d* any more; d_hat then drifts slowly (a few % per minute in
simulation). ``depth_coupled_jacobian`` (x_d, y_d, v_c rows with their d/d(d*) terms)
keeps d* observable through every vision row and does not drift.
"""

from __future__ import annotations

import bisect
import dataclasses
import math
from collections import deque
from dataclasses import dataclass
from typing import Literal, NamedTuple

import numpy as np

from ekf_reference import depth as depth_mod
from ekf_reference.filter import predict, update_rows_inplace
from ekf_reference.model import (
    TH,
    B,
    D,
    Row,
    V,
    W,
    X,
    Y,
    encoder_rows,
    gyro_rows,
    rows_to_dense,
    vision_pose_rows,
    vision_velocity_rows,
)
from graphnav.core.measurements import (
    EncoderSample,
    EstimatorMode,
    GyroSample,
    LateVisionCounter,
    SampleError,
    StateEstimate,
    VisionSample,
    as_current,
    check_finite,
)


@dataclass(frozen=True)
class EkfNoise:
    """Noise figures (all standard deviations unless named q_*; q_* are intensities).

    Encoder (16): std = delta * dt * (|omega_w| + |v_w|) + floor (erratum 7).
    Gyro: per-sample std. Vision: theta_d [rad], x_d/y_d [units of d*], omega_c
    [rad/s], v_c [(m/s)/d*]. Process: q_omega [rad^2/s^3], q_v [m^2/s^3], q_bias
    [rad^2/s^3], q_depth [m^2/s]. Depth measurement (20) std [m].
    """

    delta_v: float = 2.0
    delta_omega: float = 4.0
    v_std_floor_mps: float = 0.002
    omega_std_floor_radps: float = 0.004
    gyro_std_radps: float = 0.035
    sigma_theta_d_rad: float = 0.01
    sigma_xy_d_over_d: float = 0.005
    sigma_omega_c_radps: float = 0.02
    sigma_v_c_over_d_per_s: float = 0.006
    q_omega: float = 0.5
    q_v: float = 0.05
    q_bias: float = 4e-8
    q_depth: float = 1e-6
    sigma_depth_meas_m: float = 0.2


@dataclass(frozen=True)
class EkfOptions:
    """Structural options. ``d_star_m``: the known depth, or the initial guess when
    ``estimate_depth``; ``d_star_std_m`` its prior std."""

    paper_literal_F: bool = False  # noqa: N815 (the paper's symbol F)
    estimate_depth: bool = False
    depth_filter: bool = False
    d_star_m: float = 2.22
    d_star_std_m: float = 1.0
    depth_converged_std_m: float = 0.05
    depth_unconverged_inflation: float = 10.0
    depth_inflate_v_c: bool = True
    depth_min_baseline_over_d: float = 0.05
    depth_coupled_jacobian: bool = True
    history: Literal["all", "vision", "none"] = "vision"
    initial_pose_std_m: float = 1e-3
    initial_theta_std_rad: float = 1e-3
    initial_bias_std_radps: float = 0.03
    initial_velocity_std: float = 0.1
    t0_s: float = 0.0
    # Initial mean (6 or 7 values, (15a) order); None = at rest at the world origin, zero
    # bias (world frame = initial robot pose) and d* = d_star_m.
    initial_state: tuple[float, ...] | None = None
    # Late samples (module doc): 0 = paper mode; > 0 = history mode, the time span [s] of
    # stamps kept for rewinding. A sample later than the horizon [s] is rejected.
    history_length_s: float = 0.0
    out_of_order_horizon_s: float = 0.5
    # Stamp offsets [s] subtracted from each stream's stamps (gyro, encoder, vision): the
    # sample is placed at its capture time, stamp - offset (module doc). Zeros = off.
    time_offsets_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    # Mahalanobis gates [sigma] per sensor group (module doc); inf = off.
    gyro_rejection_threshold: float = math.inf
    encoder_rejection_threshold: float = math.inf
    vision_velocity_rejection_threshold: float = math.inf
    vision_pose_rejection_threshold: float = math.inf


#: Sensor groups of the Mahalanobis gate, in metrics order.
GATE_GROUPS = ("gyro", "encoder", "vision_velocity", "vision_pose")


class _Saved(NamedTuple):
    """The filter's state just before one sample (history mode): everything a rewind
    restores. Arrays are the committed ones (never mutated in place after a commit)."""

    x: np.ndarray
    P: np.ndarray
    t_s: float
    d_m: float
    d_var: float
    depth_converged: bool
    mode: EstimatorMode
    anchor_id: int | None
    anchor_pose: tuple[float, float, float] | None
    n_smoothed: int
    last_pose: tuple[float, float, float] | None  # pose buffer entry at t_s (None: empty)
    gate_tested: tuple[int, ...]
    gate_rejected: tuple[int, ...]


class _Entry(NamedTuple):
    """One applied sample of the history and the state just before it."""

    t_s: float
    sample: EncoderSample | GyroSample | VisionSample
    before: _Saved


_POSE_BUFFER_LEN = 1024
# Lower clamp of the depth estimate [m] (not in the paper): a wild (20) measurement must
# not drive d_hat <= 0, which would flip or zero the scaling of every vision row.
D_MIN_M = 0.05


def _stream_name(sample: object) -> str:
    if isinstance(sample, GyroSample):
        return "gyro"
    if isinstance(sample, EncoderSample):
        return "encoder"
    return "vision"


class Ekf:
    """The paper's EKF (6 states, or 7 with d*); see the module docstring."""

    name = "ekf"

    def __init__(self, noise: EkfNoise, options: EkfOptions | None = None) -> None:
        opt = options or EkfOptions()
        self.noise = noise
        self.options = opt
        self._depth_state = opt.estimate_depth and not opt.depth_filter
        self._depth_kf = opt.estimate_depth and opt.depth_filter
        self._coupled = opt.depth_coupled_jacobian and self._depth_state
        n = 7 if self._depth_state else 6
        self._x = np.zeros(n)
        p0 = [
            opt.initial_theta_std_rad,
            opt.initial_bias_std_radps,
            opt.initial_velocity_std,
            opt.initial_pose_std_m,
            opt.initial_pose_std_m,
            opt.initial_velocity_std,
        ]
        if self._depth_state:
            self._x[D] = opt.d_star_m
            p0.append(opt.d_star_std_m)
        self._P = np.diag(np.square(p0))
        if opt.initial_state is not None:
            if len(opt.initial_state) != n:
                raise ValueError(
                    f"initial_state: expected {n} values, got {len(opt.initial_state)}"
                )
            self._x = np.array(opt.initial_state, dtype=float)
        self._d_m = opt.d_star_m  # known depth, or the 1-D KF's estimate
        self._d_var = opt.d_star_std_m**2 if self._depth_kf else 0.0
        self._t = opt.t0_s
        self.late_vision = LateVisionCounter()
        self._depth_converged = not opt.estimate_depth
        self._mode = EstimatorMode.REDUCED
        self._anchor_id: int | None = None
        self._anchor_pose: tuple[float, float, float] | None = None  # (theta, x, y)
        self._pose_t: deque[float] = deque(maxlen=_POSE_BUFFER_LEN)
        self._pose_buf: deque[tuple[float, float, float]] = deque(maxlen=_POSE_BUFFER_LEN)
        self._history: list[StateEstimate] = []
        self._pose_idx = np.ix_([X, Y, TH], [X, Y, TH])
        self._q = (noise.q_omega, noise.q_v, noise.q_bias, noise.q_depth, opt.paper_literal_F)
        if not (opt.history_length_s >= 0.0 and opt.out_of_order_horizon_s >= 0.0):
            raise ValueError("history_length_s and out_of_order_horizon_s must be >= 0")
        # Mahalanobis gates, GATE_GROUPS order; tested / rejected counts (part of the
        # state: a rewind restores them, so a re-applied sample is not counted twice).
        self._gate_k = (
            opt.gyro_rejection_threshold,
            opt.encoder_rejection_threshold,
            opt.vision_velocity_rejection_threshold,
            opt.vision_pose_rejection_threshold,
        )
        if not all(k > 0.0 for k in self._gate_k):
            raise ValueError("rejection thresholds must be > 0 (inf = off)")
        if len(opt.time_offsets_s) != 3 or not all(
            math.isfinite(o) and o >= 0.0 for o in opt.time_offsets_s
        ):
            raise ValueError(f"time_offsets_s: three finite offsets >= 0, got {opt.time_offsets_s}")
        self._offsets_on = any(o > 0.0 for o in opt.time_offsets_s)
        if self._offsets_on and opt.history_length_s <= 0.0:
            raise ValueError(
                "time_offsets_s needs history_length_s > 0 (the corrected stamps are out of "
                "order across streams; the paper mode cannot place them)"
            )
        self._gate_tested = (0, 0, 0, 0)
        self._gate_rejected = (0, 0, 0, 0)
        # History mode: applied samples with the state before each, oldest first.
        self._hist: deque[_Entry] | None = deque() if opt.history_length_s > 0.0 else None
        #: Arrival counters of samples older than the newest (not rewound).
        self.out_of_order = {
            "accepted": 0,
            "accepted_as_current": 0,
            "rejected_too_old": 0,
            "rejected_out_of_order": 0,
            "rejected_before_history": 0,
        }
        #: History-mode cost: rewinds, samples re-applied, largest history length.
        self.rewinds = 0
        self.reapplied_samples = 0
        self.max_history_samples = 0

    # ------------------------------------------------------------------ accessors
    @property
    def x(self) -> np.ndarray:
        """Copy of the state vector (15a), shape (6,) or (7,)."""
        return self._x.copy()

    @property
    def P(self) -> np.ndarray:
        """Copy of the covariance, shape (n, n)."""
        return self._P.copy()

    @property
    def t_s(self) -> float:
        return self._t

    @property
    def d_star_m(self) -> float:
        return float(self._x[D]) if self._depth_state else self._d_m

    @property
    def d_star_var_m2(self) -> float:
        return float(self._P[D, D]) if self._depth_state else self._d_var

    @property
    def depth_converged(self) -> bool:
        return self._depth_converged

    # ------------------------------------------------------------------ protocol
    def feed(self, sample: EncoderSample | GyroSample | VisionSample) -> None:
        """Predict to the sample's time and update with its rows (see module doc)."""
        t = self._validate(sample)
        if self._offsets_on:
            sample = self._at_capture_time(sample)
            t = float(sample.t_s)
        if t >= self._t:
            self._apply_recorded(sample)
            return
        stream = _stream_name(sample)
        lateness = self._t - t
        opt = self.options
        if lateness > opt.out_of_order_horizon_s:
            self.out_of_order["rejected_too_old"] += 1
            raise SampleError(
                f"{stream} sample at t={t:.6f} s is {1e3 * lateness:.1f} ms older than the "
                f"newest sample t={self._t:.6f} s, beyond the out-of-order horizon "
                f"{opt.out_of_order_horizon_s:g} s (rejected, state unchanged)"
            )
        if self._hist is None:
            if not isinstance(sample, VisionSample):
                self.out_of_order["rejected_out_of_order"] += 1
                raise SampleError(
                    f"{stream} sample at t={t:.6f} s is older than the last sample "
                    f"t={self._t:.6f} s (out of order; the paper-mode EKF applies only late "
                    "vision, as current: history_length_s > 0 inserts it at its time)"
                )
            # Late vision sample: applied as if current (the paper's behaviour).
            self._apply(as_current(sample, self._t))
            self.out_of_order["accepted_as_current"] += 1
            self.late_vision.add(lateness)
            return
        self._insert_late(sample, t, stream)
        self.out_of_order["accepted"] += 1
        if isinstance(sample, VisionSample):
            self.late_vision.add(lateness)

    def _at_capture_time(
        self, sample: EncoderSample | GyroSample | VisionSample
    ) -> EncoderSample | GyroSample | VisionSample:
        """``sample`` moved to its capture time: stamp minus its stream's offset (a vision
        sample's anchor time too: the anchor frame was stamped with the same offset)."""
        g, e, v = self.options.time_offsets_s
        if isinstance(sample, GyroSample):
            return dataclasses.replace(sample, t_s=sample.t_s - g) if g else sample
        if isinstance(sample, EncoderSample):
            return dataclasses.replace(sample, t_s=sample.t_s - e) if e else sample
        if not v:
            return sample
        return dataclasses.replace(sample, t_s=sample.t_s - v, anchor_t_s=sample.anchor_t_s - v)

    def _apply_recorded(self, sample: EncoderSample | GyroSample | VisionSample) -> None:
        """Apply an in-order sample; in history mode save it with the state before it."""
        if self._hist is None:
            self._apply(sample)
            return
        before = self._save()
        self._apply(sample)
        self._hist.append(_Entry(float(sample.t_s), sample, before))
        self._prune()

    def _insert_late(
        self, sample: EncoderSample | GyroSample | VisionSample, t: float, stream: str
    ) -> None:
        """History mode: rewind to just before ``t``, apply ``sample``, re-apply the rest."""
        hist = self._hist
        assert hist is not None
        i = len(hist)
        while i > 0 and hist[i - 1].t_s > t:  # same stamp: after those already applied
            i -= 1
        if i == 0 and (not hist or hist[0].before.t_s > t):
            self.out_of_order["rejected_before_history"] += 1
            raise SampleError(
                f"{stream} sample at t={t:.6f} s is older than the EKF's history "
                f"(history_length_s = {self.options.history_length_s:g} s, oldest saved "
                f"state t={hist[0].before.t_s if hist else self._t:.6f} s): rejected, "
                "state unchanged"
            )
        later = [hist[j] for j in range(i, len(hist))]
        now = self._save()
        now_pose = (
            deque(self._pose_t, self._pose_t.maxlen),
            deque(self._pose_buf, self._pose_buf.maxlen),
        )
        now_smoothed = self._history[later[0].before.n_smoothed :]
        self._restore(later[0].before)
        redo: list[_Entry] = []
        try:
            for s in (sample, *(e.sample for e in later)):
                before = self._save()
                self._apply(s)
                redo.append(_Entry(float(s.t_s), s, before))
        except SampleError as exc:
            self._restore(now)
            self._pose_t, self._pose_buf = now_pose
            del self._history[later[0].before.n_smoothed :]
            self._history.extend(now_smoothed)
            raise SampleError(
                f"{stream} sample at t={t:.6f} s: inserting it at its time failed "
                f"({exc}); rejected, state unchanged"
            ) from None
        for _ in range(len(later)):
            hist.pop()
        hist.extend(redo)
        self.rewinds += 1
        self.reapplied_samples += len(later)
        self._prune()

    def _prune(self) -> None:
        """Drop saved samples stamped more than ``history_length_s`` before the newest."""
        hist = self._hist
        assert hist is not None
        t_min = self._t - self.options.history_length_s
        while hist and hist[0].t_s < t_min:
            hist.popleft()
        self.max_history_samples = max(self.max_history_samples, len(hist))

    def _save(self) -> _Saved:
        return _Saved(
            self._x,
            self._P,
            self._t,
            self._d_m,
            self._d_var,
            self._depth_converged,
            self._mode,
            self._anchor_id,
            self._anchor_pose,
            len(self._history),
            self._pose_buf[-1] if self._pose_t and self._pose_t[-1] == self._t else None,
            self._gate_tested,
            self._gate_rejected,
        )

    def _restore(self, s: _Saved) -> None:
        """Back to a saved state: the pose buffer loses the entries after ``s.t_s`` (and
        gets back its entry at ``s.t_s``), the smoothed list its later estimates."""
        self._x, self._P, self._t = s.x, s.P, s.t_s
        self._d_m, self._d_var = s.d_m, s.d_var
        self._depth_converged, self._mode = s.depth_converged, s.mode
        self._anchor_id, self._anchor_pose = s.anchor_id, s.anchor_pose
        self._gate_tested, self._gate_rejected = s.gate_tested, s.gate_rejected
        while self._pose_t and self._pose_t[-1] >= s.t_s:
            self._pose_t.pop()
            self._pose_buf.pop()
        if s.last_pose is not None:
            self._pose_t.append(s.t_s)
            self._pose_buf.append(s.last_pose)
        del self._history[s.n_smoothed :]

    def _gate(
        self,
        group: int,
        rows: list[Row],
        x: np.ndarray,
        P: np.ndarray,
        tested: list[int],
        rejected: list[int],
    ) -> bool:
        """True if the rows of sensor group ``group`` pass its Mahalanobis gate (module
        doc): sqrt(y^T S^-1 y) <= threshold, y = z - h(x), S = H P H^T + R (15b)."""
        k = self._gate_k[group]
        if not rows or k == math.inf:
            return True
        z, hx, H, R = rows_to_dense(rows, x.shape[0])
        y = z - hx  # y = z - h(x)  (15b)
        for i, r in enumerate(rows):
            if r.angle:
                y[i] = math.remainder(y[i], 2.0 * math.pi)
        S = H @ P @ H.T + R  # S = H P H' + R
        d2 = float(y @ np.linalg.solve(S, y))  # squared Mahalanobis distance
        tested[group] += 1
        if d2 <= k * k:
            return True
        rejected[group] += 1
        return False

    def _apply(self, sample: EncoderSample | GyroSample | VisionSample) -> None:
        """Predict to the (validated, in-order) sample's time, gate and update with its
        rows, commit; raises SampleError with the state unchanged."""
        t = float(sample.t_s)
        q_omega, q_v, q_bias, q_depth, literal = self._q
        x, P = predict(self._x, self._P, t - self._t, q_omega, q_v, q_bias, q_depth, literal)
        d_var = self._d_var + q_depth * (t - self._t) if self._depth_kf else self._d_var
        d_hat = float(x[D]) if self._depth_state else self._d_m
        d_new = self._d_m
        tested, rejected = list(self._gate_tested), list(self._gate_rejected)
        pose_applied = False
        if isinstance(sample, GyroSample):
            rows = gyro_rows(x, sample.omega_radps, self.noise)
            if not self._gate(0, rows, x, P, tested, rejected):
                rows = []
        elif isinstance(sample, EncoderSample):
            rows = encoder_rows(x, sample.omega_radps, sample.v_mps, sample.dt_s, self.noise)
            if not self._gate(1, rows, x, P, tested, rejected):
                rows = []
        else:
            vel_rows, pose_rows, anchor_now, y_d = self._vision_rows(sample, x, d_hat)
            if not self._gate(2, vel_rows, x, P, tested, rejected):
                vel_rows = []
            # the pose group is gated on its three homography rows; the depth row (20) of
            # the same homography goes with them
            if pose_rows and not self._gate(3, pose_rows[:3], x, P, tested, rejected):
                pose_rows, y_d = [], None
            pose_applied = bool(pose_rows)
            rows = vel_rows + pose_rows
            if y_d is not None and self._depth_kf:
                d_new, d_var = depth_mod.depth_kf_update(self._d_m, d_var, *y_d)
        if rows:
            update_rows_inplace(x, P, rows, x.copy())  # x, P are fresh arrays from predict
        if self._depth_state and x[D] < D_MIN_M:
            x[D] = D_MIN_M
        if self._depth_kf:
            d_new = max(d_new, D_MIN_M)
        if not (np.isfinite(x).all() and np.isfinite(P).all() and P.diagonal().min() >= 0.0):
            # A backstop behind the boundary checks (issue 17 fuzzing): values within
            # the limits can still overflow in combination (a huge v over a huge dt).
            raise SampleError(
                f"{type(sample).__name__} at t={t:.6f} s would make the filter state "
                "non-finite (rejected, state unchanged)"
            )
        # ---- commit (nothing above mutates self)
        self._x, self._P, self._t = x, P, t
        self._d_m, self._d_var = d_new, d_var
        self._gate_tested, self._gate_rejected = tuple(tested), tuple(rejected)
        if self._pose_t and self._pose_t[-1] == t:
            self._pose_buf[-1] = (float(x[TH]), float(x[X]), float(x[Y]))
        else:
            self._pose_t.append(t)
            self._pose_buf.append((float(x[TH]), float(x[X]), float(x[Y])))
        if isinstance(sample, VisionSample):
            self._after_vision(sample, anchor_now, pose_applied)
        if (
            not self._depth_converged
            and self.d_star_var_m2 <= self.options.depth_converged_std_m**2
        ):
            self._depth_converged = True
        h = self.options.history
        if h == "all" or (h == "vision" and isinstance(sample, VisionSample)):
            self._history.append(self._make_estimate(self._x, self._P, t))

    def estimate(self, t_s: float | None = None) -> StateEstimate:
        """Current estimate, extrapolated to ``t_s`` with the motion model (state unchanged)."""
        if t_s is None or t_s == self._t:
            return self._make_estimate(self._x, self._P, self._t)
        if not math.isfinite(t_s) or t_s < self._t:
            raise SampleError(
                f"estimate requested at t={t_s!r} s, before the last sample t={self._t:.6f} s"
            )
        q_omega, q_v, q_bias, q_depth, literal = self._q
        x, P = predict(self._x, self._P, t_s - self._t, q_omega, q_v, q_bias, q_depth, literal)
        return self._make_estimate(x, P, t_s)

    def smoothed(self) -> list[StateEstimate]:
        """Filtered history (see ``history`` option); a new list, oldest first."""
        return list(self._history)

    # ------------------------------------------------------------------ internals
    def _validate(self, sample: object) -> float:
        """Check a sample's values (not its order); returns its time."""
        if isinstance(sample, GyroSample):
            check_finite("gyro", sample.t_s, omega_radps=sample.omega_radps)
        elif isinstance(sample, EncoderSample):
            check_finite(
                "encoder",
                sample.t_s,
                dt_s=sample.dt_s,
                v_mps=sample.v_mps,
                omega_radps=sample.omega_radps,
            )
            if sample.dt_s <= 0.0:
                raise SampleError(
                    f"encoder sample at t={sample.t_s:.6f} s: dt_s = {sample.dt_s!r} <= 0"
                )
        elif isinstance(sample, VisionSample):
            check_finite("vision", sample.t_s)
            if sample.pose_valid:
                check_finite(
                    "vision",
                    sample.t_s,
                    anchor_t_s=sample.anchor_t_s,
                    world_x_over_d=sample.world_x_over_d,
                    world_y_over_d=sample.world_y_over_d,
                    world_theta_rad=sample.world_theta_rad,
                    rel_x_over_d=sample.rel_x_over_d,
                    rel_y_over_d=sample.rel_y_over_d,
                )
            if sample.velocity_valid:
                check_finite(
                    "vision",
                    sample.t_s,
                    omega_radps=sample.omega_radps,
                    v_over_d_per_s=sample.v_over_d_per_s,
                )
        else:
            raise SampleError(f"ekf: unknown sample type {type(sample).__name__}")
        return float(sample.t_s)

    def _vision_rows(
        self, s: VisionSample, x: np.ndarray, d_hat: float
    ) -> tuple[list[Row], list[Row], bool, tuple[float, float] | None]:
        """Velocity rows and pose rows (theta_d, x_d, y_d, then the depth row (20) if
        any) of one vision sample, whether the anchor is (re)set now, and (20)."""
        opt = self.options
        infl = 1.0 if self._depth_converged else opt.depth_unconverged_inflation
        vel_rows: list[Row] = []
        rows: list[Row] = []
        if s.velocity_valid:
            vel_rows = vision_velocity_rows(
                x,
                s.omega_radps,
                s.v_over_d_per_s,
                d_hat,
                self.noise,
                infl if opt.depth_inflate_v_c else 1.0,
                self._coupled,
            )
        anchor_now = False
        y_d = None
        if s.pose_valid:
            rows += vision_pose_rows(
                x,
                s.world_theta_rad,
                s.world_x_over_d,
                s.world_y_over_d,
                d_hat,
                self.noise,
                infl,
                self._coupled,
            )
            anchor_now = s.chain_event or s.anchor_id != self._anchor_id
            if opt.estimate_depth and not anchor_now and self._anchor_pose is not None:
                th_a, x_a, y_a = self._anchor_pose
                T = depth_mod.translation_in_anchor(float(x[X]), float(x[Y]), x_a, y_a, th_a)
                y_d = depth_mod.depth_measurement(
                    T,
                    (s.rel_x_over_d, s.rel_y_over_d),
                    self.noise.sigma_depth_meas_m,
                    self.noise.sigma_xy_d_over_d,
                    d_hat,
                    opt.depth_min_baseline_over_d,
                )
                if y_d is not None and self._depth_state:
                    rows.append(Row("y_d_depth", y_d[0], float(x[D]), ((D, 1.0),), y_d[1]))
        return vel_rows, rows, anchor_now, y_d

    def _after_vision(self, s: VisionSample, anchor_now: bool, pose_applied: bool) -> None:
        # FULL when this sample's pose rows were applied (a gated pose: REDUCED); the
        # feature set's anchor is tracked for every valid pose, gated or not.
        self._mode = EstimatorMode.FULL if pose_applied else EstimatorMode.REDUCED
        if s.pose_valid and anchor_now:
            self._anchor_id = s.anchor_id
            self._anchor_pose = self._pose_at(s.anchor_t_s)

    # ------------------------------------------------------------------ counters
    @property
    def history_samples(self) -> int:
        """Samples held for rewinding (0 in paper mode)."""
        return len(self._hist) if self._hist is not None else 0

    def gate_counts(self) -> dict[str, dict[str, int]]:
        """Mahalanobis gate: per sensor group, samples tested and rejected."""
        return {
            g: {"tested": self._gate_tested[i], "rejected": self._gate_rejected[i]}
            for i, g in enumerate(GATE_GROUPS)
        }

    def extra_metrics(self) -> dict[str, object]:
        """What metrics.json reports of late, out-of-order and gated samples:
        ``out_of_order`` (arrival counts), ``gating`` (per sensor group: threshold
        [sigma], None = off; tested; rejected) and ``ekf_history`` (history mode:
        length [s], rewinds, samples re-applied, largest history)."""
        gating = self.gate_counts()
        for i, g in enumerate(GATE_GROUPS):
            k = self._gate_k[i]
            gating[g]["threshold_sigma"] = k if math.isfinite(k) else None  # type: ignore[assignment]
        return {
            "out_of_order": dict(self.out_of_order),
            "gating": gating,
            "ekf_history": {
                "history_length_s": self.options.history_length_s,
                "rewinds": self.rewinds,
                "reapplied_samples": self.reapplied_samples,
                "max_history_samples": self.max_history_samples,
            },
        }

    def _pose_at(self, t_s: float) -> tuple[float, float, float] | None:
        """Filter pose (theta, x, y) at the buffered time nearest ``t_s`` (None if older)."""
        if not self._pose_t or t_s < self._pose_t[0] - 1e-6:
            return None
        i = bisect.bisect_left(self._pose_t, t_s)
        if i >= len(self._pose_t):
            return self._pose_buf[-1]
        if i > 0 and t_s - self._pose_t[i - 1] < self._pose_t[i] - t_s:
            i -= 1
        return self._pose_buf[i]

    def _make_estimate(self, x: np.ndarray, P: np.ndarray, t_s: float) -> StateEstimate:
        d_m = float(x[D]) if self._depth_state else self._d_m
        d_var = float(P[D, D]) if self._depth_state else self._d_var
        return StateEstimate(
            t_s=t_s,
            x_m=float(x[X]),
            y_m=float(x[Y]),
            theta_rad=float(x[TH]),
            v_mps=float(x[V]),
            omega_radps=float(x[W]),
            gyro_bias_radps=float(x[B]),
            d_star_m=d_m,
            P_pose=P[self._pose_idx],  # fancy indexing: a copy
            d_star_var_m2=d_var,
            mode=self._mode,
        )
