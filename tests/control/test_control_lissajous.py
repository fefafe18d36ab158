"""The Lissajous test path (Section V-A, Fig. 6), this project's reconstruction
(docs/design/runtime.md, "Path following")."""

import math

import numpy as np
import pytest

from control.lissajous import lissajous_path, lissajous_waypoints


def test_eight_points_with_the_centre_twice():
    wp = lissajous_waypoints(1.0, 0.5, (1.5, 1.5))
    assert wp.shape == (8, 2)
    np.testing.assert_allclose(wp[0], [1.5, 1.5])
    np.testing.assert_allclose(wp[4], [1.5, 1.5])
    # extremes: x in {C-Ax, C+Ax}, y in {C-Ay, C+Ay}
    assert wp[:, 0].min() == pytest.approx(0.5) and wp[:, 0].max() == pytest.approx(2.5)
    assert wp[:, 1].min() == pytest.approx(1.0) and wp[:, 1].max() == pytest.approx(2.0)


def test_lengths_and_circuits():
    path = lissajous_path()
    assert path.closed and path.laps == 3
    assert path.length_m == pytest.approx(6.1, abs=0.05)  # ~6.1 m per circuit
    assert path.total_length_m == pytest.approx(18.3, abs=0.15)  # the paper's ~18 m


def test_start_pose_is_off_the_curve_and_joins_it_nearly_along_plus_x():
    path = lissajous_path()
    c = path.position(0.0)
    np.testing.assert_allclose(c, [1.5, 1.5], atol=1e-12)  # s = 0 is the centre C
    s0 = float(path.project(np.zeros(2)))
    g = path.evaluate(s0)
    assert math.hypot(float(g.x_m), float(g.y_m)) > 1.0  # the robot starts off the curve
    assert abs(float(g.theta_rad)) < math.radians(40)  # about -35 deg: joins naturally


def test_figure_eight_turns_both_ways_equally():
    path = lissajous_path()
    s = np.linspace(0.0, path.length_m, 4000, endpoint=False)
    k = path.evaluate(s).kappa_per_m
    ds = path.length_m / len(s)
    assert np.sum(k) * ds == pytest.approx(0.0, abs=1e-3)  # net rotation 0 per circuit
    assert np.sum(np.abs(k)) * ds > 2 * math.pi  # but it turns CW and CCW
    assert (k > 0).any() and (k < 0).any()
