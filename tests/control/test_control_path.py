"""Path: signed curvature (erratum 2), arclength (erratum 3), projection, laps, bad input."""

import math

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from scipy.integrate import quad

from control.lissajous import lissajous_path
from control.path import Path, PathError


def circle(radius_m: float, n: int = 64, ccw: bool = True, centre=(0.0, 0.0)) -> Path:
    t = np.linspace(0.0, 2.0 * math.pi, n, endpoint=False)
    if not ccw:
        t = -t
    pts = np.c_[centre[0] + radius_m * np.cos(t), centre[1] + radius_m * np.sin(t)]
    return Path(pts, closed=True)


@pytest.mark.parametrize("radius_m", [0.5, 1.0, 3.0])
@pytest.mark.parametrize("ccw", [True, False])
def test_circle_curvature_is_signed_one_over_r(radius_m, ccw):
    path = circle(radius_m, ccw=ccw)
    g = path.evaluate(np.linspace(0.0, path.length_m, 500))
    expected = (1.0 if ccw else -1.0) / radius_m
    np.testing.assert_allclose(g.kappa_per_m, expected, rtol=2e-3)
    # heading = (position angle) +- 90 deg
    phi = np.arctan2(g.y_m, g.x_m) + (math.pi / 2 if ccw else -math.pi / 2)
    np.testing.assert_allclose(np.angle(np.exp(1j * (g.theta_rad - phi))), 0.0, atol=2e-3)


def test_line_has_zero_curvature_and_constant_heading():
    path = Path(np.array([[0.0, 0.0], [1.0, 1.0], [2.5, 2.5], [4.0, 4.0]]), closed=False)
    g = path.evaluate(np.linspace(0.0, path.length_m, 200))
    np.testing.assert_allclose(g.kappa_per_m, 0.0, atol=1e-9)
    np.testing.assert_allclose(g.theta_rad, math.pi / 4, atol=1e-9)
    assert path.length_m == pytest.approx(4.0 * math.sqrt(2.0), abs=1e-9)


def test_unit_circle_arclength_is_two_pi_within_1mm():
    assert abs(circle(1.0).length_m - 2.0 * math.pi) < 1e-3


def test_arclength_parametrisation_better_than_1mm():
    path = lissajous_path()
    spl = path._spline.derivative(1)
    for s in np.linspace(0.0, path.length_m, 23, endpoint=False):
        u = float(path.u_of_s(s))
        s_true, _ = quad(lambda q: float(np.linalg.norm(spl(q))), 0.0, u, limit=200)
        assert abs(s_true - s) < 1e-6
    # unit speed: |d gamma / ds| = 1 and heading = direction of d gamma / ds
    s = np.linspace(0.1, path.length_m - 0.1, 300)
    h = 1e-5
    d = (path.position(s + h) - path.position(s - h)) / (2 * h)
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0, atol=1e-6)
    theta = path.evaluate(s).theta_rad
    np.testing.assert_allclose(
        np.angle(np.exp(1j * (np.arctan2(d[:, 1], d[:, 0]) - theta))), 0, atol=1e-6
    )


def test_curvature_and_its_derivative_match_finite_differences():
    path = lissajous_path()
    s = np.linspace(0.05, path.length_m - 0.05, 400)
    h = 1e-4
    g = path.evaluate(s)
    dtheta = np.angle(
        np.exp(1j * (path.evaluate(s + h).theta_rad - path.evaluate(s - h).theta_rad))
    )
    np.testing.assert_allclose(dtheta / (2 * h), g.kappa_per_m, atol=1e-5)
    # dkappa/ds jumps at knots (cubic spline): compare where both sides agree
    dk = (path.evaluate(s + h).kappa_per_m - path.evaluate(s - h).kappa_per_m) / (2 * h)
    smooth = (
        np.abs(path.evaluate(s + h).dkappa_ds_per_m2 - path.evaluate(s - h).dkappa_ds_per_m2) < 1e-2
    )
    assert smooth.sum() > 250
    np.testing.assert_allclose(dk[smooth], g.dkappa_ds_per_m2[smooth], atol=1e-4)


@settings(max_examples=50, deadline=None)
@given(
    s=st.floats(0.0, 6.0),
    offset=st.floats(-0.2, 0.2),
)
# near a self-crossing, where the nearest table point is on the other branch:
@example(s=3.046875, offset=0.0)
def test_projection_inverts_a_normal_offset(s, offset):
    path = lissajous_path()
    g = path.evaluate(s)
    xy = np.array([g.x_m - offset * math.sin(g.theta_rad), g.y_m + offset * math.cos(g.theta_rad)])
    s_local = float(path.project(xy, s_hint_m=s + 0.05))
    assert abs(s_local - s) < 1e-6
    # global search: the nearest point of the whole curve is at least as close
    s_global = float(path.project(xy))
    d_global = np.linalg.norm(path.position(s_global) - xy)
    assert d_global <= abs(offset) + 1e-7


def test_closed_path_laps_and_unwrapped_projection():
    path = circle(1.0)
    three = Path(path.waypoints_xy, closed=True, laps=3)
    assert three.total_length_m == pytest.approx(3.0 * three.length_m)
    L = three.length_m
    assert three.lap(2.5 * L) == 2 and three.lap(0.1) == 0
    s_in, lap = three.wrap(2.25 * L)
    assert int(lap) == 2 and float(s_in) == pytest.approx(0.25 * L)
    np.testing.assert_allclose(three.position(2.25 * L), three.position(0.25 * L), atol=1e-12)
    # a local projection near the end of lap 1 stays in lap 1 frame across the seam
    xy = three.position(0.01)
    assert float(three.project(xy, s_hint_m=L - 0.02)) == pytest.approx(L + 0.01, abs=1e-6)


def test_open_path_clamped_end_tangents():
    pts = np.array([[0.0, 0.0], [1.0, 0.5], [2.0, 0.0]])
    path = Path(pts, closed=False, start_heading_rad=0.0, end_heading_rad=-math.pi / 2)
    assert float(path.evaluate(0.0).theta_rad) == pytest.approx(0.0, abs=1e-9)
    assert float(path.evaluate(path.length_m).theta_rad) == pytest.approx(-math.pi / 2, abs=1e-9)
    np.testing.assert_allclose(path.position(path.length_m + 5.0), [2.0, 0.0], atol=1e-9)


@pytest.mark.parametrize(
    ("pts", "closed", "needle"),
    [
        ([[0, 0], [1, 0], [1, 0], [2, 1]], False, "waypoints[1] and waypoints[2]"),
        ([[0, 0]], False, "at least 2"),
        ([[0, 0], [1, 0]], True, "at least 3"),
        ([[0, 0], [float("nan"), 0]], False, "waypoints[1]: not finite"),
    ],
)
def test_bad_waypoints_are_named(pts, closed, needle):
    with pytest.raises(PathError, match=needle.replace("[", r"\[").replace("]", r"\]")):
        Path(np.array(pts, dtype=float), closed=closed)


@pytest.mark.parametrize("which", ["lissajous", "open", "closed_laps"])
def test_scalar_evaluate_equals_the_array_code(which):
    # the control tick's float evaluate against the array code at 0-d arrays,
    # over laps, table nodes, both ends and outside an open path's range
    if which == "lissajous":
        path = lissajous_path()
    elif which == "open":
        path = Path(np.array([[0.0, 0.0], [1.0, 0.3], [2.0, -0.5], [3.0, 0.2]]), closed=False)
    else:
        t = np.linspace(0.0, 2.0 * math.pi, 9, endpoint=False)
        path = Path(np.c_[np.cos(t), 0.5 * np.sin(t)], closed=True, laps=3)
    rng = np.random.default_rng(3)
    ends = [0.0, -0.0, path.length_m]
    s_all = np.concatenate([rng.uniform(-2.0, path.total_length_m + 2.0, 400),
                            np.linspace(0.0, path.length_m, 50), ends])  # fmt: skip
    fields = ("x_m", "y_m", "theta_rad", "kappa_per_m", "dkappa_ds_per_m2")
    for s in s_all.tolist():
        a = path.evaluate(s)
        b = path.evaluate(np.asarray(s))
        assert isinstance(a.x_m, np.ndarray) and a.x_m.shape == ()
        for f in fields:
            assert float(getattr(a, f)) == pytest.approx(float(getattr(b, f)), abs=1e-12, rel=0)
        # the memoised _locate of a repeated scalar s returns what a fresh one does
        path.position(s)
        hit = path.position(s)
        path._last_locate = None
        np.testing.assert_array_equal(hit, path.position(np.asarray(s)))
    with np.errstate(invalid="ignore"):  # the array code's lap index of NaN
        assert math.isnan(float(path.evaluate(math.nan).x_m))  # non-finite: array code
