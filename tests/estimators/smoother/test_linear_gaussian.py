"""The smoother's newest estimate is the Kalman filter's on a linear-Gaussian toy.

Straight-line motion along x (theta = y = 0 measured exactly, so the (x, v) block
decouples and is linear): WNOA prior (= the EKF's Q, erratum 6) on (x, v),
encoder v at each keyframe, and the chained world pose (fallback factor: the anchor
is not a keyframe) as an x measurement. A 2-state KF with the same Q and R must give
the same filtered mean and variance at every keyframe, across marginalisation.
"""

from __future__ import annotations

import numpy as np

from graphnav.core.measurements import EncoderSample, VisionSample
from graphnav.estimators.smoother import build_smoother

from .scenario import make_cfg


def test_newest_estimate_equals_kalman_filter():
    cfg = make_cfg({"estimator.smoother": {"lag_s": 0.5, "marginalize_every_s": 0.0}})
    d = cfg.world.d_star_m
    q_v = cfg.estimator.ekf.q_v
    sp = cfg.estimator.smoother
    r_x = (cfg.vision.sigma_xy_d_over_d * d) ** 2
    r_v = cfg.sensors.encoder.v_std_floor_mps**2  # (16) at rest-like tiny dt: the floor
    rng = np.random.default_rng(5)
    sm = build_smoother(cfg)
    dt = 0.1
    x_kf = np.zeros(2)
    P_kf = np.diag([sp.initial_pose_std_m**2, sp.initial_velocity_std_mps**2])
    for k in range(30):
        t = 0.05 + k * dt
        z_v = 0.2 + 0.05 * rng.standard_normal()
        z_x = 0.2 * t + 0.01 * rng.standard_normal()
        # encoder sample "at" t (dt_s tiny: interpolation weight 1, sigma = floor)
        sm.feed(EncoderSample(t, 0, 0, 1e-9, z_v, 0.0))
        sm.feed(
            VisionSample(
                t,
                7,
                -1.0,
                False,
                0.0,
                0.0,
                0.0,
                z_x / d,
                0.0,
                0.0,
                0.0,
                0.0,
                0.0,
                True,
                False,
            )  # fmt: skip
        )
        if k > 0:  # KF predict (15a) with the WNOA / erratum-6 Q
            F = np.array([[1.0, dt], [0.0, 1.0]])
            Q = q_v * np.array([[dt**3 / 3, dt**2 / 2], [dt**2 / 2, dt]])
            x_kf = F @ x_kf
            P_kf = F @ P_kf @ F.T + Q
        for H, z, r in ((np.array([[0.0, 1.0]]), z_v, r_v), (np.array([[1.0, 0.0]]), z_x, r_x)):
            S = H @ P_kf @ H.T + r
            K = P_kf @ H.T / S
            x_kf = x_kf + (K * (z - H @ x_kf)).ravel()
            P_kf = (np.eye(2) - K @ H) @ P_kf
        est = sm.estimate(t)
        np.testing.assert_allclose([est.x_m, est.v_mps], x_kf, rtol=1e-5, atol=1e-7)
        np.testing.assert_allclose(est.P_pose[0, 0], P_kf[0, 0], rtol=1e-4)
        assert abs(est.y_m) < 1e-9 and abs(est.theta_rad) < 1e-9
