"""The paper's EKF (Section IV): a thin stateful class over the pure model and steps.

:class:`Ekf` implements the ``graphnav.core.measurements.Estimator`` protocol:

* ``feed(sample)``: samples in non-decreasing time (equal stamps are fine: the dt = 0
  predict is skipped). Each is predicted to its own time (15a) and updated with its
  own rows of (15b) only. A bad sample (``validate_sample``), an older one or an
  unknown type raise ``SampleError`` naming the stream and time, state unchanged.
  Encoder samples carry the mean velocity over (t_s - dt_s, t_s], used as the
  velocity at t_s (the paper has no interval model either).
* ``estimate(t_s)``: the estimate extrapolated with the motion model to ``t_s``
  (>= the last sample's time); the state is not changed.
* ``smoothed()``: the filtered history (``EkfOptions.history``).

Reduced system (IV-A): one filter whose measurement set shrinks instead of a copy
without vision rows; ``mode`` is REDUCED until the first applied vision pose and
whenever the newest vision sample's pose rows were not applied. Depth (IV-B): known,
the 7th state (19)/(20), or the separate 1-D filter; the anchor pose of (20) is the
filter's pose at the anchor frame's time (a short pose buffer). Wrappers that rewind
or gate (``graphnav.estimators.ekf_extensions``) use :meth:`Ekf.step` with a row gate
and :meth:`Ekf.save` / :meth:`Ekf.restore`. Rationale: docs/design/estimators.md.
"""

from __future__ import annotations

import bisect
import math
from collections import deque
from collections.abc import Callable
from typing import NamedTuple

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
    vision_pose_rows,
    vision_velocity_rows,
)
from ekf_reference.params import EkfNoise, EkfOptions
from graphnav.core.measurements import (
    EncoderSample,
    EstimatorMode,
    GyroSample,
    SampleError,
    StateEstimate,
    VisionSample,
    stream_name,
    validate_sample,
)

__all__ = ["D_MIN_M", "ROW_GROUPS", "Ekf", "EkfBuffers", "EkfState", "RowGate"]

#: The sensor groups of a sample's rows, by the index a :data:`RowGate` is given.
ROW_GROUPS = ("gyro", "encoder", "vision_velocity", "vision_pose")
#: ``gate(group, rows, x, P) -> bool``: whether the rows of ROW_GROUPS[group], built at
#: the predicted state (x, P), are applied (a vision pose group: its three homography
#: rows, with the depth row (20) of the same sample following their fate).
RowGate = Callable[[int, list[Row], np.ndarray, np.ndarray], bool]

_POSE_BUFFER_LEN = 1024
# Lower clamp of the depth estimate [m] (not in the paper): a wild (20) measurement must
# not drive d_hat <= 0, which would flip or zero the scaling of every vision row.
D_MIN_M = 0.05


def _finite_psd(x: np.ndarray, P: np.ndarray) -> bool:
    """Every entry of x and P finite and P's diagonal >= 0. A finite sum has no inf or
    NaN term, so the element-wise test runs only when a sum is not finite."""
    if math.isfinite(sum(x.tolist())) and math.isfinite(sum(P.ravel().tolist())):
        return min(P.diagonal().tolist()) >= 0.0
    return bool(np.isfinite(x).all() and np.isfinite(P).all() and P.diagonal().min() >= 0.0)


class EkfState(NamedTuple):
    """The filter's state between two samples, everything :meth:`Ekf.restore` sets back.

    Arrays are the committed ones (never mutated in place after a step).
    ``n_filtered``: length of the filtered history; ``last_pose``: the pose buffer's
    entry at ``t_s`` (None: none there).
    """

    x: np.ndarray
    P: np.ndarray
    t_s: float
    d_m: float
    d_var: float
    depth_converged: bool
    mode: EstimatorMode
    anchor_id: int | None
    anchor_pose: tuple[float, float, float] | None
    n_filtered: int
    last_pose: tuple[float, float, float] | None


class EkfBuffers(NamedTuple):
    """Copies of the pose buffer and of the filtered history from ``n_filtered`` on."""

    pose_t: deque[float]
    pose_buf: deque[tuple[float, float, float]]
    n_filtered: int
    filtered: list[StateEstimate]


class Ekf:
    """The paper's EKF (6 states, or 7 with d*); see the module docstring."""

    name = "ekf"

    def __init__(self, noise: EkfNoise, options: EkfOptions) -> None:
        opt = options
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
        self._depth_converged = not opt.estimate_depth
        self._mode = EstimatorMode.REDUCED
        self._anchor_id: int | None = None
        self._anchor_pose: tuple[float, float, float] | None = None  # (theta, x, y)
        self._pose_t: deque[float] = deque(maxlen=_POSE_BUFFER_LEN)
        self._pose_buf: deque[tuple[float, float, float]] = deque(maxlen=_POSE_BUFFER_LEN)
        self._history: list[StateEstimate] = []
        # the estimate of the committed state, built once per state (step and restore
        # reset it; the state's arrays are never changed in place)
        self._now_est: StateEstimate | None = None
        # flat indices into P of the (x, y, theta) block, row-major
        self._pose_flat = np.array([i * n + j for i in (X, Y, TH) for j in (X, Y, TH)])
        self._q = (noise.q_omega, noise.q_v, noise.q_bias, noise.q_depth, opt.paper_literal_F)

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
        """Time of the newest applied sample [s]."""
        return self._t

    @property
    def d_star_m(self) -> float:
        """The depth d* [m]: known, the 7th state or the 1-D filter's estimate."""
        return float(self._x[D]) if self._depth_state else self._d_m

    @property
    def d_star_var_m2(self) -> float:
        """Variance of d* [m^2] (0 when known)."""
        return float(self._P[D, D]) if self._depth_state else self._d_var

    @property
    def depth_converged(self) -> bool:
        """d* has converged (latched; always true when d* is known)."""
        return self._depth_converged

    # ------------------------------------------------------------------ protocol
    def feed(self, sample: EncoderSample | GyroSample | VisionSample) -> None:
        """Validate ``sample``, then :meth:`step` to it (module docstring)."""
        validate_sample(sample)
        if not isinstance(sample, EncoderSample | GyroSample | VisionSample):
            raise SampleError(f"{stream_name(sample)} sample: not one the paper's EKF takes")
        t = float(sample.t_s)
        if t < self._t:
            raise SampleError(
                f"{stream_name(sample)} sample at t={t:.6f} s is older than the last "
                f"sample t={self._t:.6f} s (out of order; rejected, state unchanged)"
            )
        self.step(sample)

    def step(
        self, sample: EncoderSample | GyroSample | VisionSample, gate: RowGate | None = None
    ) -> None:
        """Predict to the time of a validated sample (>= :attr:`t_s`) (15a), update with
        the rows that ``gate`` passes (None: all, the paper's filter) (15b), commit.
        SampleError, state unchanged, when the result would not be finite."""
        t = float(sample.t_s)
        q_omega, q_v, q_bias, q_depth, literal = self._q
        x, P = predict(self._x, self._P, t - self._t, q_omega, q_v, q_bias, q_depth, literal)
        d_var = self._d_var + q_depth * (t - self._t) if self._depth_kf else self._d_var
        d_hat = float(x[D]) if self._depth_state else self._d_m
        d_new = self._d_m
        pose_applied = False
        if isinstance(sample, GyroSample):
            rows = gyro_rows(x, sample.omega_radps, self.noise)
            if gate is not None and not gate(0, rows, x, P):
                rows = []
        elif isinstance(sample, EncoderSample):
            rows = encoder_rows(x, sample.omega_radps, sample.v_mps, sample.dt_s, self.noise)
            if gate is not None and not gate(1, rows, x, P):
                rows = []
        else:
            vel_rows, pose_rows, anchor_now, y_d = self._vision_rows(sample, x, d_hat)
            if gate is not None:
                if vel_rows and not gate(2, vel_rows, x, P):
                    vel_rows = []
                if pose_rows and not gate(3, pose_rows[:3], x, P):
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
        if not _finite_psd(x, P):
            # Values within the sample bounds can still overflow in combination (a huge
            # v over a huge dt): a backstop behind validate_sample.
            raise SampleError(
                f"{type(sample).__name__} at t={t:.6f} s would make the filter state "
                "non-finite (rejected, state unchanged)"
            )
        # ---- commit (nothing above mutates self)
        self._x, self._P, self._t = x, P, t
        self._d_m, self._d_var = d_new, d_var
        xs = x.tolist()
        if self._pose_t and self._pose_t[-1] == t:
            self._pose_buf[-1] = (xs[TH], xs[X], xs[Y])
        else:
            self._pose_t.append(t)
            self._pose_buf.append((xs[TH], xs[X], xs[Y]))
        if isinstance(sample, VisionSample):
            self._after_vision(sample, anchor_now, pose_applied)
        if (
            not self._depth_converged
            and self.d_star_var_m2 <= self.options.depth_converged_std_m**2
        ):
            self._depth_converged = True
        h = self.options.history
        if h == "all" or (h == "vision" and isinstance(sample, VisionSample)):
            self._now_est = self._make_estimate(self._x, self._P, t)
            self._history.append(self._now_est)
        else:
            self._now_est = None

    def estimate(self, t_s: float | None = None) -> StateEstimate:
        """Current estimate, extrapolated to ``t_s`` with the motion model (state unchanged)."""
        if t_s is None or t_s == self._t:
            if self._now_est is None:
                self._now_est = self._make_estimate(self._x, self._P, self._t)
            return self._now_est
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

    # ------------------------------------------------------------------ save / restore
    def save(self) -> EkfState:
        """The state now (cheap: no copies)."""
        return EkfState(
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
        )

    def restore(self, s: EkfState) -> None:
        """Back to a state :meth:`save` returned earlier: the pose buffer loses its
        entries after ``s.t_s`` (and gets back its entry at ``s.t_s``), the filtered
        history its later estimates."""
        self._x, self._P, self._t = s.x, s.P, s.t_s
        self._now_est = None
        self._d_m, self._d_var = s.d_m, s.d_var
        self._depth_converged, self._mode = s.depth_converged, s.mode
        self._anchor_id, self._anchor_pose = s.anchor_id, s.anchor_pose
        while self._pose_t and self._pose_t[-1] >= s.t_s:
            self._pose_t.pop()
            self._pose_buf.pop()
        if s.last_pose is not None:
            self._pose_t.append(s.t_s)
            self._pose_buf.append(s.last_pose)
        del self._history[s.n_filtered :]

    def buffers(self, n_filtered: int) -> EkfBuffers:
        """Copies of what :meth:`restore` cuts back, the filtered history from
        ``n_filtered`` on, for :meth:`restore_buffers`."""
        return EkfBuffers(
            deque(self._pose_t, self._pose_t.maxlen),
            deque(self._pose_buf, self._pose_buf.maxlen),
            n_filtered,
            self._history[n_filtered:],
        )

    def restore_buffers(self, b: EkfBuffers) -> None:
        """The pose buffer and the filtered history as :meth:`buffers` copied them."""
        self._pose_t, self._pose_buf = b.pose_t, b.pose_buf
        del self._history[b.n_filtered :]
        self._history.extend(b.filtered)

    # ------------------------------------------------------------------ internals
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
        xs = x.tolist()
        d_m = xs[D] if self._depth_state else self._d_m
        d_var = P.item(D, D) if self._depth_state else self._d_var
        return StateEstimate(
            t_s=t_s,
            x_m=xs[X],
            y_m=xs[Y],
            theta_rad=xs[TH],
            v_mps=xs[V],
            omega_radps=xs[W],
            gyro_bias_radps=xs[B],
            d_star_m=d_m,
            P_pose=P.take(self._pose_flat).reshape(3, 3),  # a copy
            d_star_var_m2=d_var,
            mode=self._mode,
        )
