"""Ideal vision: anchor-relative and chained poses against the simulator's truth."""

from __future__ import annotations

import math

import numpy as np
from sim_helpers import NOISE_FREE, make_cfg

from graphnav.core.measurements import ControlCommand, GroundTruthSample, VisionSample
from graphnav.core.se2 import between, compose, inverse
from graphnav.sim.world import World

# Ground truth at 300 Hz so that every 30 Hz camera time has a truth sample.
IDEAL = {
    "vision": {"mode": "ideal", "ideal": {"chain_distance_m": 0.5}},
    "sensors": {"groundtruth": {"rate_hz": 300.0}},
}


def drive(cfg, until=40.0, v=0.2, w=0.15, seed=0):
    world = World(cfg, seed, render=False)
    samples = world.advance(until, ControlCommand(0.0, v, w))
    gt = {round(s.t_s, 9): s for s in samples if isinstance(s, GroundTruthSample)}
    vis = [s for s in samples if isinstance(s, VisionSample)]
    return vis, gt


def test_se2_identities() -> None:
    rng = np.random.default_rng(0)
    for _ in range(50):
        a = tuple(rng.uniform(-2, 2, 3))
        b = tuple(rng.uniform(-2, 2, 3))
        np.testing.assert_allclose(compose(a, between(a, b)), b, atol=1e-12)
        np.testing.assert_allclose(compose(a, inverse(a)), (0, 0, 0), atol=1e-12)


def test_noise_free_rel_and_world_poses_equal_truth() -> None:
    cfg = make_cfg(NOISE_FREE, IDEAL)
    d = cfg.world.d_star_m
    vis, gt = drive(cfg)
    assert len(vis) == 1200
    anchors = {}
    for s in vis:
        truth = gt[round(s.t_s, 9)]
        pose = (truth.x_m, truth.y_m, truth.theta_rad)
        if s.chain_event:
            anchors[s.anchor_id] = pose
            assert s.rel_x_over_d == s.rel_y_over_d == s.rel_theta_rad == 0.0
        rel = between(anchors[s.anchor_id], pose)
        np.testing.assert_allclose([s.rel_x_over_d * d, s.rel_y_over_d * d], rel[:2], atol=1e-9)
        assert abs(math.remainder(s.rel_theta_rad - rel[2], 2 * math.pi)) < 1e-9
        np.testing.assert_allclose(
            [s.world_x_over_d * d, s.world_y_over_d * d], pose[:2], atol=1e-9
        )
        assert abs(math.remainder(s.world_theta_rad - pose[2], 2 * math.pi)) < 1e-9
        assert abs(s.omega_radps - truth.omega_radps) < 1e-12
        assert abs(s.v_over_d_per_s * d - truth.v_mps) < 1e-12
        assert s.pose_valid and s.velocity_valid
    # Chain events every chain_distance_m of travel (0.5 m at 0.2 m/s: every 2.5 s,
    # at the first frame at or beyond it).
    t_chain = np.array([s.t_s for s in vis if s.chain_event])
    assert len(t_chain) == 16
    gaps = np.diff(t_chain)
    assert np.all(gaps >= 2.5 - 1e-9) and np.all(gaps <= 2.5 + 1 / 30 + 1e-9)
    assert vis[0].chain_event and vis[0].anchor_id == 0


def test_noisy_chain_error_accumulates_only_at_chain_events() -> None:
    cfg = make_cfg(IDEAL)
    d = cfg.world.d_star_m
    vis, gt = drive(cfg, until=20.0)
    std = cfg.vision.ideal.rel_pos_std_over_d
    errs = []
    for s in vis:
        t = gt[round(s.t_s, 9)]
        errs.append(s.world_x_over_d - t.x_m / d)
    assert np.std(np.diff(errs)) < 4 * std  # white per-frame noise, no drift per frame
    assert np.std(errs) > 0


def test_textureless_patch_invalidates_then_reacquires() -> None:
    cfg = make_cfg(
        NOISE_FREE,
        IDEAL,
        {
            "world": {
                "textureless_patches": [
                    {"x_min_m": 1.0, "y_min_m": -1.0, "x_max_m": 2.0, "y_max_m": 1.0}
                ]
            }
        },
    )
    vis, gt = drive(cfg, until=15.0, v=0.2, w=0.0)
    inside = [s for s in vis if 1.0 <= gt[round(s.t_s, 9)].x_m <= 2.0]
    assert inside and all(not s.pose_valid and not s.velocity_valid for s in inside)
    assert all(s.reason == "textureless patch" and math.isnan(s.world_x_over_d) for s in inside)
    after = [s for s in vis if gt[round(s.t_s, 9)].x_m > 2.0]
    assert after[0].chain_event and after[0].reason.startswith("reacquired")
    d = cfg.world.d_star_m
    for s in after:
        assert s.pose_valid
        assert abs(s.world_x_over_d * d - gt[round(s.t_s, 9)].x_m) < 1e-9
