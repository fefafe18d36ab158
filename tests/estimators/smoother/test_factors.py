"""Analytic Jacobians of the smoother's factors vs central differences (GTSAM local
coordinates), and the linear / built-in factors against their defining formulas."""

from __future__ import annotations

import math

import gtsam
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from graphnav.estimators.smoother import factors
from graphnav.estimators.smoother.keys import bias_key, depth_key, pose_key, velocity_key

EPS = 1e-6
finite = st.floats(-3.0, 3.0, allow_nan=False)
angle = st.floats(-3.1, 3.1, allow_nan=False)
# The depth variable l = log(1/d*): rho = exp(l) in [0.2, 2.0] 1/m (d* from 0.5 m to 5 m).
depth = st.floats(math.log(0.2), math.log(2.0), allow_nan=False)


def numerical_jacobians(f, values: gtsam.Values, keys: list[int]) -> list[np.ndarray]:
    """Central differences of the unwhitened error of factor ``f`` w.r.t. each key's
    local coordinates (Pose2 retract / vector addition)."""
    out = []
    for key in keys:
        dim = 3 if _is_pose(values, key) else len(values.atVector(key))
        cols = []
        for i in range(dim):
            d = np.zeros(dim)
            d[i] = EPS
            plus, minus = gtsam.Values(values), gtsam.Values(values)
            if _is_pose(values, key):
                p = values.atPose2(key)
                plus.update(key, p.retract(d))
                minus.update(key, p.retract(-d))
            else:
                v = values.atVector(key)
                plus.update(key, v + d)
                minus.update(key, v - d)
            e_p, e_m = f.unwhitenedError(plus), f.unwhitenedError(minus)
            diff = e_p - e_m
            if len(diff) == 3 and f.dim() == 3:
                diff[2] = math.remainder(diff[2], 2 * math.pi)
            cols.append(diff / (2 * EPS))
        out.append(np.column_stack(cols))
    return out


def _is_pose(values: gtsam.Values, key: int) -> bool:
    return chr(gtsam.Symbol(key).chr()) == "x"


def analytic_jacobians(f, values: gtsam.Values) -> list[np.ndarray]:
    """Jacobian blocks of ``f.linearize`` (unit noise model: unwhitened), in key order."""
    A, _ = f.linearize(values).jacobian()
    keys = f.keys()
    dims = [3 if _is_pose(values, k) else len(values.atVector(k)) for k in keys]
    return np.split(A, np.cumsum(dims)[:-1], axis=1)


unit = gtsam.noiseModel.Unit.Create


@settings(max_examples=50, deadline=None)
@given(finite, finite, angle, finite, finite, angle, depth, finite, finite, angle)
def test_discrete_homography_jacobians(xa, ya, tha, xk, yk, thk, d, zx, zy, zth):
    values = gtsam.Values()
    values.insert(pose_key(0), gtsam.Pose2(xa, ya, tha))
    values.insert(pose_key(1), gtsam.Pose2(xk, yk, thk))
    values.insert(depth_key(), np.array([d]))
    f = factors.discrete_homography_factor(
        pose_key(0), pose_key(1), depth_key(), (zx, zy, zth), unit(3)
    )
    num = numerical_jacobians(f, values, [pose_key(0), pose_key(1), depth_key()])
    ana = analytic_jacobians(f, values)
    for a, n in zip(ana, num, strict=True):
        np.testing.assert_allclose(a, n, atol=1e-6, rtol=1e-5)


@settings(max_examples=50, deadline=None)
@given(finite, finite, angle, depth, finite, finite, angle)
def test_chained_pose_jacobians(xk, yk, thk, d, zx, zy, zth):
    values = gtsam.Values()
    values.insert(pose_key(1), gtsam.Pose2(xk, yk, thk))
    values.insert(depth_key(), np.array([d]))
    f = factors.chained_pose_factor(pose_key(1), depth_key(), (zx, zy, zth), unit(3))
    num = numerical_jacobians(f, values, [pose_key(1), depth_key()])
    for a, n in zip(analytic_jacobians(f, values), num, strict=True):
        np.testing.assert_allclose(a, n, atol=1e-6, rtol=1e-5)


@settings(max_examples=50, deadline=None)
@given(finite, finite, finite, depth, finite, finite)
def test_continuous_homography_jacobians(v, vy, w, d, zw, zv):
    values = gtsam.Values()
    values.insert(velocity_key(1), np.array([v, vy, w]))
    values.insert(depth_key(), np.array([d]))
    f = factors.continuous_homography_factor(velocity_key(1), depth_key(), zw, zv, unit(2))
    num = numerical_jacobians(f, values, [velocity_key(1), depth_key()])
    for a, n in zip(analytic_jacobians(f, values), num, strict=True):
        np.testing.assert_allclose(a, n, atol=1e-6, rtol=1e-5)


def test_discrete_homography_zero_at_truth():
    """The factor vanishes when the measurement is the true anchor-relative pose / d."""
    d = 2.22
    a, k = gtsam.Pose2(1.0, -0.5, 0.7), gtsam.Pose2(1.4, 0.1, 1.1)
    rel = a.between(k)
    e, *_ = factors.discrete_homography_residual(
        (a.x(), a.y(), a.theta()),
        (k.x(), k.y(), k.theta()),
        1.0 / d,  # the depth variable is rho = 1/d*
        (rel.x() / d, rel.y() / d, rel.theta()),
    )
    np.testing.assert_allclose(e, 0.0, atol=1e-12)


@settings(max_examples=50, deadline=None)
@given(st.floats(0.05, 100.0, allow_nan=False), st.floats(-30.0, 30.0, allow_nan=False))
def test_log_inverse_depth_identities(d_star_m, log_rho):
    """l = log(1/d*) round-trips, rho = 1/d*, d rho / d l = rho (central difference),
    and every finite l is a positive depth (the point of the parametrisation)."""
    l = factors.depth_variable(d_star_m)
    assert math.isclose(factors.d_star_from_variable(l), d_star_m, rel_tol=1e-12)
    rho, drho = factors.inverse_depth(l)
    assert math.isclose(rho, 1.0 / d_star_m, rel_tol=1e-12)
    num = (factors.inverse_depth(l + EPS)[0] - factors.inverse_depth(l - EPS)[0]) / (2 * EPS)
    assert math.isclose(drho, num, rel_tol=1e-6)
    assert factors.d_star_from_variable(log_rho) > 0.0


def test_depth_factors_vanish_at_the_true_log_inverse_depth():
    """The custom vision factors, fed l = log(1/d*), are zero at the true measurement."""
    d = 2.22
    a, k = gtsam.Pose2(1.0, -0.5, 0.7), gtsam.Pose2(1.4, 0.1, 1.1)
    rel = a.between(k)
    values = gtsam.Values()
    values.insert(pose_key(0), a)
    values.insert(pose_key(1), k)
    values.insert(velocity_key(1), np.array([0.3, 0.0, 0.2]))
    values.insert(depth_key(), np.array([factors.depth_variable(d)]))
    z = (rel.x() / d, rel.y() / d, rel.theta())
    f = factors.vision_factor(
        pose_key(0), pose_key(1), velocity_key(1), depth_key(), z, 0.2, 0.3 / d, unit(5)
    )
    assert f.error(values) < 1e-20


def test_linear_factors_match_formulas():
    vals = gtsam.Values()
    vals.insert(velocity_key(0), np.array([0.3, 0.01, 0.2]))
    vals.insert(velocity_key(1), np.array([0.5, -0.02, 0.4]))
    vals.insert(bias_key(1), np.array([0.01]))
    w = [0.25, 0.75]
    enc = factors.encoder_factor(
        velocity_key(0), velocity_key(1), w, [0.4, 0.45], [0.25, 0.35], [0.1, 0.1], [0.2, 0.2]
    )
    # residual rows: interpolated twist - measurement, whitened
    pred_v = [0.75 * 0.3 + 0.25 * 0.5, 0.25 * 0.3 + 0.75 * 0.5]
    pred_w = [0.75 * 0.2 + 0.25 * 0.4, 0.25 * 0.2 + 0.75 * 0.4]
    r = np.array(
        [
            (pred_v[0] - 0.4) / 0.1,
            (pred_w[0] - 0.25) / 0.2,
            (pred_v[1] - 0.45) / 0.1,
            (pred_w[1] - 0.35) / 0.2,
        ]
    )
    assert math.isclose(enc.error(vals), 0.5 * float(r @ r), rel_tol=1e-9)
    gyro = factors.gyro_factor(velocity_key(0), velocity_key(1), bias_key(1), w, [0.3, 0.2], 0.05)
    rg = np.array([pred_w[0] + 0.01 - 0.3, pred_w[1] + 0.01 - 0.2]) / 0.05
    assert math.isclose(gyro.error(vals), 0.5 * float(rg @ rg), rel_tol=1e-9)
    lat = factors.lateral_velocity_factor(velocity_key(1), 0.01)
    assert math.isclose(lat.error(vals), 0.5 * (0.02 / 0.01) ** 2, rel_tol=1e-9)


def test_motion_factor_zero_on_unicycle_arc():
    """WNOA between two states on one constant-twist arc has zero error (unicycle)."""
    twist = np.array([0.2, 0.0, 0.3])
    x0 = gtsam.Pose2(0.5, -0.2, 0.4)
    dt = 0.5
    x1 = x0.compose(gtsam.Pose2.Expmap(twist * dt))
    f = factors.motion_factor(
        pose_key(0), velocity_key(0), 1.0, pose_key(1), velocity_key(1), 1.5, [0.05, 1e-4, 0.5]
    )
    vals = gtsam.Values()
    vals.insert(pose_key(0), x0)
    vals.insert(pose_key(1), x1)
    vals.insert(velocity_key(0), twist)
    vals.insert(velocity_key(1), twist)
    assert f.error(vals) < 1e-18
    # Covariance = q [[dt^3/3, dt^2/2], [dt^2/2, dt]] per channel (erratum 6).
    info = f.noiseModel().information()
    cov = np.linalg.inv(info)
    q = 0.05
    np.testing.assert_allclose(cov[0, 0], q * dt**3 / 3, rtol=1e-9)
    np.testing.assert_allclose(cov[0, 3], q * dt**2 / 2, rtol=1e-9)
    np.testing.assert_allclose(cov[3, 3], q * dt, rtol=1e-9)


def test_robust_kernels():
    g = factors.gaussian([0.1, 0.2])
    assert factors.robustify(g, "none", 1.0) is g
    for kern in ("huber", "cauchy"):
        assert isinstance(factors.robustify(g, kern, 1.345), gtsam.noiseModel.Robust)


@settings(max_examples=50, deadline=None)
@given(finite, finite, angle, finite, finite, angle, st.floats(-0.05, 0.05), st.floats(-0.05, 0.05))
def test_known_depth_builtins_match_custom(xa, ya, tha, xk, yk, thk, ex, eth):
    """Known-d* built-ins agree with the custom factors (D = d*) to first order."""
    d = 2.22
    a, k = gtsam.Pose2(xa, ya, tha), gtsam.Pose2(xk, yk, thk)
    rel = a.between(k)
    z = (rel.x() / d + ex, rel.y() / d - ex, rel.theta() + eth)  # a small residual
    values = gtsam.Values()
    values.insert(pose_key(0), a)
    values.insert(pose_key(1), k)
    values.insert(depth_key(), np.array([factors.depth_variable(d)]))  # l = log(1/d*)
    values.insert(velocity_key(1), np.array([0.3, 0.0, xk]))
    sxy, sth = 0.005, 0.01
    custom = factors.discrete_homography_factor(
        pose_key(0), pose_key(1), depth_key(), z, factors.gaussian([sxy, sxy, sth])
    )
    builtin = factors.discrete_homography_factor_known_depth(
        pose_key(0), pose_key(1), z, d, sxy, sth
    )
    e_c, e_b = custom.error(values), builtin.error(values)
    assert abs(e_c - e_b) <= 0.1 * max(e_c, 1e-9) + 1e-9
    zw = (k.x() / d + ex, k.y() / d - ex, k.theta() + eth)
    world = factors.chained_pose_factor(
        pose_key(1), depth_key(), zw, factors.gaussian([sxy, sxy, sth])
    )
    world_b = factors.chained_pose_factor_known_depth(pose_key(1), zw, d, sxy, sth)
    assert abs(world.error(values) - world_b.error(values)) <= 0.1 * world.error(values) + 1e-6
    cont = factors.continuous_homography_factor(
        velocity_key(1), depth_key(), xa, ya, factors.gaussian([0.02, 0.006])
    )
    cont_b = factors.continuous_homography_factor_known_depth(
        velocity_key(1), xa, ya, d, 0.02, 0.006
    )
    assert math.isclose(cont.error(values), cont_b.error(values), rel_tol=1e-6, abs_tol=1e-9)


@settings(max_examples=50, deadline=None)
@given(finite, finite, angle, finite, finite, angle, depth, finite, finite, st.booleans())
def test_stacked_vision_factor_jacobians_and_sum(xa, ya, tha, xk, yk, thk, d, v, w, chained):
    values = gtsam.Values()
    values.insert(pose_key(0), gtsam.Pose2(xa, ya, tha))
    values.insert(pose_key(1), gtsam.Pose2(xk, yk, thk))
    values.insert(velocity_key(1), np.array([v, 0.01, w]))
    values.insert(depth_key(), np.array([d]))
    anchor = None if chained else pose_key(0)
    z, zw, zv = (0.1, -0.2, 0.3), 0.05, 0.07
    f = factors.vision_factor(anchor, pose_key(1), velocity_key(1), depth_key(), z, zw, zv, unit(5))
    keys = ([] if chained else [pose_key(0)]) + [pose_key(1), velocity_key(1), depth_key()]
    num = numerical_jacobians(f, values, keys)
    for a, n in zip(analytic_jacobians(f, values), num, strict=True):
        np.testing.assert_allclose(a, n, atol=1e-6, rtol=1e-5)
    # Exactly the sum of the separate factors.
    if chained:
        pose_f = factors.chained_pose_factor(pose_key(1), depth_key(), z, unit(3))
    else:
        pose_f = factors.discrete_homography_factor(
            pose_key(0), pose_key(1), depth_key(), z, unit(3)
        )
    cont_f = factors.continuous_homography_factor(velocity_key(1), depth_key(), zw, zv, unit(2))
    total = pose_f.error(values) + cont_f.error(values)
    assert math.isclose(f.error(values), total, rel_tol=1e-12, abs_tol=1e-12)


# ------------------------------------------------- twist between keyframes (midpoint)
weight = st.floats(0.0, 1.0, allow_nan=False)


def _two_twists(v0, w0, v1, w1, d) -> gtsam.Values:
    values = gtsam.Values()
    values.insert(velocity_key(0), np.array([v0, 0.02, w0]))
    values.insert(velocity_key(1), np.array([v1, -0.01, w1]))
    values.insert(depth_key(), np.array([d]))
    return values


def _interpolated(values: gtsam.Values, a: float) -> np.ndarray:
    return (1 - a) * values.atVector(velocity_key(0)) + a * values.atVector(velocity_key(1))


def _jacobians_match(f, values, keys) -> None:
    num = numerical_jacobians(f, values, keys)
    for a, n in zip(analytic_jacobians(f, values), num, strict=True):
        np.testing.assert_allclose(a, n, atol=1e-6, rtol=1e-5)


@settings(max_examples=40, deadline=None)
@given(finite, finite, finite, finite, depth, weight, finite, finite)
def test_interpolated_continuous_homography_jacobians_and_value(v0, w0, v1, w1, d, a, zw, zv):
    """On (V_0, V_1, D) at weight a: the Jacobians against central differences, and the
    residual equals the one-key factor's at the interpolated twist (1 - a) V_0 + a V_1."""
    values = _two_twists(v0, w0, v1, w1, d)
    at = (velocity_key(0), a)
    f = factors.continuous_homography_factor(velocity_key(1), depth_key(), zw, zv, unit(2), at)
    _jacobians_match(f, values, [velocity_key(0), velocity_key(1), depth_key()])
    mid = gtsam.Values()
    mid.insert(velocity_key(1), _interpolated(values, a))
    mid.insert(depth_key(), np.array([d]))
    one = factors.continuous_homography_factor(velocity_key(1), depth_key(), zw, zv, unit(2))
    np.testing.assert_allclose(f.unwhitenedError(values), one.unwhitenedError(mid), atol=1e-12)


@settings(max_examples=40, deadline=None)
@given(finite, finite, angle, finite, finite, finite, finite, depth, weight, st.booleans())
def test_interpolated_stacked_vision_factor_jacobians(xk, yk, thk, v0, w0, v1, w1, d, a, chained):
    values = _two_twists(v0, w0, v1, w1, d)
    values.insert(pose_key(0), gtsam.Pose2(0.2, -0.1, 0.3))
    values.insert(pose_key(1), gtsam.Pose2(xk, yk, thk))
    anchor = None if chained else pose_key(0)
    at = (velocity_key(0), a)
    f = factors.vision_factor(
        anchor, pose_key(1), velocity_key(1), depth_key(), (0.1, -0.2, 0.3), 0.05, 0.07,
        unit(5), at,
    )  # fmt: skip
    keys = ([] if chained else [pose_key(0)]) + [pose_key(1), velocity_key(0)]
    _jacobians_match(f, values, keys + [velocity_key(1), depth_key()])


@settings(max_examples=40, deadline=None)
@given(finite, finite, finite, finite, weight, st.sampled_from(["none", "huber"]))
def test_interpolated_known_depth_twist_prior(v0, w0, v1, w1, a, kernel):
    """Known d*: the linear (or, robust, custom) factor on (V_0, V_1) has the Jacobians
    of the interpolation and the error of the one-key prior at the interpolated twist."""
    values = _two_twists(v0, w0, v1, w1, -0.8)
    d = 2.22
    at = (velocity_key(0), a)
    f = factors.continuous_homography_factor_known_depth(
        velocity_key(1), 0.3, 0.1, d, 0.02, 0.006, kernel, 1.345, at
    )
    twist = _interpolated(values, a)
    sig = np.array([0.006 * d, 1e3, 0.02])
    if kernel == "none":  # a LinearContainerFactor: its whitened Jacobian is constant
        A, b = f.linearize(values).jacobian()
        expected = np.hstack([(1 - a) * np.eye(3), a * np.eye(3)]) / sig[:, None]
        np.testing.assert_allclose(A, expected, rtol=1e-12, atol=1e-12)
    else:  # the robust CustomFactor: its unwhitened residual is the interpolated twist's
        z = np.array([0.1 * d, 0.0, 0.3])
        np.testing.assert_allclose(f.unwhitenedError(values), twist - z, atol=1e-12)
        _jacobians_match_custom(f, values, [velocity_key(0), velocity_key(1)], a)
    mid = gtsam.Values()
    mid.insert(velocity_key(1), twist)
    one = factors.continuous_homography_factor_known_depth(
        velocity_key(1), 0.3, 0.1, d, 0.02, 0.006, kernel, 1.345
    )
    assert math.isclose(f.error(values), one.error(mid), rel_tol=1e-9, abs_tol=1e-12)


def _jacobians_match_custom(f, values, keys, a) -> None:
    """The robust twist prior's analytic Jacobians (its linearisation, with a kernel so
    wide that the robust weight is 1: A = Sigma^-1/2 H) against central differences of
    its unwhitened residual."""
    wide = factors.continuous_homography_factor_known_depth(
        velocity_key(1), 0.3, 0.1, 2.22, 0.02, 0.006, "huber", 1e9, (velocity_key(0), a)
    )
    A, _ = wide.linearize(values).jacobian()
    num = np.hstack(numerical_jacobians(f, values, keys))
    sig = np.array([0.006 * 2.22, 1e3, 0.02])
    np.testing.assert_allclose(A, num / sig[:, None], atol=1e-6)
