"""graphnav's extensions of the paper's EKF: late samples, stamp offsets, gates, the
sensor model, absolute yaw, ZUPT and gaps.

:class:`GraphnavEkf` wraps :class:`ekf_reference.ekf.Ekf` (the paper's filter, samples
in time order only) and implements the Estimator protocol:

* A sample older than the newest applied one and later than ``out_of_order_horizon_s``
  is rejected (SampleError, counted). Within the horizon: in paper mode
  (``history_length_s = 0``) a late vision sample is applied as if current
  (``as_current``) and a late encoder / gyro sample is rejected; in history mode the
  filter keeps the last ``history_length_s`` of samples with their states, and a late
  sample rewinds to its stamp and re-applies the later ones (equal to in order).
* ``time_offsets_s`` (history mode only): stamps minus the stream's calibrated offset.
* The sensor model (graphnav.estimators.noise): [estimator.fuse]'s masks and, with
  noise_from = "message", each sample's own variance as its R entry, through the paper's
  row gate (``Ekf.step``).
* Mahalanobis gates per sensor group (``ROW_GROUPS``) on sqrt(y' S^-1 y), S = H P H' + R
  (15b); inf = off.
* Absolute yaw and ZUPT (graphnav/estimators/ekf_absolute.py); a sample more than
  ``max_gap_s`` after the newest restarts the filter (``gap_restarts``).
* ``twist_from_first_sample``: v and omega start at their first measurement
  (:func:`seed_twist`), for a log that may start in motion.

Counters: :meth:`GraphnavEkf.extra_metrics`. Rationale: docs/design/estimators.md.
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ekf_reference.ekf import ROW_GROUPS, Ekf, EkfState
from ekf_reference.model import B, Row, V, W, rows_to_dense
from ekf_reference.params import EkfNoise, EkfOptions
from graphnav.config.absolute import OrientationParams, ZuptParams
from graphnav.core.measurements import (
    EncoderSample,
    GyroSample,
    LateVisionCounter,
    OrientationSample,
    SampleError,
    StateEstimate,
    VisionSample,
    as_current,
    stream_name,
    validate_sample,
)
from graphnav.estimators.ekf_absolute import AbsoluteState, EkfAbsolute
from graphnav.estimators.noise import (
    MessageCounts,
    SensorModel,
    encoder_stds,
    message_var,
    scaled_encoder,
)

__all__ = ["EkfExtensions", "GraphnavEkf", "innovation_distance2", "seed_twist"]

_Sample = EncoderSample | GyroSample | VisionSample | OrientationSample


@dataclass(frozen=True)
class EkfExtensions:
    """What graphnav adds to the paper's filter (module docstring); none is in the paper.

    ``history_length_s`` [s]: 0 = paper mode, > 0 = history mode (the span of stamps
    kept for rewinding). ``out_of_order_horizon_s`` [s]: the largest lateness
    accepted. ``time_offsets_s``: (gyro, encoder, vision) [s] subtracted from the
    stamps, zeros = off. ``*_rejection_threshold`` [sigma]: the gates, inf = off.
    ``max_gap_s`` [s]: a sample more than this after the newest restarts the filter
    from its last estimate (:meth:`GraphnavEkf._restart_after_gap`), 0 = off.
    ``twist_from_first_sample``: v and omega start at the first fused sample that
    measures each (:func:`seed_twist`), not at the prior 0 (False: the paper's start).
    """

    history_length_s: float
    out_of_order_horizon_s: float
    time_offsets_s: tuple[float, float, float]
    gyro_rejection_threshold: float
    encoder_rejection_threshold: float
    vision_velocity_rejection_threshold: float
    vision_pose_rejection_threshold: float
    max_gap_s: float
    twist_from_first_sample: bool

    def __post_init__(self) -> None:
        if not (self.history_length_s >= 0.0 and self.out_of_order_horizon_s >= 0.0):
            raise ValueError("history_length_s and out_of_order_horizon_s must be >= 0")
        if not all(k > 0.0 for k in self.thresholds):
            raise ValueError("rejection thresholds must be > 0 (inf = off)")
        if len(self.time_offsets_s) != 3 or not all(
            math.isfinite(o) and o >= 0.0 for o in self.time_offsets_s
        ):
            raise ValueError(
                f"time_offsets_s: three finite offsets >= 0, got {self.time_offsets_s}"
            )
        if any(o > 0.0 for o in self.time_offsets_s) and self.history_length_s <= 0.0:
            raise ValueError(
                "time_offsets_s needs history_length_s > 0 (the corrected stamps are out of "
                "order across streams; the paper mode cannot place them)"
            )

    @property
    def thresholds(self) -> tuple[float, float, float, float]:
        """The gate thresholds [sigma] in ``ROW_GROUPS`` order."""
        return (
            self.gyro_rejection_threshold,
            self.encoder_rejection_threshold,
            self.vision_velocity_rejection_threshold,
            self.vision_pose_rejection_threshold,
        )


def innovation_distance2(rows: list[Row], x: np.ndarray, P: np.ndarray) -> float:
    """Squared Mahalanobis distance y' S^-1 y of ``rows`` at the predicted (x, P):
    y = z - h(x) (angle rows wrapped), S = H P H' + R (15b)."""
    z, hx, H, R = rows_to_dense(rows, x.shape[0])
    y = z - hx  # y = z - h(x)  (15b)
    for i, r in enumerate(rows):
        if r.angle:
            y[i] = math.remainder(y[i], 2.0 * math.pi)
    S = H @ P @ H.T + R  # S = H P H' + R
    return float(y @ np.linalg.solve(S, y))


def seed_twist(x: np.ndarray, P: np.ndarray, rows: list[Row]) -> tuple[np.ndarray, np.ndarray]:
    """(x, P) with the twist states that ``rows`` measure started at the measurement:
    the Kalman update of (15b) in the limit of a diffuse prior on that state. Row
    omega_g = omega + b (var r): omega = z - b, cov(omega, s) = -P[B, s] for every
    other state s, var(omega) = P[B, B] + r; rows omega_w, v_w (var r): the state = z,
    uncorrelated, variance r. The other states are unchanged."""
    x, P = x.copy(), P.copy()
    for r in rows:
        i = W if r.name in ("omega_g", "omega_w") else V
        cross = -P[B, :] if r.name == "omega_g" else np.zeros(P.shape[0])
        var = r.var + (P[B, B] if r.name == "omega_g" else 0.0)
        x[i] = r.z - (x[B] if r.name == "omega_g" else 0.0)
        P[i, :] = cross
        P[:, i] = cross
        P[i, i] = var
    return x, P


class _Saved(NamedTuple):
    """The state just before one sample: the filter's, the gate counts, absolute yaw's
    and the ZUPT's, and the twist states not yet seeded."""

    ekf: EkfState
    gate_tested: tuple[int, ...]
    gate_rejected: tuple[int, ...]
    absolute: AbsoluteState
    unseeded: frozenset[str]


class _Entry(NamedTuple):
    """One applied sample of the history and the state just before it."""

    t_s: float
    sample: _Sample
    before: _Saved


class GraphnavEkf:
    """The paper's EKF with graphnav's extensions (module docstring)."""

    name = "ekf"

    def __init__(
        self,
        noise: EkfNoise,
        options: EkfOptions,
        extensions: EkfExtensions,
        absolute: tuple[OrientationParams, ZuptParams] | None = None,
        sensors: SensorModel | None = None,
    ) -> None:
        """``absolute``: [estimator.orientation] and [estimator.zupt] (None: off).
        ``sensors``: the run's sensor model for its masks and per-sample variances
        (None: every field fused with the figures of ``noise``, the paper's filter)."""
        self._ekf = Ekf(noise, options)
        self.extensions = extensions
        self.absolute = EkfAbsolute(*(absolute or (OrientationParams(), ZuptParams())))
        self.sensors = sensors
        self.late_vision = LateVisionCounter()
        self._gate_k = extensions.thresholds
        per_sample = sensors is not None and sensors.per_sample
        masked = sensors is not None and not sensors.fuses_everything
        self._message_counts = MessageCounts() if per_sample else None
        #: The twist states still to start at their first measurement (seed_twist).
        self._unseeded = (
            frozenset(("v_w", "omega")) if extensions.twist_from_first_sample else frozenset()
        )
        self._hook_on = (
            any(k != math.inf for k in self._gate_k) or per_sample or masked or bool(self._unseeded)
        )
        self._offsets_on = any(o > 0.0 for o in extensions.time_offsets_s)
        # the history still starts at the filter's initial state (no entry dropped, no
        # restart): a sample older than it moves the start back (_insert_late)
        self._hist_from_start = True
        # tested / rejected per group: part of the state (a rewind restores them, so a
        # re-applied sample is not counted twice)
        self._gate_tested = (0, 0, 0, 0)
        self._gate_rejected = (0, 0, 0, 0)
        # History mode: applied samples with the state before each, oldest first.
        self._hist: deque[_Entry] | None = deque() if extensions.history_length_s > 0.0 else None
        #: Arrival counters of samples older than the newest.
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
        #: Restarts after a gap longer than ``max_gap_s`` (:meth:`_restart_after_gap`).
        self.gap_restarts = 0

    # ------------------------------------------------------------------ the filter
    @property
    def noise(self) -> EkfNoise:
        return self._ekf.noise

    @property
    def options(self) -> EkfOptions:
        return self._ekf.options

    @property
    def x(self) -> np.ndarray:
        """Copy of the state vector (15a)."""
        return self._ekf.x

    @property
    def P(self) -> np.ndarray:
        """Copy of the covariance."""
        return self._ekf.P

    @property
    def t_s(self) -> float:
        return self._ekf.t_s

    @property
    def d_star_m(self) -> float:
        return self._ekf.d_star_m

    @property
    def d_star_var_m2(self) -> float:
        return self._ekf.d_star_var_m2

    @property
    def depth_converged(self) -> bool:
        return self._ekf.depth_converged

    def estimate(self, t_s: float | None = None) -> StateEstimate:
        """The filter's estimate extrapolated to ``t_s`` (``Ekf.estimate``), in the
        reported frame (``start_at_first_yaw``: the yaw source's)."""
        return self.absolute.reported(self._ekf.estimate(t_s))

    def smoothed(self) -> list[StateEstimate]:
        """The filtered history (``Ekf.smoothed``), in the reported frame."""
        return [self.absolute.reported(e) for e in self._ekf.smoothed()]

    # ------------------------------------------------------------------ protocol
    def feed(self, sample: _Sample) -> None:
        """Validate, place at the capture time, then apply, insert or reject (module doc)."""
        validate_sample(sample)
        if isinstance(sample, OrientationSample) and not self.absolute.arrived(sample):
            return  # orientation fusion off: ignored, counted
        if self._message_counts is not None:
            self._message_counts.add(sample)
        if isinstance(sample, EncoderSample) and self.sensors is not None:
            sample = scaled_encoder(self.sensors, sample)
        if self._offsets_on:
            sample = self._at_capture_time(sample)
        t = float(sample.t_s)
        now = self._ekf.t_s
        if t >= now:
            if 0.0 < self.extensions.max_gap_s < t - now:
                self._restart_after_gap()
            self._apply_recorded(sample)
            return
        stream = stream_name(sample)
        lateness = now - t
        horizon = self.extensions.out_of_order_horizon_s
        if lateness > horizon:
            self.out_of_order["rejected_too_old"] += 1
            raise SampleError(
                f"{stream} sample at t={t:.6f} s is {1e3 * lateness:.1f} ms older than the "
                f"newest sample t={now:.6f} s, beyond the out-of-order horizon "
                f"{horizon:g} s (rejected, state unchanged)"
            )
        if self._hist is None:
            if not isinstance(sample, VisionSample):
                self.out_of_order["rejected_out_of_order"] += 1
                raise SampleError(
                    f"{stream} sample at t={t:.6f} s is older than the last sample "
                    f"t={now:.6f} s (out of order; the paper-mode EKF applies only late "
                    "vision, as current: history_length_s > 0 inserts it at its time)"
                )
            self._step(as_current(sample, now))  # the paper's behaviour
            self.out_of_order["accepted_as_current"] += 1
            self.late_vision.add(lateness)
            return
        self._insert_late(sample, t, stream)
        self.out_of_order["accepted"] += 1
        if isinstance(sample, VisionSample):
            self.late_vision.add(lateness)

    # ------------------------------------------------------------------ internals
    def _restart_after_gap(self) -> None:
        """Before a sample more than ``max_gap_s`` after the newest, as the smoother
        does (docs/design/smoother_conditioning.md "Gaps"): the filter restarts from its
        last estimate and covariance, which the next step's prediction (15a) carries
        over the gap (mean: the unicycle at constant twist; covariance: F P F' + Q(gap),
        the process noise integrated over the gap); the vision anchor is forgotten (the
        next vision sample opens a new one) and so is the history (no rewind across
        the gap). Counted in ``gap_restarts``."""
        state = self._ekf.save()
        self._ekf.restore(state._replace(anchor_id=None, anchor_pose=None))
        if self._hist is not None:
            self._hist.clear()
        self._hist_from_start = False
        self.gap_restarts += 1

    def _step(self, sample: _Sample) -> None:
        """One in-order step of the filter through the gates; counts committed with it."""
        if isinstance(sample, OrientationSample):
            self.absolute.yaw_step(self._ekf, sample)
            return
        if self.absolute.odometry_hooks:
            before = self._save()
            try:
                sample = self.absolute.before_odometry(self._ekf, sample)
                self._step_paper(sample)
            except SampleError:
                self._restore(before)
                raise
            self.absolute.after_odometry(sample)
            return
        self._step_paper(sample)

    def _step_paper(self, sample: EncoderSample | GyroSample | VisionSample) -> None:
        """The paper's step of ``sample`` through the row hook (masks, the sample's own
        variances, gates); gate counts committed with it."""
        if not self._hook_on:
            self._ekf.step(sample)
            return
        k_sigma = self._gate_k
        tested, rejected = list(self._gate_tested), list(self._gate_rejected)
        seeds: list[Row] = []

        def gate(group: int, rows: list[Row], x: np.ndarray, P: np.ndarray) -> bool:
            if self.sensors is not None and not self._fused_rows(group, rows, sample):
                return False
            if self._unseeded and group < 2:  # gyro, encoder: the twist's first rows
                seeds.extend(r for r in rows if _twist_state(r) in self._unseeded)
                rows[:] = [r for r in rows if _twist_state(r) not in self._unseeded]
                if not rows:
                    return False
            k = k_sigma[group]
            if k == math.inf:
                return True
            d2 = innovation_distance2(rows, x, P)
            tested[group] += 1
            if d2 <= k * k:
                return True
            rejected[group] += 1
            return False

        self._ekf.step(sample, gate)
        self._gate_tested, self._gate_rejected = tuple(tested), tuple(rejected)
        if seeds:
            state = self._ekf.save()
            x, P = seed_twist(state.x, state.P, seeds)
            self._ekf.restore(state._replace(x=x, P=P))
            self._unseeded = self._unseeded - {_twist_state(r) for r in seeds}

    def _fused_rows(self, group: int, rows: list[Row], sample: _Sample) -> bool:
        """Apply the sensor model to a group's ``rows`` in place: drop the masked
        encoder rows and give the others the variance of
        graphnav.estimators.noise.encoder_stds (the fused fields' (16), or the sample's
        own), a gyro row the sample's own variance where it gives one (noise_from =
        "message"). False: nothing of the group is fused."""
        m = self.sensors
        assert m is not None
        if group == 2 or group == 3:  # vision velocity, vision pose
            return m.vision.fuse_velocity if group == 2 else m.vision.fuse_pose
        if group == 0 and not m.gyro.fuse:
            return False
        if group == 1 and (m.per_sample or not (m.encoder.fuse_v and m.encoder.fuse_omega)):
            assert isinstance(sample, EncoderSample)
            sv, sw = encoder_stds(m, sample)
            keep = {"v_w": (m.encoder.fuse_v, sv * sv), "omega_w": (m.encoder.fuse_omega, sw * sw)}
            rows[:] = [r._replace(var=keep[r.name][1]) for r in rows if keep[r.name][0]]
        elif group == 0 and m.per_sample:
            var = message_var(_own_var(sample), m.message_var_floor)
            if var is not None:
                rows[:] = [r._replace(var=var) for r in rows]
        return bool(rows)

    def _at_capture_time(self, sample: _Sample) -> _Sample:
        """``sample`` moved to its capture time: stamp minus its stream's offset (a vision
        sample's anchor time too: the anchor frame was stamped with the same offset)."""
        g, e, v = self.extensions.time_offsets_s
        if isinstance(sample, GyroSample | OrientationSample):  # one IMU message: one stamp
            return dataclasses.replace(sample, t_s=sample.t_s - g) if g else sample
        if isinstance(sample, EncoderSample):
            return dataclasses.replace(sample, t_s=sample.t_s - e) if e else sample
        if not v:
            return sample
        return dataclasses.replace(sample, t_s=sample.t_s - v, anchor_t_s=sample.anchor_t_s - v)

    def _save(self) -> _Saved:
        return _Saved(
            self._ekf.save(),
            self._gate_tested,
            self._gate_rejected,
            self.absolute.state,
            self._unseeded,
        )

    def _restore(self, s: _Saved) -> None:
        self._ekf.restore(s.ekf)
        self._gate_tested, self._gate_rejected = s.gate_tested, s.gate_rejected
        self.absolute.state = s.absolute
        self._unseeded = s.unseeded

    def _apply_recorded(self, sample: _Sample) -> None:
        """Apply an in-order sample; in history mode save it with the state before it."""
        if self._hist is None:
            self._step(sample)
            return
        before = self._save()
        self._step(sample)
        self._hist.append(_Entry(float(sample.t_s), sample, before))
        self._prune()

    def _insert_late(self, sample: _Sample, t: float, stream: str) -> None:
        """History mode: rewind to just before ``t``, apply ``sample``, re-apply the rest
        in stamp order (samples of equal stamps keep their arrival order); if any of them
        is rejected on the way, the whole insertion is undone and the sample rejected."""
        hist = self._hist
        assert hist is not None
        i = len(hist)
        while i > 0 and hist[i - 1].t_s > t:  # same stamp: after those already applied
            i -= 1
        if i == 0 and hist and hist[0].before.ekf.t_s > t and self._hist_from_start:
            # a stream whose offset moved it before the first sample applied (stamp
            # offsets): the initial state, a prior, holds as well at the earlier time
            first = hist[0]
            start = first.before._replace(ekf=first.before.ekf._replace(t_s=t))
            hist[0] = first._replace(before=start)
        if i == 0 and (not hist or hist[0].before.ekf.t_s > t):
            self.out_of_order["rejected_before_history"] += 1
            oldest = hist[0].before.ekf.t_s if hist else self._ekf.t_s
            raise SampleError(
                f"{stream} sample at t={t:.6f} s is older than the EKF's history "
                f"(history_length_s = {self.extensions.history_length_s:g} s, oldest saved "
                f"state t={oldest:.6f} s): rejected, state unchanged"
            )
        later = [hist[j] for j in range(i, len(hist))]
        now = self._save()
        kept = self._ekf.buffers(later[0].before.ekf.n_filtered)
        self._restore(later[0].before)
        redo: list[_Entry] = []
        try:
            for s in (sample, *(e.sample for e in later)):
                before = self._save()
                self._step(s)
                redo.append(_Entry(float(s.t_s), s, before))
        except SampleError as exc:
            self._restore(now)
            self._ekf.restore_buffers(kept)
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
        t_min = self._ekf.t_s - self.extensions.history_length_s
        while hist and hist[0].t_s < t_min:
            hist.popleft()
            self._hist_from_start = False
        self.max_history_samples = max(self.max_history_samples, len(hist))

    # ------------------------------------------------------------------ counters
    @property
    def history_samples(self) -> int:
        """Samples held for rewinding (0 in paper mode)."""
        return len(self._hist) if self._hist is not None else 0

    def gate_counts(self) -> dict[str, dict[str, int]]:
        """Mahalanobis gate: per sensor group, samples tested and rejected."""
        return {
            g: {"tested": self._gate_tested[i], "rejected": self._gate_rejected[i]}
            for i, g in enumerate(ROW_GROUPS)
        }

    def extra_metrics(self) -> dict[str, object]:
        """What metrics.json reports: ``sensor_model`` (the figures told, their sources,
        the masks, with noise_from = "message" the per-field counts of samples whose own
        variance was used or not), ``out_of_order`` (arrival counts), ``gap_restarts``,
        ``gating`` (per sensor group: threshold [sigma], None = off; tested; rejected)
        and ``ekf_history`` (history mode: length [s], rewinds, samples re-applied,
        largest history)."""
        gating = self.gate_counts()
        for i, g in enumerate(ROW_GROUPS):
            k = self._gate_k[i]
            gating[g]["threshold_sigma"] = k if math.isfinite(k) else None  # type: ignore[assignment]
        out: dict[str, object] = {}
        if self.sensors is not None:
            report = self.sensors.report()
            if self._message_counts is not None:
                report["message_variances"] = self._message_counts.counts
            out["sensor_model"] = report
        return {
            **self.absolute.metrics(),
            **out,
            "out_of_order": dict(self.out_of_order),
            "gap_restarts": self.gap_restarts,
            "gating": gating,
            "ekf_history": {
                "history_length_s": self.extensions.history_length_s,
                "rewinds": self.rewinds,
                "reapplied_samples": self.reapplied_samples,
                "max_history_samples": self.max_history_samples,
            },
        }


def _twist_state(row: Row) -> str:
    """The twist state a gyro / encoder row measures: "omega" or "v_w"."""
    return "omega" if row.name in ("omega_g", "omega_w") else "v_w"


def _own_var(sample: _Sample) -> float:
    """A gyro sample's own variance (NaN: none, or not a gyro sample)."""
    return sample.omega_var_rad2ps2 if isinstance(sample, GyroSample) else math.nan
