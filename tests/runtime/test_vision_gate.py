"""The vision-pose gate (graphnav/runtime/vision_gate.py) and the frozen-frame guard."""

from __future__ import annotations

import math

import numpy as np
import pytest

from graphnav.core.measurements import CameraFrame, StateEstimate, VisionSample
from graphnav.runtime.frame_guard import FrozenFrameGuard
from graphnav.runtime.vision_gate import VisionGate


def _vs(x_over_d=0.0, y_over_d=0.0, th=0.0, t=1.0):
    return VisionSample(t, 1, 0.0, False, x_over_d, y_over_d, th, x_over_d, y_over_d, th,
                        0.0, 0.0, 0.0, True, True)  # fmt: skip


def _est(P):
    return StateEstimate(1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 2.0, P_pose=P)


def test_nis_against_a_hand_computation():
    g = VisionGate(10.0, 3, sigma_xy_over_d=0.01, sigma_theta_rad=0.02)
    P = np.diag([0.0004, 0.0009, 0.0001])
    # e = (0.05 * 2, 0, 0.1); S = P + diag((0.02)^2, (0.02)^2, 0.02^2)
    nis = g.nis(_vs(0.05, 0.0, 0.1), _est(P))
    assert nis == pytest.approx(0.1**2 / (0.0004 + 0.0004) + 0.1**2 / (0.0001 + 0.0004))
    # the heading residual is wrapped
    assert g.nis(_vs(0.0, 0.0, 2 * math.pi - 0.01), _est(P)) == pytest.approx(0.01**2 / 0.0005)
    assert math.isnan(g.nis(_vs(), _est(np.full((3, 3), np.nan))))


def test_gate_rejects_outliers_and_reaccepts_a_consistent_run():
    g = VisionGate(10.0, 3, sigma_xy_over_d=0.01, sigma_theta_rad=0.02)
    P = np.diag([1e-4, 1e-4, 1e-4])
    assert g.apply(_vs(0.001), _est(P)).pose_valid
    out = [g.apply(_vs(0.3), _est(P)) for _ in range(5)]
    # 3 gated in a row, then open until a pose passes again (re-localisation)
    assert [o.pose_valid for o in out] == [False, False, False, True, True]
    assert g.apply(_vs(0.001), _est(P)).pose_valid and not g.relocalising
    assert not g.apply(_vs(0.3), _est(P)).pose_valid  # closed again
    assert out[0].reason.startswith("gated: pose NIS") and out[0].velocity_valid
    # a non-finite pose passes through untouched (the estimator rejects it); found by
    # the fault catalogue (samples_nan_inf: math.remainder(inf) raised in the gate)
    bad = _vs(0.0, 0.0, math.inf)
    assert g.apply(bad, _est(P)) is bad
    off = VisionGate(0.0, 3, 0.01, 0.02)
    assert off.apply(_vs(0.3), _est(P)).pose_valid


def test_frozen_frame_guard():
    g = FrozenFrameGuard(True)
    im = np.arange(12, dtype=np.uint8).reshape(3, 4)
    assert not g.frame_repeated(CameraFrame(0.0, 0, im))
    assert g.frame_repeated(CameraFrame(0.1, 1, im.copy()))
    assert not g.frame_repeated(CameraFrame(0.2, 2, im + 1))
    vs = g.frozen_sample(0.3)
    assert not vs.pose_valid and not vs.velocity_valid and "frozen" in vs.reason
    assert not FrozenFrameGuard(False).frame_repeated(CameraFrame(0.1, 1, im))
    ideal = FrozenFrameGuard(True)
    assert not ideal.sample_repeated(_vs(0.1))
    assert ideal.sample_repeated(_vs(0.1, t=1.1))
