"""graphnav's extensions of the paper's EKF: late samples, stamp offsets and gates.

:class:`GraphnavEkf` wraps :class:`ekf_reference.ekf.Ekf` (the paper's filter, which
takes samples in time order only) and implements the Estimator protocol:

* A sample older than the newest applied one (by its lateness) and later than
  ``out_of_order_horizon_s`` is rejected (SampleError naming the reason, counted in
  ``out_of_order["rejected_too_old"]``). Within the horizon: in paper mode
  (``history_length_s = 0``) a late vision sample is applied as if current
  (``as_current``, the paper's behaviour) and a late encoder / gyro sample is
  rejected; in history mode (``history_length_s > 0``) the filter keeps every applied
  sample of the last ``history_length_s`` of stamps with the state just before it,
  and a late sample rewinds to its stamp, is applied there, and every later sample is
  applied again, so that the result equals the in-order one exactly.
* ``time_offsets_s`` (history mode only): each stream's stamps minus its calibrated
  offset, the capture time.
* Mahalanobis gates per sensor group (``ROW_GROUPS``): a group whose innovation
  distance sqrt(y' S^-1 y), S = H P H' + R (15b), exceeds its threshold [sigma] is not
  applied and counted in ``gating``; inf = off.
* A sample more than ``max_gap_s`` after the newest restarts the filter from its last
  estimate (``gap_restarts``).

Counters in :meth:`GraphnavEkf.extra_metrics` (metrics.json). Why and how, with the
caveats of gating an overconfident filter: docs/design/estimators.md.
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ekf_reference.ekf import ROW_GROUPS, Ekf, EkfState
from ekf_reference.model import Row, rows_to_dense
from ekf_reference.params import EkfNoise, EkfOptions
from graphnav.core.measurements import (
    EncoderSample,
    GyroSample,
    LateVisionCounter,
    SampleError,
    StateEstimate,
    VisionSample,
    as_current,
    stream_name,
    validate_sample,
)

__all__ = ["EkfExtensions", "GraphnavEkf", "innovation_distance2"]

_Sample = EncoderSample | GyroSample | VisionSample


@dataclass(frozen=True)
class EkfExtensions:
    """What graphnav adds to the paper's filter (module docstring); none is in the paper.

    ``history_length_s`` [s]: 0 = paper mode, > 0 = history mode (the span of stamps
    kept for rewinding). ``out_of_order_horizon_s`` [s]: the largest lateness
    accepted. ``time_offsets_s``: (gyro, encoder, vision) [s] subtracted from the
    stamps, zeros = off. ``*_rejection_threshold`` [sigma]: the gates, inf = off.
    ``max_gap_s`` [s]: a sample more than this after the newest restarts the filter
    from its last estimate (:meth:`GraphnavEkf._restart_after_gap`), 0 = off.
    """

    history_length_s: float
    out_of_order_horizon_s: float
    time_offsets_s: tuple[float, float, float]
    gyro_rejection_threshold: float
    encoder_rejection_threshold: float
    vision_velocity_rejection_threshold: float
    vision_pose_rejection_threshold: float
    max_gap_s: float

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


class _Saved(NamedTuple):
    """The state just before one sample: the filter's and the gate counts."""

    ekf: EkfState
    gate_tested: tuple[int, ...]
    gate_rejected: tuple[int, ...]


class _Entry(NamedTuple):
    """One applied sample of the history and the state just before it."""

    t_s: float
    sample: _Sample
    before: _Saved


class GraphnavEkf:
    """The paper's EKF with graphnav's extensions (module docstring)."""

    name = "ekf"

    def __init__(self, noise: EkfNoise, options: EkfOptions, extensions: EkfExtensions) -> None:
        self._ekf = Ekf(noise, options)
        self.extensions = extensions
        self.late_vision = LateVisionCounter()
        self._gate_k = extensions.thresholds
        self._gates_on = any(k != math.inf for k in self._gate_k)
        self._offsets_on = any(o > 0.0 for o in extensions.time_offsets_s)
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
        """The filter's estimate extrapolated to ``t_s`` (``Ekf.estimate``)."""
        return self._ekf.estimate(t_s)

    def smoothed(self) -> list[StateEstimate]:
        """The filtered history (``Ekf.smoothed``)."""
        return self._ekf.smoothed()

    # ------------------------------------------------------------------ protocol
    def feed(self, sample: _Sample) -> None:
        """Validate, place at the capture time, then apply, insert or reject (module doc)."""
        validate_sample(sample)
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
        self.gap_restarts += 1

    def _step(self, sample: _Sample) -> None:
        """One in-order step of the filter through the gates; counts committed with it."""
        if not self._gates_on:
            self._ekf.step(sample)
            return
        k_sigma = self._gate_k
        tested, rejected = list(self._gate_tested), list(self._gate_rejected)

        def gate(group: int, rows: list[Row], x: np.ndarray, P: np.ndarray) -> bool:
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

    def _at_capture_time(self, sample: _Sample) -> _Sample:
        """``sample`` moved to its capture time: stamp minus its stream's offset (a vision
        sample's anchor time too: the anchor frame was stamped with the same offset)."""
        g, e, v = self.extensions.time_offsets_s
        if isinstance(sample, GyroSample):
            return dataclasses.replace(sample, t_s=sample.t_s - g) if g else sample
        if isinstance(sample, EncoderSample):
            return dataclasses.replace(sample, t_s=sample.t_s - e) if e else sample
        if not v:
            return sample
        return dataclasses.replace(sample, t_s=sample.t_s - v, anchor_t_s=sample.anchor_t_s - v)

    def _save(self) -> _Saved:
        return _Saved(self._ekf.save(), self._gate_tested, self._gate_rejected)

    def _restore(self, s: _Saved) -> None:
        self._ekf.restore(s.ekf)
        self._gate_tested, self._gate_rejected = s.gate_tested, s.gate_rejected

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
        """What metrics.json reports of late, out-of-order and gated samples:
        ``out_of_order`` (arrival counts), ``gap_restarts``, ``gating`` (per sensor
        group: threshold [sigma], None = off; tested; rejected) and ``ekf_history``
        (history mode: length [s], rewinds, samples re-applied, largest history)."""
        gating = self.gate_counts()
        for i, g in enumerate(ROW_GROUPS):
            k = self._gate_k[i]
            gating[g]["threshold_sigma"] = k if math.isfinite(k) else None  # type: ignore[assignment]
        return {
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
