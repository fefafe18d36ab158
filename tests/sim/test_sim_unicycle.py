"""Unicycle (1a)-(1c): exact arcs, limits, wheel-speed round trip, World motion."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from sim_helpers import NOISE_FREE, make_cfg

from graphnav.core.measurements import ControlCommand
from graphnav.sim.unicycle import apply_limits, body_twist, integrate_arc, wheel_speeds
from graphnav.sim.world import World


def test_closes_a_circle_of_radius_v_over_omega() -> None:
    v, w = 0.3, 0.5
    period = 2 * math.pi / w
    n = 997
    x = y = th = 0.0
    pts = []
    for _ in range(n):
        x, y, th = integrate_arc(x, y, th, v, w, period / n)
        pts.append((x, y))
    assert math.hypot(x, y) < 1e-9 and abs(th) < 1e-9
    centre = np.array([0.0, v / w])  # CCW turn: centre to the left
    r = np.linalg.norm(np.array(pts) - centre, axis=1)
    np.testing.assert_allclose(r, v / w, atol=1e-9)


finite = st.floats(-1.0, 1.0, allow_nan=False)


@settings(max_examples=50, deadline=None)
@given(finite, finite, st.floats(-3.1, 3.1), st.floats(-0.8, 0.8), st.floats(-2.0, 2.0),
       st.floats(0.001, 2.0), st.integers(2, 40))  # fmt: skip
def test_split_arcs_equal_one_arc(x, y, th, v, w, dt, n) -> None:
    """Exactness: n sub-steps give the same pose as one step (constant twist)."""
    one = integrate_arc(x, y, th, v, w, dt)
    xs, ys, ths = x, y, th
    for _ in range(n):
        xs, ys, ths = integrate_arc(xs, ys, ths, v, w, dt / n)
    np.testing.assert_allclose([xs, ys], one[:2], atol=1e-9)
    assert abs(math.remainder(ths - one[2], 2 * math.pi)) < 1e-9


def test_small_omega_branch_is_continuous() -> None:
    a = integrate_arc(0.1, 0.2, 0.3, 0.5, 1.0001e-6 / 0.5, 0.5)
    b = integrate_arc(0.1, 0.2, 0.3, 0.5, 0.9999e-6 / 0.5, 0.5)
    np.testing.assert_allclose(a, b, atol=1e-12)


def test_limits_and_wheel_speed_round_trip() -> None:
    assert apply_limits(2.0, -9.0, 0.75, 1.5) == (0.75, -1.5)
    vl, vr = wheel_speeds(0.2, 0.7, 0.381)
    assert vr > vl  # CCW turn: right wheel faster (erratum 1)
    np.testing.assert_allclose(body_twist(vl, vr, 0.381), (0.2, 0.7))


def test_world_drives_a_circle_and_saturates() -> None:
    cfg = make_cfg(NOISE_FREE)
    world = World(cfg, 0, render=False)
    v, w = 0.2, 0.4
    period = 2 * math.pi / w
    samples = world.advance(period, ControlCommand(0.0, v, w))
    truth = world.truth()
    assert math.hypot(truth.x_m, truth.y_m) < 1e-6
    assert truth.v_mps == v and truth.omega_radps == w
    gt = [s for s in samples if type(s).__name__ == "GroundTruthSample"]
    r = [math.hypot(s.x_m, s.y_m - v / w) for s in gt]
    np.testing.assert_allclose(r, v / w, atol=1e-9)
    world.advance(period + 1.0, ControlCommand(period, 5.0, 0.0))
    assert world.truth().v_mps == cfg.robot.v_max_mps
