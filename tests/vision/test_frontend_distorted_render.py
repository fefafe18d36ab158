"""Front-end end to end on rendered images through a distorted lens, with a mount yaw and a
lever arm: tracking in the raw image, undistorted points, the anchor tracking warped
through the lens, the mount in the camera -> robot step.

The pinhole test renderer (ceiling_render.py) is made to see through the lens by a
remap: raw pixel p shows the pinhole image at undistort(p). A camera with mount yaw
delta and lever arm l on a robot at (x, y, theta) is a pinhole camera at the "robot"
pose (x, y) + R(theta) l, theta + delta (the yaw is about the shared z axis).
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from ceiling_render import CeilingRenderer

from graphnav.core.measurements import CameraFrame
from vision.frontend import Frontend
from vision.params import VisionParams

D = 2.22
DIST = np.array([-0.27, 0.1, 0.0005, -0.0005, 0.0])
YAW = 0.0087
LEVER = (0.05, -0.02)


@pytest.fixture(scope="module")
def distorted_run():
    ceiling = CeilingRenderer.make(np.random.default_rng(11))
    K = ceiling.K
    u, v = np.meshgrid(np.arange(640, dtype=np.float64), np.arange(480, dtype=np.float64))
    raw = np.stack([u.ravel(), v.ravel()], 1).reshape(-1, 1, 2)
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-10)
    und = cv2.undistortPoints(raw, K, DIST, None, None, K, crit).reshape(480, 640, 2)
    map_x, map_y = und[..., 0].astype(np.float32), und[..., 1].astype(np.float32)
    t = np.arange(0.0, 3.0, 1 / 30)
    om, vel = 0.3, 0.4
    poses = np.column_stack([vel / om * np.sin(om * t), vel / om * (1 - np.cos(om * t)), om * t])
    rng = np.random.default_rng(5)
    frames = []
    for i, (ti, (x, y, th)) in enumerate(zip(t, poses, strict=True)):
        cx = x + math.cos(th) * LEVER[0] - math.sin(th) * LEVER[1]
        cy = y + math.sin(th) * LEVER[0] + math.cos(th) * LEVER[1]
        pinhole = ceiling.render(cx, cy, th + YAW, rng)
        frames.append(CameraFrame(float(ti), i, cv2.remap(pinhole, map_x, map_y, cv2.INTER_LINEAR)))
    return K, t, poses, frames


def _run(K, frames, **kw):
    fe = Frontend(VisionParams(), K, (640, 480), d_star_callback=lambda t_s: D, **kw)
    return [fe.process(f) for f in frames]


def _errors(samples, t, poses):
    wx = np.array([s.world_x_over_d for s in samples]) * D
    wy = np.array([s.world_y_over_d for s in samples]) * D
    wth = np.array([s.world_theta_rad for s in samples])
    # The first anchor's world pose is the origin: compare motion relative to frame 0.
    pos = float(np.max(np.hypot(wx - poses[:, 0], wy - poses[:, 1])))
    return pos, float(np.max(np.abs(wth - poses[:, 2])))


def test_distorted_lens_with_mount_tracks_the_truth(distorted_run):
    K, t, poses, frames = distorted_run
    samples = _run(K, frames, dist_coeffs=DIST, mount_yaw_rad=YAW, lever_arm_m=LEVER)
    assert sum(s.pose_valid for s in samples) == len(samples)
    pos, th = _errors(samples, t, poses)
    dist = 0.4 * t[-1]
    assert pos < 0.01 * dist and th < math.radians(1.0)
    om = np.array([s.omega_radps for s in samples[1:]])
    v = np.array([s.v_over_d_per_s for s in samples[1:]]) * D
    assert np.sqrt(np.mean((om - 0.3) ** 2)) < 0.01
    assert np.sqrt(np.mean((v - 0.4) ** 2)) < 0.01
    # The same frames without undistortion: clearly worse (the test can fail).
    plain = _run(K, frames, mount_yaw_rad=YAW, lever_arm_m=LEVER)
    valid = [s.pose_valid for s in plain]
    pos0 = _errors(plain, t, poses)[0] if all(valid) else math.inf
    assert pos0 > 3 * pos
