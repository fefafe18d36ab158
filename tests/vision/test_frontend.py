"""Front-end on rendered images: accuracy vs truth, ROI chaining, bad frames never raise."""

from __future__ import annotations

import math

import numpy as np
import pytest
from ceiling_render import CeilingRenderer, default_K

from graphnav.core.measurements import CameraFrame, VisionSample
from vision.frontend import Frontend
from vision.params import VisionParams

D = 2.22


@pytest.fixture(scope="module")
def ceiling() -> CeilingRenderer:
    return CeilingRenderer.make(np.random.default_rng(11))


def _arc(t: np.ndarray, v: float, om: float) -> np.ndarray:
    """Unicycle from the origin at constant (v, om): (N, 3) x, y, theta."""
    return np.column_stack([v / om * np.sin(om * t), v / om * (1 - np.cos(om * t)), om * t])


def _drive(ceiling, poses, t, params=None, **kw):
    rng = np.random.default_rng(5)
    fe = Frontend(params or VisionParams(), ceiling.K, (640, 480), **kw)
    out = []
    for i, (ti, p) in enumerate(zip(t, poses, strict=True)):
        out.append(fe.process(CameraFrame(float(ti), i, ceiling.render(*p, rng))))
    return fe, out


@pytest.fixture(scope="module")
def arc_run(ceiling):
    t = np.arange(0.0, 4.0, 1 / 30)
    poses = _arc(t, 0.4, 0.3)
    fe, samples = _drive(ceiling, poses, t)
    return t, poses, fe, samples


def test_arc_velocity_and_chained_pose_match_truth(arc_run):
    t, poses, _, samples = arc_run
    assert all(s.pose_valid for s in samples)
    assert all(s.velocity_valid for s in samples[1:]) and not samples[0].velocity_valid
    om = np.array([s.omega_radps for s in samples[1:]])
    v = np.array([s.v_over_d_per_s for s in samples[1:]]) * D
    vy = np.array([s.vy_over_d_per_s for s in samples[1:]]) * D
    assert np.sqrt(np.mean((om - 0.3) ** 2)) < 0.01
    assert np.sqrt(np.mean((v - 0.4) ** 2)) < 0.01
    assert np.sqrt(np.mean(vy**2)) < 0.01
    wx = np.array([s.world_x_over_d for s in samples]) * D
    wy = np.array([s.world_y_over_d for s in samples]) * D
    wth = np.array([s.world_theta_rad for s in samples])
    dist = 0.4 * t[-1]
    assert np.max(np.hypot(wx - poses[:, 0], wy - poses[:, 1])) < 0.01 * dist
    assert np.max(np.abs(wth - poses[:, 2])) < math.radians(1.0)


def test_roi_chaining_semantics(arc_run):
    t, poses, _, samples = arc_run
    chains = [i for i, s in enumerate(samples) if s.chain_event]
    assert chains[0] == 0 and len(chains) >= 3  # 1.6 m of travel: several new sets
    ids = [s.anchor_id for s in samples]
    assert ids == sorted(ids) and ids[-1] == len(chains) - 1
    for i in chains:
        s = samples[i]
        assert s.anchor_t_s == s.t_s and (s.rel_x_over_d, s.rel_y_over_d, s.rel_theta_rad) == (
            0.0,
            0.0,
            0.0,
        )
    # Relative pose = robot now in the anchor robot frame (translation / d*).
    for i in range(len(samples)):
        j = int(np.searchsorted(t, samples[i].anchor_t_s))
        xa, ya, tha = poses[j]
        dx, dy = poses[i, 0] - xa, poses[i, 1] - ya
        rel_x = (math.cos(tha) * dx + math.sin(tha) * dy) / D
        rel_y = (-math.sin(tha) * dx + math.cos(tha) * dy) / D
        assert samples[i].rel_x_over_d == pytest.approx(rel_x, abs=2e-3)
        assert samples[i].rel_y_over_d == pytest.approx(rel_y, abs=2e-3)
        assert samples[i].rel_theta_rad == pytest.approx(poses[i, 2] - tha, abs=2e-3)


def test_debug_points_and_rois(arc_run):
    _, _, fe, samples = arc_run
    dbg = fe.debug
    assert dbg.inner_roi_px == (120, 120, 520, 360) and dbg.outer_roi_px == (30, 30, 610, 450)
    pts = dbg.points_px[samples[-1].anchor_id]
    assert pts.ndim == 2 and pts.shape[1] == 2 and pts.shape[0] == samples[-1].n_features


def _invalid(s: VisionSample, match: str) -> None:
    assert isinstance(s, VisionSample)
    assert not s.pose_valid and not s.velocity_valid and match in s.reason, s.reason


def test_bad_frames_give_invalid_samples_not_exceptions(ceiling):
    rng = np.random.default_rng(0)
    fe = Frontend(VisionParams(), ceiling.K, (640, 480))
    good = ceiling.render(0.0, 0.0, 0.0, rng)
    assert fe.process(CameraFrame(0.0, 0, good)).pose_valid
    nan_img = good.astype(float)
    nan_img[10, 10] = np.nan
    _invalid(fe.process(CameraFrame(0.03, 1, nan_img)), "dtype")
    _invalid(fe.process(CameraFrame(0.03, 1, good[:100])), "shape")
    _invalid(fe.process(CameraFrame(0.03, 1, good.astype(np.uint16))), "dtype")
    _invalid(fe.process(CameraFrame(float("nan"), 1, good)), "non-finite time")
    _invalid(fe.process(CameraFrame(0.0, 1, good)), "not after")
    _invalid(fe.process(None), "CameraFrame")  # type: ignore[arg-type]
    _invalid(fe.process(CameraFrame(0.03, 1, [[0]])), "numpy")  # type: ignore[arg-type]
    # State survived: the next good frame tracks the first anchor.
    s = fe.process(CameraFrame(0.066, 2, ceiling.render(0.01, 0.0, 0.0, rng)))
    assert s.pose_valid and s.velocity_valid and s.anchor_id == 0 and not s.chain_event


def test_black_frames_lose_features_then_recover_with_gap_anchor(ceiling):
    rng = np.random.default_rng(1)
    seeded = []

    def reseed(t_s):
        seeded.append(t_s)
        return (1.0, 2.0, 0.5)

    fe = Frontend(VisionParams(), ceiling.K, (640, 480), anchor_pose_callback=reseed)
    black = np.zeros((480, 640), np.uint8)
    s0 = fe.process(CameraFrame(0.0, 0, black))
    _invalid(s0, "too few features")
    assert s0.anchor_id == -1
    assert fe.process(CameraFrame(0.033, 1, ceiling.render(0, 0, 0, rng))).chain_event
    assert fe.process(CameraFrame(0.066, 2, ceiling.render(0.005, 0, 0, rng))).pose_valid
    _invalid(fe.process(CameraFrame(0.1, 3, black)), "too few features")
    _invalid(fe.process(CameraFrame(0.133, 4, black)), "no feature set")
    assert seeded == []
    s = fe.process(CameraFrame(0.166, 5, ceiling.render(0.3, 0, 0, rng)))
    assert s.pose_valid and s.chain_event and s.anchor_id == 1 and fe.debug.new_anchor_after_gap
    assert seeded == [0.166] and (s.world_x_over_d, s.world_y_over_d) == (1.0, 2.0)
    assert s.reason.startswith("reacquired after feature loss")


def test_few_and_collinear_features():
    K = default_K()
    fe = Frontend(VisionParams(), K, (640, 480))
    one_square = np.zeros((480, 640), np.uint8)
    one_square[200:240, 300:340] = 255  # 4 corners < min_features
    _invalid(fe.process(CameraFrame(0.0, 0, one_square)), "too few features")
    strip = np.zeros((480, 640), np.uint8)
    for x in range(130, 510, 12):  # a row of small blobs: corners on two nearby lines
        strip[238:241, x : x + 5] = 255
    fe2 = Frontend(VisionParams(min_corner_quality=0.0), K, (640, 480))
    _invalid(fe2.process(CameraFrame(0.0, 0, strip)), "collinear")


def test_frontend_rejects_bad_K():
    with pytest.raises(ValueError, match="K"):
        Frontend(VisionParams(), np.eye(2), (640, 480))


def test_textureless_patch_invalidates_then_recovers():
    # Straight at 0.8 m/s (15 Hz frames) over a 3 m texture-less patch (x in [2, 5] m):
    # the inner ROI (1.07 m along x) is blank for x in about [2.5, 4.5] m.
    ceiling = CeilingRenderer.make(np.random.default_rng(2), patches_m=((2.0, -4.0, 5.0, 4.0),))
    t = np.arange(0.0, 7.5, 1 / 15)
    poses = np.column_stack([0.8 * t, np.zeros_like(t), np.zeros_like(t)])
    fe = Frontend(VisionParams(), ceiling.K, (640, 480))
    rng = np.random.default_rng(3)
    samples, gap_flags = [], []
    for i, (ti, p) in enumerate(zip(t, poses, strict=True)):
        samples.append(fe.process(CameraFrame(float(ti), i, ceiling.render(*p, rng))))
        gap_flags.append(fe.debug.new_anchor_after_gap)
    valid = np.array([s.pose_valid for s in samples])
    x = poses[:, 0]
    assert valid[x < 1.5].all() and valid[x > 5.5].all()
    assert not valid[(x > 3.0) & (x < 4.0)].any()
    reasons = {s.reason.split(":")[1].split("(")[0].strip() for s in samples if not s.pose_valid}
    allowed = {"too few features", "no feature set", "low inlier ratio", "degenerate geometry"}
    assert reasons <= allowed, reasons
    first_back = int(np.flatnonzero(~valid)[-1]) + 1
    assert samples[first_back].chain_event and gap_flags[first_back]
    assert samples[first_back].reason.startswith("reacquired")
    # Before the gap the chained pose is good; after it, it restarts from the last valid pose.
    last_good = int(np.flatnonzero(~valid)[0]) - 1
    assert abs(samples[last_good].world_x_over_d * D - x[last_good]) < 0.01 * x[last_good]
    assert samples[first_back].world_x_over_d == pytest.approx(samples[last_good].world_x_over_d)


@pytest.mark.parametrize(
    ("continuous", "discrete"), [("general", "general"), ("planar", "known_normal")]
)
def test_other_methods_agree_with_truth(ceiling, continuous, discrete):
    t = np.arange(0.0, 1.5, 1 / 30)
    poses = _arc(t, 0.4, 0.3)
    p = VisionParams(continuous_method=continuous, discrete_method=discrete)
    _, samples = _drive(ceiling, poses, t, params=p)
    om = np.array([s.omega_radps for s in samples[1:]])
    v = np.array([s.v_over_d_per_s for s in samples[1:]]) * D
    assert np.sqrt(np.mean((om - 0.3) ** 2)) < 0.01 and np.sqrt(np.mean((v - 0.4) ** 2)) < 0.01
    wx = np.array([s.world_x_over_d for s in samples]) * D
    wth = np.array([s.world_theta_rad for s in samples])
    assert np.max(np.abs(wx - poses[:, 0])) < 0.005 and np.max(np.abs(wth - poses[:, 2])) < 0.005
