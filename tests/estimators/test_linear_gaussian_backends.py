"""EKF and smoother on a linear-Gaussian toy: filtered, smoothed and batch solutions agree.

Held: with both back-ends configured with the same linear models and noise, the
smoother's newest-key estimate equals the EKF's filtered estimate (1e-6) and its
smoothed window equals a full batch optimisation's. The toy (motion along the world x
axis only) is exactly linear-Gaussian in both:

* theta = y = omega = 0 hold exactly (the encoder omega and the vision theta / y read 0),
  so the EKF's (x, v) block is a 2-state linear KF decoupled from the rest and the
  smoother's Pose2 factors are exactly linear in (x, v_x).
* Encoder v with a constant std: delta_v = delta_omega = 0 reduces (16) to its floor;
  each encoder sample sits at its keyframe's time (dt_s = 1e-12).
* The chained world pose world_x_over_d with d* known: the anchor frame lies before the
  first keyframe, so the smoother uses its chained-pose fallback (PriorFactorPose2 on
  x_k), the EKF's absolute x_d row; sigma = sigma_xy_d_over_d * d* in both.
* WNOA on (x, v): the EKF's Q (erratum 6) and GTSAM's WnoaMotionFactorPose2 with the
  same q_v; equal initial stds. Optionally the continuous-homography v in both.
* A keyframe per vision sample (camera 10 Hz, dt = 0.1 s), encoder sample first.

The independent references are a dense linear least-squares over all (x_k, v_k)
(whitened rows, np.linalg.lstsq) and a Rauch-Tung-Striebel pass over the EKF's filtered
(x, v) block. The incremental smoother's smoothed() uses iSAM2's full back-substitution
(calculateBestEstimate; plain calculateEstimate misses the 1e-6 by the wildfire
threshold's error). Agreement reached: docs/results/estimators.md.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from ekf_reference.model import V, X
from graphnav.config import Config, from_dict
from graphnav.core.measurements import EncoderSample, VisionSample
from graphnav.estimators.ekf import build_ekf
from graphnav.estimators.smoother import build_smoother
from graphnav.estimators.smoother.keys import pose_key, velocity_key

DT_S = 0.1
N_KEYFRAMES = 30
Q_V = 0.05  # [m^2/s^3]
SIGMA_V_MPS = 0.02  # encoder floor
SIGMA_XY_OVER_D = 0.004  # vision x, y [units of d*]
SIGMA_VC_OVER_D = 0.01  # continuous-homography v / d* [1/s]
D_STAR_M = 2.22
P0_STD_M = 0.01
V0_STD_MPS = 0.3
TOL = 1e-6


def make_cfg(lag_s: float, kind: str = "incremental") -> Config:
    """Both back-ends with the same linear models and noise (see the module docstring)."""
    return from_dict(
        {
            "world": {"d_star_m": D_STAR_M},
            "sensors": {
                "encoder": {
                    "delta_v": 0.0,
                    "delta_omega": 0.0,
                    "v_std_floor_mps": SIGMA_V_MPS,
                    "omega_std_floor_radps": 0.01,
                },
                "camera": {"rate_hz": 1.0 / DT_S},
            },
            "vision": {
                "sigma_xy_d_over_d": SIGMA_XY_OVER_D,
                "sigma_theta_d_rad": 1e-3,
                "sigma_v_c_over_d_per_s": SIGMA_VC_OVER_D,
            },
            "estimator": {
                "depth": {"estimate": False},
                "ekf": {
                    "q_v": Q_V,
                    "initial_pose_std_m": P0_STD_M,
                    "initial_theta_std_rad": 1e-3,
                    "initial_velocity_std": V0_STD_MPS,
                    "history": "vision",
                },
                "smoother": {
                    "kind": kind,
                    "lag_s": lag_s,
                    "keyframe_rate_hz": 1.0 / DT_S,
                    "marginalize_every_s": 0.0,
                    "initial_pose_std_m": P0_STD_M,
                    "initial_pose_std_rad": 1e-3,
                    "initial_velocity_std_mps": V0_STD_MPS,
                    "initial_omega_std_radps": V0_STD_MPS,
                },
            },
        }
    )


@dataclass(frozen=True)
class Toy:
    t_s: np.ndarray  # (N,) keyframe times
    z_v_mps: np.ndarray  # (N,) encoder v
    z_x_m: np.ndarray  # (N,) vision x (metric; the sample carries z_x / d*)
    z_vc_mps: np.ndarray | None  # (N,) continuous-homography v (metric), None = not used


def make_toy(seed: int, vision_velocity: bool = False) -> Toy:
    """A WNOA truth trajectory (q_v) and noisy encoder v / vision x (and optionally the
    continuous-homography v) at each keyframe."""
    rng = np.random.default_rng(seed)
    t = DT_S * np.arange(N_KEYFRAMES)
    Q = Q_V * np.array([[DT_S**3 / 3, DT_S**2 / 2], [DT_S**2 / 2, DT_S]])
    L = np.linalg.cholesky(Q)
    s = np.array([0.0, 0.2])
    truth = [s]
    for _ in range(N_KEYFRAMES - 1):
        s = np.array([s[0] + DT_S * s[1], s[1]]) + L @ rng.standard_normal(2)
        truth.append(s)
    tr = np.array(truth)
    z_v = tr[:, 1] + SIGMA_V_MPS * rng.standard_normal(N_KEYFRAMES)
    z_x = tr[:, 0] + SIGMA_XY_OVER_D * D_STAR_M * rng.standard_normal(N_KEYFRAMES)
    z_vc = tr[:, 1] + SIGMA_VC_OVER_D * D_STAR_M * rng.standard_normal(N_KEYFRAMES)
    return Toy(t, z_v, z_x, z_vc if vision_velocity else None)


def samples(toy: Toy, k: int) -> tuple[EncoderSample, VisionSample]:
    """Keyframe k's encoder and vision samples (identical for both back-ends)."""
    t = float(toy.t_s[k])
    enc = EncoderSample(t, 0, 0, 1e-12, float(toy.z_v_mps[k]), 0.0)
    vis = VisionSample(
        t_s=t,
        anchor_id=7,
        anchor_t_s=-1.0,  # before the first keyframe: smoother uses the chained pose
        chain_event=False,
        rel_x_over_d=0.0,
        rel_y_over_d=0.0,
        rel_theta_rad=0.0,
        world_x_over_d=float(toy.z_x_m[k]) / D_STAR_M,
        world_y_over_d=0.0,
        world_theta_rad=0.0,
        omega_radps=0.0,
        v_over_d_per_s=0.0 if toy.z_vc_mps is None else float(toy.z_vc_mps[k]) / D_STAR_M,
        vy_over_d_per_s=0.0,
        pose_valid=True,
        velocity_valid=toy.z_vc_mps is not None,
    )
    return enc, vis


def _q(dt: float) -> np.ndarray:
    return Q_V * np.array([[dt**3 / 3, dt**2 / 2], [dt**2 / 2, dt]])


def batch_solution(toy: Toy) -> tuple[np.ndarray, np.ndarray]:
    """Dense linear least squares over z = [x_0, v_0, ..., x_{N-1}, v_{N-1}].

    Rows (each whitened by its own information's Cholesky factor): priors x_0 ~ N(0,
    P0_STD^2), v_0 ~ N(0, V0_STD^2); WNOA [x_{k+1} - x_k - dt v_k ; v_{k+1} - v_k] ~
    N(0, Q(dt)); encoder v_k, vision x_k (and v_c). Returns (mean (N, 2), covariance (2N, 2N)).
    """
    n = len(toy.t_s)
    rows: list[np.ndarray] = []
    rhs: list[float] = []

    def add(coeffs: dict[int, float], z: float, sigma: float) -> None:
        r = np.zeros(2 * n)
        for i, c in coeffs.items():
            r[i] = c / sigma
        rows.append(r)
        rhs.append(z / sigma)

    add({0: 1.0}, 0.0, P0_STD_M)
    add({1: 1.0}, 0.0, V0_STD_MPS)
    for k in range(n - 1):
        dt = float(toy.t_s[k + 1] - toy.t_s[k])
        w = np.linalg.cholesky(np.linalg.inv(_q(dt))).T  # w^T w = Q^-1
        e = np.zeros((2, 2 * n))
        e[0, 2 * k + 2], e[0, 2 * k], e[0, 2 * k + 1] = 1.0, -1.0, -dt
        e[1, 2 * k + 3], e[1, 2 * k + 1] = 1.0, -1.0
        for r in w @ e:
            rows.append(r)
            rhs.append(0.0)
    for k in range(n):
        add({2 * k + 1: 1.0}, float(toy.z_v_mps[k]), SIGMA_V_MPS)
        add({2 * k: 1.0}, float(toy.z_x_m[k]), SIGMA_XY_OVER_D * D_STAR_M)
        if toy.z_vc_mps is not None:
            add({2 * k + 1: 1.0}, float(toy.z_vc_mps[k]), SIGMA_VC_OVER_D * D_STAR_M)
    A, b = np.array(rows), np.array(rhs)
    sol, *_ = np.linalg.lstsq(A, b, rcond=None)
    return sol.reshape(n, 2), np.linalg.inv(A.T @ A)


def rts(t_s: np.ndarray, xf: np.ndarray, Pf: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rauch-Tung-Striebel pass over filtered (x, v) means (N, 2) and covariances (N, 2, 2)."""
    xs, Ps = xf.copy(), Pf.copy()
    for k in range(len(t_s) - 2, -1, -1):
        dt = float(t_s[k + 1] - t_s[k])
        F = np.array([[1.0, dt], [0.0, 1.0]])
        P_pred = F @ Pf[k] @ F.T + _q(dt)
        G = np.linalg.solve(P_pred, F @ Pf[k]).T  # G = Pf F^T P_pred^-1
        xs[k] = xf[k] + G @ (xs[k + 1] - F @ xf[k])
        Ps[k] = Pf[k] + G @ (Ps[k + 1] - P_pred) @ G.T
    return xs, Ps


def run_ekf(toy: Toy, cfg: Config) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Filtered (x, v) (N, 2), its covariance block (N, 2, 2) and P_pose[0, 0] (N,)."""
    ekf = build_ekf(cfg)
    xf, Pf, p00 = [], [], []
    blk = np.ix_([X, V], [X, V])
    for k in range(len(toy.t_s)):
        for s in samples(toy, k):
            ekf.feed(s)
        est = ekf.estimate(float(toy.t_s[k]))
        assert est.theta_rad == 0.0 and est.y_m == 0.0 and est.omega_radps == 0.0
        xf.append([est.x_m, est.v_mps])
        Pf.append(ekf.P[blk])
        p00.append(est.P_pose[0, 0])
    return np.array(xf), np.array(Pf), np.array(p00)


def run_smoother(toy: Toy, cfg: Config):
    """The smoother fed the same samples; (newest estimates (N, 2), P_pose[0, 0] (N,), sm)."""
    sm = build_smoother(cfg)
    xs, p00 = [], []
    for k in range(len(toy.t_s)):
        for s in samples(toy, k):
            sm.feed(s)
        est = sm.estimate(float(toy.t_s[k]))
        assert abs(est.theta_rad) < 1e-12 and abs(est.y_m) < 1e-12
        xs.append([est.x_m, est.v_mps])
        p00.append(est.P_pose[0, 0])
    return np.array(xs), np.array(p00), sm


@pytest.mark.parametrize("vision_velocity", [False, True], ids=["no_vc", "vc"])
@pytest.mark.parametrize("lag_s", [0.45, 100.0], ids=["marginalising", "full_window"])
def test_smoother_newest_equals_ekf_filtered(lag_s: float, vision_velocity: bool):
    """At every keyframe: smoother estimate(t) (x, v) = EKF filtered (1e-6 m, m/s), and
    P_pose[0, 0] to a relative 1e-6; with and without marginalisation."""
    toy = make_toy(seed=11, vision_velocity=vision_velocity)
    cfg = make_cfg(lag_s)
    xf, _, p00_ekf = run_ekf(toy, cfg)
    xs, p00_sm, sm = run_smoother(toy, cfg)
    assert len(sm.smoothed()) == N_KEYFRAMES  # one keyframe per vision sample
    # 3 keys (x, v, b) per keyframe + d0; fewer when the lag marginalises.
    n_live = len(sm.fixed_lag_smoother.timestamps())
    assert (n_live < 3 * N_KEYFRAMES) == (lag_s < N_KEYFRAMES * DT_S)
    np.testing.assert_allclose(xs, xf, rtol=0.0, atol=TOL)
    np.testing.assert_allclose(p00_sm, p00_ekf, rtol=TOL)


@pytest.mark.parametrize("vision_velocity", [False, True], ids=["no_vc", "vc"])
def test_batch_equals_rts_over_ekf(vision_velocity: bool):
    """Independent check of the batch reference: RTS over the EKF's filtered block."""
    toy = make_toy(seed=12, vision_velocity=vision_velocity)
    xf, Pf, _ = run_ekf(toy, make_cfg(100.0))
    sol, cov = batch_solution(toy)
    xs, Ps = rts(toy.t_s, xf, Pf)
    np.testing.assert_allclose(xs, sol, rtol=0.0, atol=TOL)
    var_batch = np.diag(cov).reshape(-1, 2)
    np.testing.assert_allclose(Ps[:, [0, 1], [0, 1]], var_batch, rtol=TOL)
    # The last smoothed state is the last filtered one (and the batch's newest state).
    np.testing.assert_allclose(sol[-1], xf[-1], rtol=0.0, atol=TOL)


def feed_all(toy: Toy, cfg: Config):
    """A smoother (``build_smoother(cfg)``) fed every keyframe's samples."""
    sm = build_smoother(cfg)
    for k in range(len(toy.t_s)):
        for s in samples(toy, k):
            sm.feed(s)
    return sm


@pytest.mark.parametrize(
    "kind",
    [
        "incremental",
        "batch",
    ],
)
def test_smoothed_window_equals_batch(kind: str):
    """Lag longer than the run (nothing marginalised): smoothed() = the batch solution."""
    toy = make_toy(seed=13, vision_velocity=True)
    sol, _ = batch_solution(toy)
    sm = feed_all(toy, make_cfg(100.0, kind))
    got = np.array([[e.x_m, e.v_mps] for e in sm.smoothed()])
    assert got.shape == sol.shape
    np.testing.assert_allclose(got, sol, rtol=0.0, atol=TOL)


def test_isam2_full_solution_equals_batch():
    """The incremental smoother's graph and Bayes tree ARE the batch problem: a full
    back-substitution (calculateBestEstimate) and its marginals match the batch."""
    toy = make_toy(seed=13, vision_velocity=True)
    sol, cov = batch_solution(toy)
    sm = feed_all(toy, make_cfg(100.0))
    best = sm.fixed_lag_smoother.getISAM2().calculateBestEstimate()
    got = np.array(
        [
            [best.atPose2(pose_key(k)).x(), best.atVector(velocity_key(k))[0]]
            for k in range(N_KEYFRAMES)
        ]
    )
    np.testing.assert_allclose(got, sol, rtol=0.0, atol=TOL)
    fls = sm.fixed_lag_smoother
    var = [
        [fls.marginalCovariance(pose_key(k))[0, 0], fls.marginalCovariance(velocity_key(k))[0, 0]]
        for k in range(N_KEYFRAMES)
    ]
    np.testing.assert_allclose(var, np.diag(cov).reshape(-1, 2), rtol=TOL)
