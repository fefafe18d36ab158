"""Front-end side of lens distortion and camera mount (docs/design/vision.md).

Synthetic feature points: ceiling points projected with ``cv2.projectPoints`` through a
distorted lens from a camera with a mount yaw and a lever arm, then handed to the
front-end's pose and velocity steps (the homographies; tracking is tested elsewhere).
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from vision.chain import (
    R_ROBOT_CAMERA,
    lever_arm_pose_correction,
    lever_arm_velocity_correction,
    robot_camera_rotation,
)
from vision.frontend import Frontend
from vision.params import VisionParams
from vision.undistort import Lens

W, H = 640, 480
K = np.array([[500.0, 0.0, 319.5], [0.0, 500.0, 239.5], [0.0, 0.0, 1.0]])
DIST = np.array([-0.27, 0.1, 0.001, -0.0005, 0.0])  # a 640x480 wide lens
D_STAR = 2.22
YAW = 0.015  # mount yaw [rad]
LEVER = (0.06, -0.03)  # camera centre in the robot frame [m]


def _rz(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _compose(a, b):
    c, s = math.cos(a[2]), math.sin(a[2])
    return a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], a[2] + b[2]


def _relative(a, b):
    c, s = math.cos(a[2]), math.sin(a[2])
    dx, dy = b[0] - a[0], b[1] - a[1]
    return c * dx + s * dy, -s * dx + c * dy, b[2] - a[2]


def _ceiling_points(n: int = 400, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    xy = rng.uniform(-2.5, 2.5, size=(n, 2))
    return np.column_stack([xy, np.full(n, D_STAR)])


def _project(P: np.ndarray, pose, yaw=YAW, lever=LEVER, dist=DIST) -> np.ndarray:
    """Raw pixels of world points seen from robot ``pose`` (level camera)."""
    x, y, th = pose
    R_wc = _rz(th) @ robot_camera_rotation(yaw)
    c = np.array([x, y, 0.0]) + _rz(th) @ np.array([lever[0], lever[1], 0.0])
    P_cam = (P - c) @ R_wc  # R_wc^T (P - c), row-wise
    px, _ = cv2.projectPoints(P_cam, np.zeros(3), np.zeros(3), K, dist)
    return px.reshape(-1, 2)


def _visible(*pxs: np.ndarray) -> np.ndarray:
    ok = np.ones(pxs[0].shape[0], bool)
    for px in pxs:
        ok &= (px[:, 0] > 10) & (px[:, 0] < W - 10) & (px[:, 1] > 10) & (px[:, 1] < H - 10)
    return ok


def _frontend(method: str = "known_normal", **kw) -> Frontend:
    params = VisionParams(discrete_method=method, continuous_method=method)
    kw.setdefault("d_star_callback", lambda t_s: D_STAR)
    return Frontend(params, kw.pop("K", K), (W, H), **kw)


ANCHOR = (0.4, -0.3, 0.5)
STEP = (0.15, 0.06, 0.2)  # robot motion in the anchor robot frame (x, y [m], theta)


def _pair(dist=DIST):
    P = _ceiling_points()
    cur = _compose(ANCHOR, STEP)
    a, c = _project(P, ANCHOR, dist=dist), _project(P, cur, dist=dist)
    ok = _visible(a, c)
    assert ok.sum() > 60
    return a[ok].astype(np.float32), c[ok].astype(np.float32)


def _rel_truth():
    rel = _relative(ANCHOR, _compose(ANCHOR, STEP))
    return np.array([rel[0] / D_STAR, rel[1] / D_STAR, rel[2]])


@pytest.mark.parametrize("method", ["known_normal", "general"])
def test_pose_right_with_distortion_yaw_and_lever_arm_on_truth_and_copy(method: str) -> None:
    a, c = _pair()
    fe = _frontend(method, dist_coeffs=DIST, mount_yaw_rad=YAW, lever_arm_m=LEVER)
    q, rel, *_ = fe._pose(a, c, 0.0)
    assert q.valid, q.reason
    np.testing.assert_allclose(rel, _rel_truth(), atol=2e-6)
    # The paper's ideal-camera front-end on the same points is far off (the test can fail).
    q0, rel0, *_ = _frontend(method)._pose(a, c, 0.0)
    assert np.max(np.abs(np.asarray(rel0) - _rel_truth())) > 1e-2


def test_pose_error_from_a_yaw_calibration_error_is_the_predicted_rotation() -> None:
    a, c = _pair()
    d_yaw = 0.0087
    fe = _frontend(dist_coeffs=DIST, mount_yaw_rad=YAW + d_yaw, lever_arm_m=LEVER)
    _, rel, *_ = fe._pose(a, c, 0.0)
    truth = _rel_truth()
    # Camera motion rotated into the robot frame by (yaw + d) instead of yaw: the
    # camera-centred translation turns by d_yaw; the lever-arm term is exact.
    p_cam = truth[:2] - (np.eye(2) - _rz(truth[2])[:2, :2]) @ (np.array(LEVER) / D_STAR)
    predicted = _rz(d_yaw)[:2, :2] @ p_cam + (truth[:2] - p_cam)
    np.testing.assert_allclose(rel[:2], predicted, atol=2e-6)
    assert rel[2] == pytest.approx(truth[2], abs=2e-6)
    assert np.linalg.norm(rel[:2] - truth[:2]) == pytest.approx(
        d_yaw * np.linalg.norm(p_cam), rel=0.01
    )


def test_pose_error_from_a_lever_arm_calibration_error_is_predicted() -> None:
    a, c = _pair()
    d_l = np.array([0.005, -0.005])
    fe = _frontend(dist_coeffs=DIST, mount_yaw_rad=YAW, lever_arm_m=tuple(np.add(LEVER, d_l)))
    _, rel, *_ = fe._pose(a, c, 0.0)
    truth = _rel_truth()
    predicted = truth[:2] + (np.eye(2) - _rz(truth[2])[:2, :2]) @ (d_l / D_STAR)
    np.testing.assert_allclose(rel[:2], predicted, atol=2e-6)


def test_pose_error_from_a_focal_calibration_error_is_about_the_predicted_scale() -> None:
    # Pinhole lens: the focal error is then a pure scale of the normalised coordinates
    # (with a distorted lens it also moves the radius at which the model is evaluated).
    a, c = _pair(dist=np.zeros(5))
    eps = 0.005  # 0.5 % focal error (lab_realistic.toml)
    K_cal = K.copy()
    K_cal[0, 0] *= 1 + eps
    K_cal[1, 1] *= 1 + eps
    fe = _frontend(K=K_cal, mount_yaw_rad=YAW, lever_arm_m=LEVER)
    _, rel, *_ = fe._pose(a, c, 0.0)
    truth = _rel_truth()
    lever = (np.eye(2) - _rz(truth[2])[:2, :2]) @ (np.array(LEVER) / D_STAR)
    # Normalised coordinates shrink by 1 / (1 + eps): so does the camera's translation / d*.
    predicted = (truth[:2] - lever) / (1 + eps) + lever
    err, err_pred = np.linalg.norm(rel[:2] - truth[:2]), np.linalg.norm(predicted - truth[:2])
    assert err == pytest.approx(err_pred, rel=0.3)
    assert err > 0.5 * eps * np.linalg.norm(truth[:2] - lever)


def test_pose_without_undistortion_is_off_and_with_copy_residual_close() -> None:
    a, c = _pair()
    exact = _frontend(dist_coeffs=DIST, mount_yaw_rad=YAW, lever_arm_m=LEVER)._pose(a, c, 0.0)[1]
    # A checkerboard-calibration residual (lab_realistic.toml stds, one draw).
    resid = DIST + np.array([0.0026, -0.0104 * 0.9, 0.00019, -0.00018, 0.0132 * 0.8])
    near = _frontend(dist_coeffs=resid, mount_yaw_rad=YAW, lever_arm_m=LEVER)._pose(a, c, 0.0)[1]
    none = _frontend(mount_yaw_rad=YAW, lever_arm_m=LEVER)._pose(a, c, 0.0)[1]
    e_near = np.abs(np.asarray(near) - _rel_truth()).max()
    e_none = np.abs(np.asarray(none) - _rel_truth()).max()
    assert np.abs(np.asarray(exact) - _rel_truth()).max() < 2e-6
    assert e_near < 0.1 * e_none


def test_velocity_lever_arm_correction_in_a_turn_on_the_spot() -> None:
    P = _ceiling_points(600, seed=3)
    omega, dt = 0.3, 1.0 / 30.0
    p0 = (0.2, 0.1, 0.3)
    p1 = (p0[0], p0[1], p0[2] + omega * dt)  # rotation about the robot centre
    a, b = _project(P, p0), _project(P, p1)
    ok = _visible(a, b)
    a, b = a[ok].astype(np.float32), b[ok].astype(np.float32)
    fe = _frontend(dist_coeffs=DIST, mount_yaw_rad=YAW, lever_arm_m=LEVER)
    q, vel = fe._velocity(a, b, dt, 0.0)
    assert q.valid
    assert vel[0] == pytest.approx(omega, rel=1e-3)
    assert abs(vel[1]) < 1e-4 and abs(vel[2]) < 1e-4
    # Without the lever arm the camera centre's own velocity omega x l shows up.
    fe0 = _frontend(dist_coeffs=DIST, mount_yaw_rad=YAW)
    _, vel0 = fe0._velocity(a, b, dt, 0.0)
    assert vel0[1] == pytest.approx(-omega * LEVER[1] / D_STAR, rel=0.02)
    assert vel0[2] == pytest.approx(omega * LEVER[0] / D_STAR, rel=0.02)


def test_lever_arm_identities() -> None:
    lever = (0.03, -0.02)
    assert lever_arm_pose_correction((0.1, 0.2, 0.0), lever) == pytest.approx((0.1, 0.2, 0.0))
    x, y, th = lever_arm_pose_correction((0.0, 0.0, math.pi), lever)
    assert (x, y) == pytest.approx((2 * lever[0], 2 * lever[1]))
    assert lever_arm_velocity_correction((0.0, 0.1, 0.2), lever) == (0.0, 0.1, 0.2)
    assert np.allclose(robot_camera_rotation(0.0), R_ROBOT_CAMERA)


def test_frontend_requires_a_depth_source_for_a_lever_arm() -> None:
    with pytest.raises(ValueError, match="d_star_callback"):
        Frontend(VisionParams(), K, (W, H), lever_arm_m=(0.05, 0.0))


def test_lens_model_matches_opencv() -> None:
    lens = Lens(K, DIST, (W, H))
    rng = np.random.default_rng(1)
    xn = rng.uniform(-0.6, 0.6, size=(200, 2))
    px, _ = cv2.projectPoints(np.column_stack([xn, np.ones(200)]), np.zeros(3), np.zeros(3),
                              K, DIST)  # fmt: skip
    raw = px.reshape(-1, 2)
    und = xn * 500.0 + K[:2, 2]
    np.testing.assert_allclose(lens.distort_px(und), raw, atol=1e-3)
    np.testing.assert_allclose(lens.undistort_px(raw), und, atol=1e-3)
    assert lens.distort_px(K[:2, 2][None]) == pytest.approx(K[:2, 2][None])


def _distort_normalised(xy: np.ndarray, dist: np.ndarray) -> np.ndarray:
    """The OpenCV radial-tangential model on (N, 2) normalised points, as an array."""
    k1, k2, p1, p2, k3 = (float(c) for c in dist)
    x, y = xy[:, 0], xy[:, 1]
    r2 = x * x + y * y
    radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
    yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
    return np.stack([xd, yd], axis=1)


def test_distort_px_by_columns_equals_the_array_form_bit_for_bit() -> None:
    # Lens.distort_px works on contiguous columns; the reference is the (N, 2) array
    # form (normalise, distort, back to pixels)
    lens = Lens(K, DIST, (W, H))
    rng = np.random.default_rng(4)
    for n in (0, 1, 7, 2100):
        pts = rng.uniform(-40.0, 680.0, size=(n, 2))
        for p in (pts, pts.astype(np.float32)):
            xn = (np.asarray(p, float) - K[:2, 2]) / np.array([K[0, 0], K[1, 1]])
            xd = _distort_normalised(xn, DIST)
            ref = (xd * np.array([K[0, 0], K[1, 1]]) + K[:2, 2]).astype(np.float32)
            out = lens.distort_px(p)
            assert out.dtype == np.float32 and out.shape == (n, 2)
            assert np.array_equal(out, ref)


def test_warp_map_interpolation_is_exact_to_a_few_hundredths_of_a_pixel() -> None:
    lens = Lens(K, DIST, (W, H))
    G = np.array([[math.cos(0.15), -math.sin(0.15), 40.0],
                  [math.sin(0.15), math.cos(0.15), -25.0], [0.0, 0.0, 1.0]])  # fmt: skip
    map_x, map_y = lens.warp_map(G)
    assert map_x.shape == (H, W)
    rng = np.random.default_rng(2)
    pts = np.column_stack([rng.integers(30, W - 30, 300), rng.integers(30, H - 30, 300)])
    exact = lens.distort_px(
        cv2.perspectiveTransform(
            lens.undistort_px(pts).astype(np.float64).reshape(-1, 1, 2), np.linalg.inv(G)
        ).reshape(-1, 2)
    )
    got = np.column_stack([map_x[pts[:, 1], pts[:, 0]], map_y[pts[:, 1], pts[:, 0]]])
    assert np.max(np.abs(got - exact)) < 0.05


def test_warp_anchor_through_the_lens() -> None:
    """A scene moved by G in undistorted pixels: warp_anchor predicts the raw current
    image; the plain homography warp of the raw image does not."""
    lens = Lens(K, DIST, (W, H))
    G = np.array([[math.cos(0.15), -math.sin(0.15), 40.0],
                  [math.sin(0.15), math.cos(0.15), -25.0], [0.0, 0.0, 1.0]])  # fmt: skip
    u, v = np.meshgrid(np.arange(W, dtype=np.float64), np.arange(H, dtype=np.float64))
    raw = np.stack([u.ravel(), v.ravel()], 1).reshape(-1, 1, 2)
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-10)
    und = cv2.undistortPoints(raw, K, DIST, None, None, K, crit).reshape(-1, 2)

    def texture(p: np.ndarray) -> np.ndarray:
        return 128 + 60 * np.sin(p[:, 0] / 2.0) * np.cos(p[:, 1] / 2.5)

    anchor = texture(und).reshape(H, W).astype(np.uint8)
    q = np.column_stack([und, np.ones(len(und))]) @ np.linalg.inv(G).T
    current = texture(q[:, :2] / q[:, 2:3]).reshape(H, W).astype(np.float64)
    warped = lens.warp_anchor(anchor, G).astype(np.float64)
    plain = cv2.warpPerspective(anchor, G, (W, H)).astype(np.float64)
    inner = (slice(80, H - 80), slice(100, W - 100))
    err = np.sqrt(np.mean((warped[inner] - current[inner]) ** 2))
    err_plain = np.sqrt(np.mean((plain[inner] - current[inner]) ** 2))
    assert err < 0.2 * err_plain


def test_warp_anchor_box_equals_the_whole_image_warp_cropped_bit_for_bit() -> None:
    # the front-end warps only the box its KLT reads: it must see the same
    # pixels as a crop of the whole-image warp, including boxes at the image borders
    lens = Lens(K, DIST, (W, H))
    G = np.array([[math.cos(0.15), -math.sin(0.15), 40.0],
                  [math.sin(0.15), math.cos(0.15), -25.0], [0.0, 0.0, 1.0]])  # fmt: skip
    rng = np.random.default_rng(5)
    anchor = rng.integers(0, 256, (H, W), dtype=np.uint8)
    whole = lens.warp_anchor(anchor, G)
    mx, my = lens.warp_map(G)
    boxes = [(0, 0, W, H), (0, 0, 37, 29), (W - 41, H - 23, W, H), (3, 4, 5, 6)]
    for _ in range(40):
        x0, y0 = int(rng.integers(0, W - 1)), int(rng.integers(0, H - 1))
        boxes.append((x0, y0, int(rng.integers(x0 + 1, W + 1)), int(rng.integers(y0 + 1, H + 1))))
    for x0, y0, x1, y1 in boxes:
        bx, by = lens.warp_map(G, (x0, y0, x1, y1))
        np.testing.assert_array_equal(bx, mx[y0:y1, x0:x1])
        np.testing.assert_array_equal(by, my[y0:y1, x0:x1])
        np.testing.assert_array_equal(
            lens.warp_anchor(anchor, G, (x0, y0, x1, y1)), whole[y0:y1, x0:x1]
        )


def test_tracking_on_the_windows_box_equals_tracking_on_the_whole_warp() -> None:
    # at KLT level 0 only the points' box plus the windows' reach is warped (the rest
    # of the crop 0): the tracks, flags and predictions equal those on the whole warp
    from vision.tracker import track_against_anchor

    lens = Lens(K, DIST, (W, H))
    G = np.array([[math.cos(0.02), -math.sin(0.02), 3.0],
                  [math.sin(0.02), math.cos(0.02), -2.0], [0.0, 0.0, 1.0]])  # fmt: skip
    rng = np.random.default_rng(7)
    anchor = cv2.GaussianBlur(rng.integers(0, 256, (H, W), dtype=np.uint8), (5, 5), 1.2)
    current = lens.warp_anchor(anchor, G)
    current = np.clip(current + rng.normal(0.0, 2.0, current.shape), 0, 255).astype(np.uint8)
    pts = rng.uniform([130, 130], [W - 130, H - 130], (150, 2)).astype(np.float32)
    pred = lens.predict_px(pts, G)
    p = VisionParams()
    box = track_against_anchor(
        anchor, current, pts, G, p, max_level=0, pred_px=pred,
        warp_box=lambda b: lens.warp_anchor(anchor, G, b),
    )  # fmt: skip
    whole = track_against_anchor(
        anchor, current, pts, G, p, max_level=0, pred_px=pred,
        warped_anchor=lens.warp_anchor(anchor, G),
    )  # fmt: skip
    assert box[1].sum() > 100  # most points tracked
    for got, want in zip(box, whole, strict=True):
        np.testing.assert_array_equal(got, want)
