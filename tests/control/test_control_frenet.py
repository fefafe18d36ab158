"""Frenet controller (14): Lyapunov identity (21)-(23), global convergence, stateful wrapper.

The closed loop is the exact unicycle (1) with CCW omega (omega_cmd = -u2, erratum 1) plus the
virtual target s_dot = u3, integrated with RK4 at 100 Hz, vectorised over the starts.
"""

import math

import numpy as np
import pytest

from control.frenet import (
    FrenetController,
    frenet_control,
    frenet_errors,
    lyapunov_v,
    lyapunov_v_dot,
)
from control.lissajous import lissajous_path
from control.params import ControllerParams
from control.path import Path
from graphnav import config
from graphnav.sim.unicycle import integrate_arc

GAINS = ControllerParams()  # u10 = 0.15 m/s, lambda2 = 8, lambda3 = 0.5


def closed_loop_rhs(path: Path, X: np.ndarray, p: ControllerParams, with_v: bool = False):
    """d/dt of X = [x, y, theta, s] (N, 4): unicycle (1) + s_dot = u3 (14c), no saturation.

    With ``with_v`` also returns V of (21) at X.
    """
    g = path.evaluate(X[:, 3])
    x1, x2, x3 = frenet_errors(X[:, 0], X[:, 1], X[:, 2], g)
    v, omega, s_dot = frenet_control(x1, x2, x3, g.kappa_per_m, p.u10_mps, p.lambda2, p.lambda3)
    F = np.c_[v * np.cos(X[:, 2]), v * np.sin(X[:, 2]), omega, s_dot]
    return (F, lyapunov_v(x1, x2, x3, p.u10_mps)) if with_v else F


def random_starts(path: Path, n: int, rng: np.random.Generator, max_dist_m: float = 3.0):
    """n poses within max_dist_m of the path (rejection sampling), any heading."""
    lo = path.waypoints_xy.min(axis=0) - max_dist_m
    hi = path.waypoints_xy.max(axis=0) + max_dist_m
    out = np.empty((0, 2))
    while len(out) < n:
        q = rng.uniform(lo, hi, size=(4 * n, 2))
        d = np.linalg.norm(path.position(path.project(q)) - q, axis=1)
        out = np.vstack([out, q[d <= max_dist_m]])
    return out[:n], rng.uniform(-math.pi, math.pi, n)


def simulate(path, xy, theta, p, T_s=120.0, dt_s=0.01):
    """RK4 closed loop; returns final state (N, 4) and V of (21) at every step (K+1, N)."""
    X = np.c_[xy, theta, path.project(xy)]
    V = []
    for _ in range(int(round(T_s / dt_s))):
        k1, v_now = closed_loop_rhs(path, X, p, with_v=True)
        V.append(v_now)
        k2 = closed_loop_rhs(path, X + 0.5 * dt_s * k1, p)
        k3 = closed_loop_rhs(path, X + 0.5 * dt_s * k2, p)
        k4 = closed_loop_rhs(path, X + dt_s * k3, p)
        X = X + dt_s / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    V.append(closed_loop_rhs(path, X, p, with_v=True)[1])
    return X, np.array(V)


def path_errors(path: Path, X: np.ndarray):
    """Lateral distance to the path [m] and heading error [rad] at the nearest point."""
    s = path.project(X[:, :2], s_hint_m=X[:, 3])
    g = path.evaluate(s)
    lateral = np.hypot(X[:, 0] - g.x_m, X[:, 1] - g.y_m)
    heading = np.abs(np.angle(np.exp(1j * (X[:, 2] - g.theta_rad))))
    return lateral, heading


def run_convergence(n_starts: int, seed: int):
    path = lissajous_path(circuits=12)  # 73 m, more than 120 s of travel
    rng = np.random.default_rng(seed)
    xy, theta = random_starts(path, n_starts, rng)
    # RK4 at 50 Hz: the same assertions hold with margins of 300x and more (measured at
    # seed 5: max V increase 3.2e-12, final V 8.6e-14; 1.2e-13 and 2.3e-15 at 100 Hz),
    # in half the time (21 s against 48 s)
    X, V = simulate(path, xy, theta, GAINS, dt_s=0.02)
    lateral, heading = path_errors(path, X)
    dV = np.diff(V, axis=0)
    print(
        f"\n{n_starts} starts within 3 m, 120 s, RK4 50 Hz: max lateral "
        f"{lateral.max() * 1000:.4f} mm, max heading {math.degrees(heading.max()):.5f} deg, "
        f"max V increase {dV.max():.2e}, V0 max {V[0].max():.3f}"
    )
    assert X[:, 3].max() < path.total_length_m
    assert lateral.max() < 0.01
    assert math.degrees(heading.max()) < 0.5
    # (23): V never increases beyond integration error
    assert dV.max() < 1e-9
    assert np.all(V[-1] < 1e-6)


def test_convergence_from_30_random_starts():
    run_convergence(30, seed=5)


@pytest.mark.slow
def test_convergence_from_200_random_starts():
    run_convergence(200, seed=2026)


def test_lie_derivative_of_v_along_the_closed_loop_is_23():
    """Finite-difference dV/dt along the true world-frame flow equals (23)."""
    path = lissajous_path()
    rng = np.random.default_rng(3)
    xy, theta = random_starts(path, 200, rng, max_dist_m=1.0)
    s = rng.uniform(0.0, path.length_m, 200)  # target anywhere: x1 != 0
    X = np.c_[xy, theta, s]
    p = ControllerParams(u10_mps=0.3, lambda2=2.0, lambda3=0.4)
    h = 1e-6
    F = closed_loop_rhs(path, X, p)

    def v_of(X):
        g = path.evaluate(X[:, 3])
        return lyapunov_v(*frenet_errors(X[:, 0], X[:, 1], X[:, 2], g), p.u10_mps)

    vdot_fd = (v_of(X + h * F) - v_of(X - h * F)) / (2 * h)
    g = path.evaluate(s)
    x1, _, x3 = frenet_errors(X[:, 0], X[:, 1], X[:, 2], g)
    np.testing.assert_allclose(
        vdot_fd, lyapunov_v_dot(x1, x3, p.u10_mps, p.lambda2, p.lambda3), atol=1e-6
    )


def test_wrong_yaw_sign_does_not_converge():
    """Erratum 1: with omega_cmd = +u2 (the paper's sign literally) the loop fails."""
    path = Path(np.array([[0.0, 0.0], [100.0, 0.0]]), closed=False)
    x, y, th, s = 0.0, 0.5, 0.0, 0.0
    p = GAINS
    dt = 0.01
    for _ in range(6000):
        g = path.evaluate(s)
        x1, x2, x3 = frenet_errors(x, y, th, g)
        v, omega, s_dot = frenet_control(x1, x2, x3, g.kappa_per_m, p.u10_mps, p.lambda2, p.lambda3)
        x, y, th, s = (
            x + dt * v * math.cos(th),
            y + dt * v * math.sin(th),
            th - dt * omega,
            s + dt * s_dot,
        )
    assert abs(y) > 0.1 or abs(math.cos(th) - 1) > 0.1


def test_a_robot_left_of_the_path_turns_right():
    _, omega, s_dot = frenet_control(0.0, 0.3, 0.0, 0.0, 0.15, 8.0, 0.5)
    assert omega < 0.0 and s_dot == pytest.approx(0.15)


def test_stateful_controller_agrees_with_the_pure_law_and_integrates_s():
    path = lissajous_path()
    p = ControllerParams(saturate=False)
    c = FrenetController(path, p, omega_max_radps=1.5)
    pose = (0.3, -0.2, 0.7)
    cmd0 = c.step(0.0, *pose)
    s0 = float(path.project(np.array(pose[:2])))
    assert cmd0.s_m == pytest.approx(s0)
    g = path.evaluate(s0)
    v, om, sd = frenet_control(
        *frenet_errors(*pose, g), g.kappa_per_m, p.u10_mps, p.lambda2, p.lambda3
    )
    assert (cmd0.v_mps, cmd0.omega_radps) == pytest.approx((float(v), float(om)))
    cmd1 = c.step(0.1, *pose)
    assert cmd1.s_m == pytest.approx(s0 + float(sd) * 0.1)  # ZOH integration of (14c)
    with pytest.raises(ValueError, match="time went backwards"):
        c.step(0.05, *pose)
    with pytest.raises(ValueError, match="x_m"):
        c.step(0.2, float("nan"), 0.0, 0.0)


def test_saturation_clips_the_yaw_rate():
    path = Path(np.array([[0.0, 0.0], [10.0, 0.0]]), closed=False)
    c = FrenetController(path, ControllerParams(saturate=True), omega_max_radps=0.2)
    cmd = c.step(0.0, 0.0, 2.0, 0.0)  # 2 m left of the line: |u2| ~ 2 rad/s
    assert cmd.omega_radps == pytest.approx(-0.2)


def drive(controller, pose, rate_hz=30.0, t_max_s=400.0):
    """The exact unicycle (graphnav.sim.unicycle) under zero-order-held commands; returns the
    poses, the last command and the time [s]."""
    x, y, th = pose
    dt = 1.0 / rate_hz
    t = 0.0
    traj = [(x, y, th)]
    cmd = None
    while t < t_max_s and not controller.done:
        cmd = controller.step(t, x, y, th)
        x, y, th = integrate_arc(x, y, th, cmd.v_mps, cmd.omega_radps, dt)
        t += dt
        traj.append((x, y, th))
    return np.array(traj), cmd, t


def test_open_path_stops_at_the_end():
    path = Path(np.array([[0.0, 0.0], [1.0, 0.3], [2.0, 0.0]]), closed=False)
    c = FrenetController(path, ControllerParams(), omega_max_radps=1.5)
    traj, cmd, _ = drive(c, (0.0, 0.0, 0.0))
    assert c.done and cmd.v_mps == 0.0 and cmd.omega_radps == 0.0
    assert c.s_m == pytest.approx(path.length_m)
    assert np.hypot(*(traj[-1, :2] - [2.0, 0.0])) < 0.01
    assert c.step(1e4, *traj[-1]).v_mps == 0.0  # stays stopped


def test_closed_path_stops_after_total_length():
    path = lissajous_path(circuits=2)
    c = FrenetController(path, ControllerParams(), omega_max_radps=1.5)
    traj, cmd, t = drive(c, (0.0, 0.0, 0.0))
    assert c.done and cmd.v_mps == 0.0
    assert c.s_m - c.s_start_m == pytest.approx(path.total_length_m)
    assert c.lap == path.lap(c.s_start_m) + 2
    travelled = 0.15 * t
    assert travelled == pytest.approx(path.total_length_m, rel=0.1)


def test_gains_violating_theorem_1_are_refused_at_config_load():
    with pytest.raises(config.ConfigError, match=r"controller\.lambda3"):
        config.from_dict({"controller": {"u10_mps": 0.15, "lambda2": 2.0, "lambda3": 0.5}})
    cfg = config.from_dict({"controller": {"u10_mps": 0.15, "lambda2": 2.0, "lambda3": 0.3}})
    assert cfg.controller.lambda3 / cfg.controller.lambda2 <= cfg.controller.u10_mps


def frenet_rhs_12(x, kappa, p):
    """(12) in our CCW convention (x3_dot = omega_ours - kappa s_dot) with the law (14)."""
    v, omega, s_dot = frenet_control(x[0], x[1], x[2], kappa, p.u10_mps, p.lambda2, p.lambda3)
    return np.array(
        [
            v * math.cos(x[2]) - (1 - kappa * x[1]) * s_dot,  # (12a)
            v * math.sin(x[2]) - kappa * x[0] * s_dot,  # (12b)
            omega - kappa * s_dot,  # (12c) with omega_paper = -omega_ours
        ],
        dtype=float,
    )


@pytest.mark.parametrize("kappa", [0.0, 0.8, -1.5])
def test_linearisation_at_x_pi_is_the_appendix_matrix_and_unstable(kappa):
    p = GAINS
    u, l2, l3 = p.u10_mps, p.lambda2, p.lambda3
    x_pi = np.array([0.0, 0.0, math.pi])
    assert np.allclose(frenet_rhs_12(x_pi, kappa, p), 0.0)  # an equilibrium
    h = 1e-6
    J = np.column_stack(
        [
            (frenet_rhs_12(x_pi + h * e, kappa, p) - frenet_rhs_12(x_pi - h * e, kappa, p))
            / (2 * h)
            for e in np.eye(3)
        ]
    )
    J_paper = np.array([[-l3, -kappa * u, 0.0], [kappa * u, 0.0, -u], [0.0, -1.0, l2 * u]])
    np.testing.assert_allclose(J, J_paper, atol=1e-7)
    assert np.linalg.eigvals(J).real.max() > 0.0
    # and the origin is locally exponentially stable
    J0 = np.column_stack(
        [
            (frenet_rhs_12(h * e, kappa, p) - frenet_rhs_12(-h * e, kappa, p)) / (2 * h)
            for e in np.eye(3)
        ]
    )
    assert np.linalg.eigvals(J0).real.max() < 0.0


def test_scalar_tick_equals_the_array_law_bit_for_bit():
    """The control tick's float form (frenet_scalar) gives the bits of frenet_errors
    and frenet_control on one pose (the 0-d form the tick used), at poses around a path."""
    from control.frenet import frenet_scalar

    path = lissajous_path(1.5, 1.0)
    rng = np.random.default_rng(3)
    p = GAINS
    for _ in range(300):
        s = float(rng.uniform(0.0, path.length_m))
        g = path.evaluate(s)
        x, y = g.x_m + rng.normal(0.0, 0.5), g.y_m + rng.normal(0.0, 0.5)
        th = float(rng.uniform(-4.0, 4.0))
        x1, x2, x3 = frenet_errors(x, y, th, g)
        _, omega, s_dot = frenet_control(x1, x2, x3, g.kappa_per_m, p.u10_mps, p.lambda2, p.lambda3)
        gx, gy, gth, kappa, dkappa = path.evaluate_floats(s)
        assert [float(v).hex() for v in (gx, gy, gth, kappa, dkappa)] == [
            float(v).hex() for v in (g.x_m, g.y_m, g.theta_rad, g.kappa_per_m, g.dkappa_ds_per_m2)
        ]
        got = frenet_scalar(x, y, th, (gx, gy, gth, kappa), p.u10_mps, p.lambda2, p.lambda3)
        want = (float(x1), float(x2), float(omega), float(s_dot))
        assert [v.hex() for v in got] == [v.hex() for v in want]
