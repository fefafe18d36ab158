"""Absolute yaw and zero-velocity updates in graphnav's EKF (none is in the paper).

:class:`EkfAbsolute` is what :class:`graphnav.estimators.ekf_extensions.GraphnavEkf`
calls: an OrientationSample becomes one absolute-yaw row (absolute_yaw.py), and during
standstill (zupt.py) the two zero-velocity rows precede each gyro sample's row. Both
are applied by :func:`step_rows`: the paper's predict (15a) to the sample's time and a
sequential update (15b) with graphnav's rows, committed through the paper's filter's
``save`` / ``restore``, so the paper's class stays as it is. Its state
(:class:`AbsoluteState`) is immutable, saved with the filter's for history-mode rewinds.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple, TypeVar

import numpy as np

from ekf_reference.ekf import D_MIN_M, Ekf
from ekf_reference.filter import predict, update_rows_inplace
from ekf_reference.model import TH, D, Row, X, Y
from graphnav.config.absolute import OrientationParams, ZuptParams
from graphnav.core.measurements import (
    EncoderSample,
    GyroSample,
    OrientationSample,
    SampleError,
    StateEstimate,
)
from graphnav.estimators import absolute_yaw as ay
from graphnav.estimators import zupt

__all__ = ["AbsoluteState", "EkfAbsolute", "step_rows"]

_S = TypeVar("_S")


class AbsoluteState(NamedTuple):
    """Absolute yaw's state and counts, the newest orientation's pitch [rad], the
    standstill detector, the ZUPTs applied."""

    yaw: ay.YawState
    pitch_rad: float
    standstill: zupt.Standstill
    zupt_updates: int


def step_rows(ekf: Ekf, t_s: float, rows_at: Callable[[np.ndarray, np.ndarray], list[Row]]) -> int:
    """Predict the paper's filter to ``t_s`` (>= its time) (15a), apply the rows
    ``rows_at(x, P)`` builds at the predicted state (15b), commit; returns how many
    rows. SampleError, state unchanged, when the result would not be finite."""
    s = ekf.save()
    n, o = ekf.noise, ekf.options
    dt = t_s - s.t_s
    x, P = predict(s.x, s.P, dt, n.q_omega, n.q_v, n.q_bias, n.q_depth, o.paper_literal_F)
    rows = rows_at(x, P)
    if rows:
        update_rows_inplace(x, P, rows, x.copy())  # x, P: fresh arrays from predict
    if x.shape[0] > D and x[D] < D_MIN_M:  # the paper's clamp of the depth state
        x[D] = D_MIN_M
    if not (np.isfinite(x).all() and np.isfinite(P).all() and P.diagonal().min() >= 0.0):
        raise SampleError(f"update at t={t_s:.6f} s would make the filter state non-finite")
    d_var = s.d_var + n.q_depth * dt if o.estimate_depth and o.depth_filter else s.d_var
    pose = (float(x[TH]), float(x[X]), float(x[Y]))
    ekf.restore(s._replace(x=x, P=P, t_s=t_s, d_var=d_var, last_pose=pose))
    return len(rows)


class EkfAbsolute:
    """The EKF's absolute yaw and ZUPT (module docstring); both off by default."""

    def __init__(self, orientation: OrientationParams, zupt_params: ZuptParams) -> None:
        self.orientation = orientation
        self.zupt = zupt_params
        k = orientation.yaw_rejection_threshold
        self._k_sigma = k if k > 0.0 else float("inf")
        self.state = AbsoluteState(ay.YAW_START, 0.0, zupt.MOVING, 0)
        #: Whether odometry samples pass :meth:`before_odometry` / :meth:`after_odometry`.
        self.odometry_hooks = zupt_params.enabled or (
            orientation.enabled and orientation.project_speed_by_pitch
        )
        self.received = 0  # orientation samples fed (arrival counts: not rewound)
        self.ignored = 0  # ... of them ignored with orientation fusion off

    def arrived(self, sample: OrientationSample) -> bool:
        """Count an orientation sample; False when fusion is off (ignored, counted)."""
        self.received += 1
        if not self.orientation.enabled:
            self.ignored += 1
        return self.orientation.enabled

    def yaw_step(self, ekf: Ekf, sample: OrientationSample) -> None:
        """The first sample sets the reference offset (the state is not changed); each
        later one is an absolute-yaw row at its time, through the gate when it is on."""
        yaw = self.state.yaw
        if yaw.offset_rad is None:
            theta_hat = ekf.estimate(sample.t_s).theta_rad  # the filter's heading then
            offset = ay.reference_offset(sample.yaw_rad, theta_hat)
            yaw = yaw._replace(offset_rad=offset)
            self.state = self.state._replace(yaw=yaw, pitch_rad=sample.pitch_rad)
            return
        z = ay.measured_theta(sample, yaw.offset_rad)
        var = ay.yaw_variance(sample, self.orientation.yaw_std_floor_rad)
        tested = rejected = 0

        def rows_at(x: np.ndarray, P: np.ndarray) -> list[Row]:
            nonlocal tested, rejected
            if self._k_sigma != float("inf"):
                tested = 1
                if not ay.gate_passes(z - float(x[TH]), float(P[TH, TH]) + var, self._k_sigma):
                    rejected = 1
                    return []
            return [ay.yaw_row(x, z, var)]

        used = step_rows(ekf, sample.t_s, rows_at)
        counts = yaw._replace(
            used=yaw.used + used, tested=yaw.tested + tested, rejected=yaw.rejected + rejected
        )
        self.state = self.state._replace(yaw=counts, pitch_rad=sample.pitch_rad)

    def before_odometry(self, ekf: Ekf, sample: _S) -> _S:
        """Before the paper's step of a sample: at standstill, the zero-velocity rows at
        a gyro sample's time (its gyro row then measures the bias); an encoder sample
        is returned with its speed projected by the pitch when that is on."""
        st = self.state
        if isinstance(sample, EncoderSample):
            o = self.orientation
            on = o.enabled and o.project_speed_by_pitch
            return ay.project_speed(sample, st.pitch_rad) if on else sample
        if (
            self.zupt.enabled
            and isinstance(sample, GyroSample)
            and zupt.at_standstill(st.standstill, sample.t_s, self.zupt)
        ):
            step_rows(ekf, sample.t_s, lambda x, P: zupt.zupt_rows(x, self.zupt))
            self.state = st._replace(zupt_updates=st.zupt_updates + 1)
        return sample

    def after_odometry(self, sample: object) -> None:
        """After the paper's step of a sample: an encoder sample moves the
        standstill detector."""
        if self.zupt.enabled and isinstance(sample, EncoderSample):
            still = zupt.standstill_after(self.state.standstill, sample, self.zupt)
            self.state = self.state._replace(standstill=still)

    def reported(self, est: StateEstimate) -> StateEstimate:
        """``est`` in the reported frame (``start_at_first_yaw``: the yaw source's)."""
        return ay.rotate_estimate(est, ay.output_angle(self.orientation, self.state.yaw))

    def metrics(self) -> dict[str, object]:
        """metrics.json's ``absolute_yaw`` and ``zupt`` (one update: one gyro sample)."""
        return {
            "absolute_yaw": ay.yaw_metrics(
                self.orientation, self.state.yaw, self.received, self.ignored
            ),
            "zupt": zupt.zupt_metrics(self.zupt, self.state.zupt_updates, "gyro sample"),
        }
