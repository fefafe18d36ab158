"""Revisits (vision/revisit.py): the predicted homography inverts the decomposition, the
store picks the right anchor, and on rendered images a circle driven twice closes on
its first anchors with the truth's relative pose, leaving the chain (17) unchanged."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from ceiling_render import CeilingRenderer
from hypothesis import given, settings
from hypothesis import strategies as st

from graphnav.core.measurements import CameraFrame
from vision.chain import relative_robot_pose, robot_camera_rotation
from vision.frontend import Frontend
from vision.homography import decompose_known_normal
from vision.params import RevisitParams, VisionParams
from vision.revisit import (
    AnchorStore,
    StoredAnchor,
    predicted_pixel_homography,
    relative_pose,
)

D = 2.22
K = np.array([[500.0, 0.0, 319.5], [0.0, 500.0, 239.5], [0.0, 0.0, 1.0]])


@settings(max_examples=60, deadline=None)
@given(
    x=st.floats(-0.3, 0.3),
    y=st.floats(-0.3, 0.3),
    th=st.floats(-math.pi, math.pi),
    yaw=st.floats(-0.05, 0.05),
)
def test_predicted_homography_decomposes_to_the_pose(x, y, th, yaw) -> None:
    Rrc = robot_camera_rotation(yaw)
    G = predicted_pixel_homography((x, y, th), K, Rrc)
    H = np.linalg.solve(K, G) @ K
    R, t_over_d = decompose_known_normal(H, np.array([0.0, 0.0, 1.0]))
    got = relative_robot_pose(R, t_over_d, Rrc)
    assert got[0] == pytest.approx(x, abs=1e-9)
    assert got[1] == pytest.approx(y, abs=1e-9)
    assert math.remainder(got[2] - th, 2 * math.pi) == pytest.approx(0.0, abs=1e-9)


def test_relative_pose_is_inverse_composition() -> None:
    a, b = (1.0, 2.0, 0.5), (1.3, 2.4, -0.2)
    r = relative_pose(a, b)
    c, s = math.cos(a[2]), math.sin(a[2])
    back = (a[0] + c * r[0] - s * r[1], a[1] + s * r[0] + c * r[1], a[2] + r[2])
    assert back == pytest.approx(b)


def _anchor(i: int, t: float, world) -> StoredAnchor:
    return StoredAnchor(i, t, np.zeros((2, 2), np.uint8), np.zeros((0, 2), np.float32), world)


def test_store_picks_the_nearest_old_enough_anchor_within_the_gates() -> None:
    store = AnchorStore(RevisitParams(enabled=True, min_age_s=5.0, max_anchors=3))
    store.add(_anchor(0, 0.0, (0.10, 0.0, 0.0)))
    store.add(_anchor(1, 1.0, (0.02, 0.0, 0.0)))  # nearest
    store.add(_anchor(2, 2.0, (0.0, 0.01, math.radians(90))))  # heading gate
    store.add(_anchor(3, 9.0, (0.0, 0.0, 0.0)))  # too young; evicts anchor 0
    assert len(store) == 3
    assert store.candidate((0.0, 0.0, 0.0), 10.0).anchor_id == 1
    assert store.candidate((1.0, 0.0, 0.0), 10.0) is None  # beyond max_offset_over_d
    assert store.candidate((0.0, 0.0, 0.0), 5.5) is None  # none old enough


@pytest.fixture(scope="module")
def circle_twice():
    """A circle of radius 0.5 m driven twice (13.5 s): the second lap passes the first
    lap's anchors. Returns truth (t, poses), samples with and without revisits."""
    ceiling = CeilingRenderer.make(np.random.default_rng(11))
    v, om = 0.4, 0.8
    t = np.arange(0.0, 13.5, 1 / 30)
    poses = np.column_stack([v / om * np.sin(om * t), v / om * (1 - np.cos(om * t)), om * t])
    rng = np.random.default_rng(5)
    images = [ceiling.render(*p, rng) for p in poses]
    out = {}
    for enabled in (False, True):
        params = dataclasses.replace(
            VisionParams(), revisit=RevisitParams(enabled=enabled, min_age_s=4.0)
        )
        fe = Frontend(params, ceiling.K, (640, 480))
        frames = [CameraFrame(float(ti), i, im) for i, (ti, im) in enumerate(zip(t, images))]
        out[enabled] = ([fe.process(f) for f in frames], fe)
    return t, poses, out


def test_second_lap_closes_on_first_lap_anchors_with_the_true_pose(circle_twice) -> None:
    t, poses, out = circle_twice
    samples, fe = out[True]
    revisits = [s for s in samples if s.has_revisit]
    assert len(revisits) >= 3, fe.revisit_counts
    assert all(s.chain_event for s in revisits)
    for s in revisits:
        assert s.t_s - s.revisit_anchor_t_s >= 4.0
        i_old = int(np.argmin(np.abs(t - s.revisit_anchor_t_s)))
        i_new = int(np.argmin(np.abs(t - s.t_s)))
        truth = relative_pose(tuple(poses[i_old]), tuple(poses[i_new]))
        got = (s.revisit_rel_x_over_d * D, s.revisit_rel_y_over_d * D, s.revisit_rel_theta_rad)
        assert math.hypot(got[0] - truth[0], got[1] - truth[1]) < 0.005  # m
        assert abs(math.remainder(got[2] - truth[2], 2 * math.pi)) < math.radians(0.3)
    assert fe.revisit_counts["matched"] == len(revisits)


def test_revisits_leave_the_chain_unchanged(circle_twice) -> None:
    _, _, out = circle_twice
    plain, with_revisits = out[False][0], out[True][0]
    assert not any(s.has_revisit for s in plain)
    for a, b in zip(plain, with_revisits, strict=True):
        fields = ("anchor_id", "world_x_over_d", "world_y_over_d", "world_theta_rad")
        want = [getattr(a, f) for f in fields]
        assert [getattr(b, f) for f in fields] == pytest.approx(want, nan_ok=True)
