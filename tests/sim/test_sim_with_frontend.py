"""Cross-check: the real vision front-end on rendered frames recovers the true motion.

An integration test of the simulator's frame conventions (R_robot_camera, K, the
ceiling at d*) against vision/: if either side gets a frame wrong, the chained pose
drifts away from the truth at once.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from sim_helpers import make_cfg

from graphnav.core.measurements import CameraFrame, ControlCommand
from graphnav.sim.world import World

frontend = pytest.importorskip("vision.frontend")


def test_frontend_on_rendered_frames_tracks_truth() -> None:
    cfg = make_cfg({"world": {"texture_size_m": 8.0}})
    world = World(cfg, 0)
    cam = cfg.sensors.camera
    fe = frontend.Frontend(cfg.vision, world.camera.K, (cam.width_px, cam.height_px))
    d = cfg.world.d_star_m
    errors, anchors = [], set()
    for k in range(1, 91):
        for s in world.advance(k / 30, ControlCommand(0.0, 0.2, 0.25)):
            if isinstance(s, CameraFrame):
                vs = fe.process(s)
                g = world.truth()  # camera ticks coincide with the step ends here
                assert vs.pose_valid, vs.reason
                anchors.add(vs.anchor_id)
                errors.append(
                    (
                        vs.world_x_over_d * d - g.x_m,
                        vs.world_y_over_d * d - g.y_m,
                        math.remainder(vs.world_theta_rad - g.theta_rad, 2 * math.pi),
                    )
                )
    e = np.array(errors)
    assert len(anchors) >= 2  # at least one chain event in 0.6 m
    assert np.abs(e[:, :2]).max() < 0.01  # 1 cm after 0.6 m
    assert np.abs(e[:, 2]).max() < math.radians(1.0)
