"""PoseHistory against the analytic poses of a constant-twist drive."""

from __future__ import annotations

import math

import numpy as np

from graphnav.sim.pose_history import PoseHistory


def _arc(t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    v, w = 0.5, 2.0  # fast turn: the heading wraps several times
    th = w * t
    return v / w * np.sin(th), v / w * (1.0 - np.cos(th)), th


def test_pose_history_interpolates_a_turning_drive_across_wraps_and_compactions() -> None:
    hist = PoseHistory(keep_s=0.14)
    dt = 0.0025
    for k in range(2000):  # 5 s: many times the buffer's capacity, heading past 2 pi x 1.5
        t = k * dt
        x, y, th = (float(q) for q in _arc(np.array(t)))
        hist.append(t, x, y, math.remainder(th, 2.0 * math.pi))  # wrapped, as World's
        if k % 97 == 50:
            q = t - np.linspace(0.0, 0.12, 7)
            x_h, y_h, th_h = hist.pose_at(q)
            x_t, y_t, th_t = _arc(q)
            # chord error of linear interpolation: v dt (w dt) / 8 ~ 3e-6 m
            np.testing.assert_allclose(x_h, x_t, atol=5e-6)
            np.testing.assert_allclose(y_h, y_t, atol=5e-6)
            dth = np.array([math.remainder(a - b, 2.0 * math.pi) for a, b in zip(th_h, th_t)])
            assert np.max(np.abs(dth)) < 1e-9
            assert np.all(np.abs(np.diff(th_h)) < 0.5)  # unwrapped: continuous in time


def test_pose_history_clamps_and_keeps_the_newest_pose_of_an_instant() -> None:
    hist = PoseHistory(keep_s=0.1)
    hist.append(0.0, 1.0, 2.0, 0.5)
    x, y, th = hist.pose_at(np.array([-1.0, 0.0, 3.0]))
    np.testing.assert_array_equal(x, [1.0, 1.0, 1.0])
    np.testing.assert_array_equal(th, [0.5, 0.5, 0.5])
    hist.append(0.0, 3.0, 2.0, 0.5)  # same instant: replaces
    hist.append(1.0, 5.0, 2.0, 0.5)
    x, _, _ = hist.pose_at(np.array([-1.0, 0.5, 2.0]))
    np.testing.assert_allclose(x, [3.0, 4.0, 5.0])
