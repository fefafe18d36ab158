"""The paper's EKF equals filterpy's ExtendedKalmanFilter, sample by sample, on a log.

Held: replaying the log of a short closed-loop run (the real front-end, with a camera
blackout so that the log has reduced-mode samples, a velocity-only dropout and a
re-anchoring), the state and covariance of ``ekf_reference``'s filter, built from the
config as ``graphnav run`` builds it, agree to 1e-12 after every sample (the covariance
also to 1e-9 of its own scale) with those of filterpy's ``ExtendedKalmanFilter`` running
the model of Section IV as written out in this file: the unicycle prediction and its
Jacobian, the white-noise Q, the rows of (15b) with the encoder noise (16), the depth
state (19) and its measurement (20). Cases: d* known (Table I); d* estimated with the
paper's H, and with the coupled H (the config's default, a documented deviation). Why:
the reference filter must stay the paper's filter through any refactor, and filterpy
is an independent implementation of the EKF equations. Plain paper configuration: no
history rewinds, no stamp offsets, no gates (those are extensions).
"""

from __future__ import annotations

import bisect
import math

import numpy as np
import pytest
from filterpy.kalman import ExtendedKalmanFilter

from graphnav import config
from graphnav.core.measurements import EncoderSample, GyroSample, VisionSample
from graphnav.estimators.ekf import build_ekf
from graphnav.logs.runlog import samples_from_runlog
from graphnav.runtime.closed_loop import run_closed_loop
from graphnav.sim.calibration import calibrated_copy

TOL = 1e-12
# The covariance also relative to its own scale, |dP_ij| <= TOL_REL sqrt(P_ii P_jj), so
# that its small entries are held too. Looser than TOL: a sharp update cancels most of
# the prior (P_post << P_prior), and the reference's sequential form and filterpy's
# Joseph form then round differently by eps P_prior / P_post (3e-13 here, on v after
# the first encoder sample).
TOL_REL = 1e-9
RUN_S = 5.0
BLACKOUT_S = (2.0, 2.5)
# State (15a) and (19): theta, gyro bias, omega, x, y, v, d*.
TH, B, W, X, Y, V, D = range(7)
D_MIN_M = 0.05  # the reference's lower clamp of the depth estimate


@pytest.fixture(scope="module")
def replayed_log(tmp_path_factory) -> list:
    """Encoder, gyro and vision samples of a short closed-loop run, read back from its
    run log in time order (the order ``graphnav replay`` feeds them)."""
    cfg = config.load("default")
    cfg = config.override_many(
        cfg, [("run.closed_loop_max_s", RUN_S), ("world.camera_blackouts_s", [list(BLACKOUT_S)])]
    )
    out = tmp_path_factory.mktemp("run")
    run_closed_loop(cfg, out, seed=0, progress=False)
    samples = samples_from_runlog(out, ["encoder", "gyro", "vision"])
    vision = [s for s in samples if isinstance(s, VisionSample)]
    # The log covers what the comparison is about (checked, not assumed).
    assert any(not s.pose_valid for s in vision), "no reduced-mode sample"
    assert any(s.pose_valid and not s.velocity_valid for s in vision)
    assert sum(s.chain_event for s in vision) >= 2, "no re-anchoring"
    return samples


class PaperEkf(ExtendedKalmanFilter):
    """Section IV's filter on filterpy: prediction (15a) to each sample's time, one
    ``update(z, HJacobian, Hx, R)`` with the sample's rows of (15b) (and (20))."""

    def __init__(self, cfg: config.Config) -> None:
        self.cfg = cfg
        ekf, dep = cfg.estimator.ekf, cfg.estimator.depth
        self.depth_state = dep.estimate
        n = 7 if self.depth_state else 6
        super().__init__(dim_x=n, dim_z=1)
        self.x = np.zeros(n)
        stds = [ekf.initial_theta_std_rad, ekf.initial_bias_std_radps]
        stds += [ekf.initial_velocity_std, ekf.initial_pose_std_m, ekf.initial_pose_std_m]
        stds += [ekf.initial_velocity_std]
        if self.depth_state:
            self.x[D] = dep.initial_m
            stds.append(dep.initial_std_m)
        self.P = np.diag(np.square(stds))
        # d* known: the calibrated value the robot was told.
        self.d_known = calibrated_copy(cfg).d_star_m
        self.coupled = self.depth_state and ekf.depth_coupled_jacobian
        self.converged = not self.depth_state
        self.t = 0.0
        self.dt = 0.0
        self.anchor_id: int | None = None
        self.anchor_pose: tuple[float, float, float] | None = None
        self.pose_t: list[float] = []  # filter pose (theta, x, y) after each sample
        self.pose_buf: list[tuple[float, float, float]] = []
        self.depth_rows = 0

    # ---- prediction (15a): midpoint unicycle, its Jacobian, white-noise Q (erratum 6)
    def predict_x(self, u=0) -> None:  # filterpy's hook for the mean (default: F x)
        x, dt = self.x.copy(), self.dt
        th_m = x[TH] + 0.5 * x[W] * dt
        x[TH] = math.remainder(x[TH] + x[W] * dt, 2.0 * math.pi)
        x[X] += x[V] * dt * math.cos(th_m)
        x[Y] += x[V] * dt * math.sin(th_m)
        self.x = x

    def predict_to(self, t: float) -> None:
        dt = t - self.t
        if dt == 0.0:
            return
        ekf, x, n = self.cfg.estimator.ekf, self.x, self.dim_x
        th_m = x[TH] + 0.5 * x[W] * dt
        F = np.eye(n)
        F[TH, W] = dt
        F[X, TH] = -x[V] * dt * math.sin(th_m)
        F[X, W] = -x[V] * dt * math.sin(th_m) * 0.5 * dt
        F[X, V] = dt * math.cos(th_m)
        F[Y, TH] = x[V] * dt * math.cos(th_m)
        F[Y, W] = x[V] * dt * math.cos(th_m) * 0.5 * dt
        F[Y, V] = dt * math.sin(th_m)
        q_bias = max(self.cfg.sensors.gyro.bias_rw_density_radps_sqrts**2, 1e-15)
        c, s = math.cos(x[TH]), math.sin(x[TH])
        Q = np.zeros((n, n))
        Q[TH, TH] = ekf.q_omega * dt**3 / 3
        Q[TH, W] = Q[W, TH] = ekf.q_omega * dt**2 / 2
        Q[W, W] = ekf.q_omega * dt
        Q[B, B] = q_bias * dt
        Q[X, X] = Q[Y, Y] = ekf.q_v * dt**3 / 3
        Q[X, V] = Q[V, X] = c * ekf.q_v * dt**2 / 2
        Q[Y, V] = Q[V, Y] = s * ekf.q_v * dt**2 / 2
        Q[V, V] = ekf.q_v * dt
        if self.depth_state:
            Q[D, D] = ekf.q_depth * dt
        self.F, self.Q, self.dt = F, Q, dt
        self.predict()
        self.t = t

    # ---- the sample's rows of (15b) at the predicted state, (20) with them: tuples
    # (z, h(x), dh/dx, variance, angle residual)
    def rows(self, s) -> list[tuple]:
        cfg, x, n = self.cfg, self.x, self.dim_x

        def e(*pairs) -> np.ndarray:
            h = np.zeros(n)
            for j, c in pairs:
                h[j] = c
            return h

        if isinstance(s, GyroSample):  # omega_g = b + omega (erratum 8)
            g = cfg.sensors.gyro
            std = max(g.noise_density_radps_sqrthz * math.sqrt(g.rate_hz), 1e-6)
            return [(s.omega_radps, lambda x: x[B] + x[W], e((B, 1.0), (W, 1.0)), std**2, False)]
        if isinstance(s, EncoderSample):  # (16), absolute values and a floor (erratum 7)
            enc = cfg.sensors.encoder
            k = s.dt_s * (abs(s.omega_radps) + abs(s.v_mps))
            s_w = enc.delta_omega * k + enc.omega_std_floor_radps
            s_v = enc.delta_v * k + enc.v_std_floor_mps
            return [
                (s.omega_radps, lambda x: x[W], e((W, 1.0)), s_w**2, False),
                (s.v_mps, lambda x: x[V], e((V, 1.0)), s_v**2, False),
            ]
        vis, ekf = cfg.vision, cfg.estimator.ekf
        d_hat = float(x[D]) if self.depth_state else self.d_known
        infl = 1.0 if self.converged else ekf.depth_unconverged_inflation
        # coupled form: x_d = x_r d_hat / d*, v_c = v d_hat / d* (linearised at d* = d_hat)
        k = (lambda x: d_hat / x[D]) if self.coupled else (lambda x: 1.0)
        out = []
        if s.velocity_valid:
            s_vc = vis.sigma_v_c_over_d_per_s * d_hat * (infl if ekf.depth_inflate_v_c else 1.0)
            dv = e((V, 1.0), (D, -x[V] / d_hat)) if self.coupled else e((V, 1.0))
            out += [
                (s.omega_radps, lambda x: x[W], e((W, 1.0)), vis.sigma_omega_c_radps**2, False),
                (s.v_over_d_per_s * d_hat, lambda x: x[V] * k(x), dv, s_vc**2, False),
            ]
        if s.pose_valid:
            s_xy = vis.sigma_xy_d_over_d * d_hat * infl
            dx = e((X, 1.0), (D, -x[X] / d_hat)) if self.coupled else e((X, 1.0))
            dy = e((Y, 1.0), (D, -x[Y] / d_hat)) if self.coupled else e((Y, 1.0))
            out += [
                (s.world_theta_rad, lambda x: x[TH], e((TH, 1.0)), vis.sigma_theta_d_rad**2, True),
                (s.world_x_over_d * d_hat, lambda x: x[X] * k(x), dx, s_xy**2, False),
                (s.world_y_over_d * d_hat, lambda x: x[Y] * k(x), dy, s_xy**2, False),
            ]
            new_anchor = s.chain_event or s.anchor_id != self.anchor_id
            if self.depth_state and not new_anchor and self.anchor_pose is not None:
                out += self.depth_row(s, d_hat)
        return out

    def depth_row(self, s: VisionSample, d_hat: float) -> list[tuple]:
        """(20): y_d = T_d' T / |T_d|^2, T the filter's translation since the anchor in
        the anchor frame; used when |T_d| >= the minimum baseline (erratum 10)."""
        ekf, x = self.cfg.estimator.ekf, self.x
        th_a, x_a, y_a = self.anchor_pose
        dx, dy = x[X] - x_a, x[Y] - y_a
        T = (math.cos(th_a) * dx + math.sin(th_a) * dy, -math.sin(th_a) * dx + math.cos(th_a) * dy)
        tdx, tdy = s.rel_x_over_d, s.rel_y_over_d
        n2 = tdx * tdx + tdy * tdy
        if n2 < ekf.depth_min_baseline_over_d**2:
            return []
        y_d = (tdx * T[0] + tdy * T[1]) / n2
        var = ekf.sigma_depth_meas_m**2 + (d_hat * self.cfg.vision.sigma_xy_d_over_d) ** 2 / n2
        self.depth_rows += 1
        h = np.zeros(self.dim_x)
        h[D] = 1.0
        return [(y_d, lambda x: x[D], h, var, False)]

    def feed(self, s) -> None:
        self.predict_to(float(s.t_s))
        rows = self.rows(s)
        if rows:
            z = np.array([r[0] for r in rows])
            H = np.array([r[2] for r in rows])
            R = np.diag([r[3] for r in rows])
            angle = [i for i, r in enumerate(rows) if r[4]]

            def residual(a, b):
                y = a - b
                for i in angle:
                    y[i] = math.remainder(y[i], 2.0 * math.pi)
                return y

            self.update(
                z,
                HJacobian=lambda x: H,
                Hx=lambda x: np.array([r[1](x) for r in rows]),
                R=R,
                residual=residual,
            )
            self.x[TH] = math.remainder(self.x[TH], 2.0 * math.pi)
            if self.depth_state:
                self.x[D] = max(self.x[D], D_MIN_M)
        pose = (float(self.x[TH]), float(self.x[X]), float(self.x[Y]))
        if self.pose_t and self.pose_t[-1] == self.t:
            self.pose_buf[-1] = pose
        else:
            self.pose_t.append(self.t)
            self.pose_buf.append(pose)
        new_anchor = isinstance(s, VisionSample) and (
            s.chain_event or s.anchor_id != self.anchor_id
        )
        if new_anchor and s.pose_valid:
            self.anchor_id, self.anchor_pose = s.anchor_id, self.pose_at(s.anchor_t_s)
        if not self.converged and self.P[D, D] <= self.cfg.estimator.ekf.depth_converged_std_m**2:
            self.converged = True  # latched: sigma_x_d, sigma_y_d, sigma_v_c no longer inflated

    def pose_at(self, t: float) -> tuple[float, float, float] | None:
        """The filter's pose at the stored time nearest ``t`` (the anchor frame's time)."""
        if not self.pose_t or t < self.pose_t[0] - 1e-6:
            return None
        i = bisect.bisect_left(self.pose_t, t)
        if i >= len(self.pose_t):
            return self.pose_buf[-1]
        if i > 0 and t - self.pose_t[i - 1] < self.pose_t[i] - t:
            i -= 1
        return self.pose_buf[i]


CASES = {
    "known_depth": [],
    "estimated_depth_paper_H": [
        ("estimator.depth.estimate", True),
        ("estimator.ekf.depth_coupled_jacobian", False),
    ],
    "estimated_depth_coupled_H": [
        ("estimator.depth.estimate", True),
        ("estimator.ekf.depth_coupled_jacobian", True),
    ],
}


@pytest.mark.parametrize("case", list(CASES))
def test_ekf_matches_filterpy_on_replayed_log(replayed_log, case) -> None:
    cfg = config.override_many(config.load("default"), CASES[case])
    ekf_cfg = cfg.estimator.ekf
    assert ekf_cfg.history_length_s == 0.0 and not ekf_cfg.correct_time_offsets
    assert all(
        getattr(ekf_cfg, f"{g}_rejection_threshold") == 0.0
        for g in ("gyro", "encoder", "vision_velocity", "vision_pose")
    )
    ref = build_ekf(cfg)
    fp = PaperEkf(cfg)
    np.testing.assert_array_equal(ref.x, fp.x)
    np.testing.assert_array_equal(ref.P, fp.P)
    worst_x = worst_p = worst_rel = 0.0
    for i, s in enumerate(replayed_log):
        ref.feed(s)
        fp.feed(s)
        dx = float(np.max(np.abs(ref.x - fp.x)))
        dp = float(np.max(np.abs(ref.P - fp.P)))
        sd = np.sqrt(np.diag(ref.P))
        rel = float(np.max(np.abs(ref.P - fp.P) / np.outer(sd, sd)))
        assert dx <= TOL and dp <= TOL and rel <= TOL_REL, (
            f"{case}: sample {i} ({type(s).__name__} at t={s.t_s:.4f} s): |dx| = {dx:.3e}, "
            f"|dP| = {dp:.3e} (tolerance {TOL:g}), |dP| / scale = {rel:.3e} ({TOL_REL:g})"
        )
        worst_x, worst_p, worst_rel = max(worst_x, dx), max(worst_p, dp), max(worst_rel, rel)
    if cfg.estimator.depth.estimate:
        assert fp.depth_rows > 0, "no depth measurement (20) in the log"
        # d* converged during the log: rows with and without the inflation were compared
        assert fp.converged and ref.depth_converged
    print(
        f"{case}: {len(replayed_log)} samples, max |dx| {worst_x:.1e}, max |dP| {worst_p:.1e}, "
        f"max |dP| / scale {worst_rel:.1e}"
    )
