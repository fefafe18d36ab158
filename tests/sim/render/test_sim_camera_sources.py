"""Realistic-lab sources of the renderer (distortion, tilt, relief, photometry, anti-aliasing).

Each test can fail: rendered dots are compared with independent projections
(cv2.projectPoints), the prefiltered image with today's 2x-supersampled one (PSNR),
rolling-shutter rows with global-shutter images at each row's time.
"""

from __future__ import annotations

import dataclasses
import math

import cv2
import numpy as np
import pytest
from test_sim_camera import blob_centroids, dot_texture

from graphnav.config.sim import CameraParams, ReliefPatch, WorldParams
from graphnav.sim.render.camera import (
    CeilingCamera,
    R_world_camera,
    camera_centre,
    variance_kernel,
)
from graphnav.sim.render.tilt import camera_tilt_rotation

CLEAN = CameraParams(pixel_noise_std=0.0, blur_sigma_px=0.0)
D_REAL = dict(
    distortion_k1=-0.33758562758914146, distortion_k2=0.11161239414304096,
    distortion_p1=-0.00021819272592442094, distortion_p2=-3.029195446330518e-05,
)  # fmt: skip
_DOTS: dict[str, np.ndarray] = {}


def dots() -> tuple[np.ndarray, np.ndarray]:
    if "tex" not in _DOTS:
        _DOTS["tex"], _DOTS["ab"] = dot_texture(size=2000, pitch=40, radius=4)
    return _DOTS["tex"], _DOTS["ab"]


def cv2_project(cam: CeilingCamera, pose, P: np.ndarray, roll=0.0, pitch=0.0) -> np.ndarray:
    """Independent projection: cv2.projectPoints with rvec/tvec from the documented frames."""
    p = cam.params
    R_tilt = camera_tilt_rotation(roll, pitch, p.mount_roll_rad, p.mount_pitch_rad)
    R_cw = R_world_camera(pose[2], R_tilt, p.mount_yaw_rad).T
    c = camera_centre(pose[0], pose[1], pose[2], (p.lever_arm_x_m, p.lever_arm_y_m))
    rvec, _ = cv2.Rodrigues(R_cw)
    uv, _ = cv2.projectPoints(P, rvec, -R_cw @ c, cam.K, cam.dist_coeffs)
    return uv.reshape(-1, 2)


def match_errors(found: np.ndarray, uv: np.ndarray) -> np.ndarray:
    d = np.linalg.norm(found[:, None, :] - uv[None, :, :], axis=2)
    return d.min(axis=1)


def dot_world_points(cam: CeilingCamera, ab: np.ndarray, z_m: float) -> np.ndarray:
    xy = cam.ceiling.texel_to_world(ab)
    return np.column_stack([xy, np.full(len(xy), z_m)])


def _dot_moments(img: np.ndarray) -> np.ndarray:
    """Median (var_x, var_y) [px^2] of the bright dots away from the border."""
    n, labels, stats, cent = cv2.connectedComponentsWithStats((img > 45).astype(np.uint8))
    out = []
    w = np.clip(img.astype(float) - 30.0, 0, None)
    for i in range(1, n):
        x0, y0, bw, bh, _ = stats[i]
        if x0 < 20 or y0 < 20 or x0 + bw > 620 or y0 + bh > 460:
            continue
        win = w[y0 - 3 : y0 + bh + 3, x0 - 3 : x0 + bw + 3]
        yy, xx = np.mgrid[y0 - 3 : y0 + bh + 3, x0 - 3 : x0 + bw + 3]
        m = win.sum()
        cx, cy = (win * xx).sum() / m, (win * yy).sum() / m
        out.append(((win * (xx - cx) ** 2).sum() / m, (win * (yy - cy) ** 2).sum() / m))
    return np.median(np.array(out), axis=0)


@pytest.mark.parametrize("antialias", ["prefilter", "supersample"])
def test_distorted_dots_land_where_cv2_project_points_puts_them(antialias) -> None:
    tex, ab = dots()
    params = dataclasses.replace(CLEAN, antialias=antialias, **D_REAL)
    cam = CeilingCamera(WorldParams(), params, texture=tex)
    pose = (0.31, -0.27, 0.7)
    img = cam.render(*pose)
    P = dot_world_points(cam, ab, cam.ceiling.d_star_m)
    uv = cv2_project(cam, pose, P)
    np.testing.assert_allclose(cam.project_world_points(*pose, P), uv, atol=1e-6)
    found = blob_centroids(img)
    assert len(found) > 150
    err = match_errors(found, uv)
    assert err.max() < 0.5, f"max error {err.max():.3f} px"
    # the pinhole projection is far off at the image border: distortion is rendered
    K_only = CeilingCamera(WorldParams(), CLEAN, texture=tex).project_world_points(*pose, P)
    assert np.percentile(match_errors(found, K_only), 90) > 5.0


def test_mount_yaw_and_lever_arm_in_image_and_projection() -> None:
    tex, ab = dots()
    params = dataclasses.replace(
        CLEAN, mount_yaw_rad=0.02, lever_arm_x_m=0.05, lever_arm_y_m=-0.03, **D_REAL
    )
    cam = CeilingCamera(WorldParams(), params, texture=tex)
    pose, roll, pitch = (-0.45, 0.12, -2.4), 0.003, -0.002
    img = cam.render(*pose, roll_rad=roll, pitch_rad=pitch)
    P = dot_world_points(cam, ab, cam.ceiling.d_star_m)
    uv = cv2_project(cam, pose, P, roll, pitch)
    proj = cam.project_world_points(*pose, P, roll_rad=roll, pitch_rad=pitch)
    np.testing.assert_allclose(proj, uv, atol=1e-6)
    err = match_errors(blob_centroids(img), uv)
    assert err.max() < 0.5 and np.median(err) < 0.1
    # the lever arm moves the image: 5.8 cm at d* = 2.22 m is 13 px
    no_mount = CeilingCamera(WorldParams(), dataclasses.replace(CLEAN, **D_REAL), texture=tex)
    shift = np.linalg.norm(no_mount.project_world_points(*pose, P) - proj, axis=1)
    assert np.nanmedian(shift) > 10.0


def test_pinhole_mount_homography_matches_projection() -> None:
    """Without distortion the plain (homography) path draws yaw / lever arm too."""
    tex, ab = dots()
    params = dataclasses.replace(CLEAN, mount_yaw_rad=-0.015, lever_arm_x_m=0.04)
    cam = CeilingCamera(WorldParams(), params, texture=tex)
    pose = (0.05, 0.4, math.pi)
    P = dot_world_points(cam, ab, cam.ceiling.d_star_m)
    err = match_errors(blob_centroids(cam.render(*pose)), cv2_project(cam, pose, P))
    assert err.max() < 0.5


def psnr(a: np.ndarray, b: np.ndarray) -> float:
    mse = float(np.mean((a.astype(float) - b.astype(float)) ** 2))
    return 10.0 * math.log10(255.0**2 / mse)


def test_prefilter_psnr_against_2x_supersampling() -> None:
    world = WorldParams(texture_size_m=8.0)
    ss = CeilingCamera(world, CameraParams(antialias="supersample", supersample=2))
    pf = CeilingCamera(world, CameraParams(antialias="prefilter"), texture=ss.ceiling.texture)
    values = []
    for i in range(6):
        a = 0.37 * i
        pose = (math.sin(a) * 1.3, math.cos(a) * 0.7, a * 1.7)
        kw = dict(roll_rad=0.003 * (i % 2), pitch_rad=-0.002)
        values.append(psnr(ss.render_clean(*pose, **kw), pf.render_clean(*pose, **kw)))
    assert min(values) >= 35.0, f"PSNR {np.round(values, 2)} dB"
    # the threshold is sensitive: the same image 0.5 px off (2.2 mm) falls below it
    shifted = pf.render_clean(0.3 + 0.0022, 0.2, 0.1)
    assert psnr(ss.render_clean(0.3, 0.2, 0.1), shifted) < 35.0


def test_optics_blur_folded_into_the_prefilter() -> None:
    """The plain path's render (optics blur folded into the texture's pre-filter) is at
    least as close to a 2x-supersampled render + GaussianBlur as the blur
    applied after the warp was, and agrees with that old order to > 40 dB inside the
    image (GaussianBlur's reflected border differs at the edge rows)."""
    world = WorldParams(texture_size_m=8.0)
    cp = CameraParams(pixel_noise_std=0.0)
    pf = CeilingCamera(world, cp)
    assert pf._fold_blur and cp.blur_sigma_px > 0
    ss = CeilingCamera(world, dataclasses.replace(cp, antialias="supersample", supersample=2),
                       texture=pf.ceiling.texture)  # fmt: skip
    inner = (slice(4, -4), slice(4, -4))
    folded, after, vs_old = [], [], []
    for i in range(6):
        a = 0.37 * i
        pose = (math.sin(a) * 1.3, math.cos(a) * 0.7, a * 1.7)
        kw = dict(roll_rad=0.003 * (i % 2), pitch_rad=-0.002)
        ref = ss.render(*pose, **kw)[inner]
        img = pf.render(*pose, **kw)
        old = cv2.GaussianBlur(pf.render_clean(*pose, **kw), (0, 0), cp.blur_sigma_px)
        folded.append(psnr(ref, img[inner]))
        after.append(psnr(ref, old[inner]))
        vs_old.append(psnr(old[inner], img[inner]))
    assert min(vs_old) > 40.0, f"PSNR {np.round(vs_old, 2)} dB"
    assert np.mean(folded) >= np.mean(after), (folded, after)
    # and the fold is the blur: without it the render is much sharper than the reference
    sharp = pf.render_clean(0.3, 0.2, 0.1)[inner]
    assert psnr(ss.render(0.3, 0.2, 0.1)[inner], sharp) < min(folded) - 3.0


def test_prefilter_map_path_matches_homography_path() -> None:
    """The remap path (coarse-grid maps) and the homography path draw the same image."""
    world = WorldParams(texture_size_m=8.0)
    plain = CeilingCamera(world, CameraParams(pixel_noise_std=0.0))
    # a relief patch far away forces the map path without touching the view
    far = (ReliefPatch(3.0, 3.0, 3.6, 3.6, 0.05, "vent"),)
    maps = CeilingCamera(dataclasses.replace(world, relief_patches=far),
                         CameraParams(pixel_noise_std=0.0, readout_time_s=1e-9),
                         texture=plain.ceiling.texture)  # fmt: skip
    pose = (0.2, -0.1, 0.4)
    assert psnr(plain.render_clean(*pose), maps.render_clean(*pose, t_s=1.0)) > 45.0


@pytest.mark.parametrize(
    ("extra", "pose"),
    [({}, (0.0, 0.0, 0.0)), (D_REAL, (0.0, 0.0, 0.0)), ({"mount_yaw_rad": 0.01}, (0.1, 0.05, 0.3))],
)
def test_point_on_relief_patch_projects_by_its_own_depth(extra, pose) -> None:
    tex, ab = dots()
    dz = 0.08
    patch = ReliefPatch(0.6, -0.5, 1.4, 0.5, dz, "texture")
    world = WorldParams(relief_patches=(patch,))
    cam = CeilingCamera(world, dataclasses.replace(CLEAN, **extra), texture=tex)
    img = cam.render(*pose)
    xy = cam.ceiling.texel_to_world(ab)
    on = (xy[:, 0] > 0.63) & (xy[:, 0] < 1.37) & (xy[:, 1] > -0.47) & (xy[:, 1] < 0.47)
    d = cam.ceiling.d_star_m
    P_patch = np.column_stack([xy[on], np.full(on.sum(), d + dz)])
    uv_patch = cv2_project(cam, pose, P_patch)
    uv_plane = cv2_project(cam, pose, np.column_stack([xy[on], np.full(on.sum(), d)]))
    found = blob_centroids(img)
    inside = (uv_patch[:, 0] > 10) & (uv_patch[:, 0] < 630) & (uv_patch[:, 1] > 10)
    inside &= uv_patch[:, 1] < 470
    assert inside.sum() > 10
    err = match_errors(uv_patch[inside], found)  # each patch dot -> nearest blob
    assert err.max() < 0.5, f"max error {err.max():.3f} px"
    # at its own depth the dot moved by f X dz / d^2 ~ 5-9 px from the single-plane place
    moved = np.linalg.norm(uv_patch[inside] - uv_plane[inside], axis=1)
    assert moved.min() > 3.0
    # off the patch (beyond the 4-7 cm its recess hides at these angles), dots stay on
    # the base plane
    far = (xy[:, 0] < 0.5) | (xy[:, 0] > 1.5) | (xy[:, 1] < -0.6) | (xy[:, 1] > 0.6)
    P_off = np.column_stack([xy[far], np.full(far.sum(), d)])
    uv_off = cv2_project(cam, pose, P_off)
    ok = (uv_off[:, 0] > 10) & (uv_off[:, 0] < 630) & (uv_off[:, 1] > 10)
    ok &= uv_off[:, 1] < 470
    assert match_errors(uv_off[ok], found).max() < 0.5


def test_relief_composites_near_over_far_and_lights_saturate() -> None:
    tex = np.full((2000, 2000), 100, np.uint8)
    light = ReliefPatch(-0.6, -0.3, 0.6, 0.3, 0.07, "light")
    fixture = ReliefPatch(-0.1, -0.1, 0.1, 0.1, -0.04, "fixture")  # hangs in front of it
    params = dataclasses.replace(CLEAN, ae_target_grey=60.0, ae_step_db=6.0, ae_gain_max=4.0)
    cam = CeilingCamera(WorldParams(relief_patches=(fixture, light)), params, texture=tex)
    assert [round(s.depth_m - 2.22, 3) for s in cam.surfaces] == [0.07, -0.04]
    for _ in range(4):  # the auto-exposure steps the gain down below 1
        img = cam.render(0.0, 0.0, 0.0)
    assert cam.last_gain < 0.99
    P = np.array([[0.4, 0.15, 2.29], [0.0, 0.0, 2.18], [0.0, 0.8, 2.22]])
    (u1, v1), (u2, v2), (u3, v3) = np.rint(cam.project_world_points(0.0, 0.0, 0.0, P)).astype(int)
    assert img[v1, u1] == 255  # diffuser: saturated despite gain < 1
    assert img[v2, u2] == round(215 * cam.last_gain)  # the nearer fixture covers the panel
    assert img[v3, u3] == round(100 * cam.last_gain)  # base ceiling


def test_random_relief_is_reproducible_and_sourced_ranges() -> None:
    world = WorldParams(texture_size_m=8.0, relief_random_count=200)
    a = CeilingCamera(world, CLEAN).surfaces
    b = CeilingCamera(world, CLEAN).surfaces
    assert [(s.x_min_m, s.depth_m) for s in a] == [(s.x_min_m, s.depth_m) for s in b]
    dz = np.array([s.depth_m - world.d_star_m for s in a])
    assert np.all((np.abs(dz) >= 0.006 - 1e-12) & (np.abs(dz) <= 0.10 + 1e-12))
    assert (dz > 0.0).any() and (dz < 0.0).any() and any(s.saturates for s in a)
    other = CeilingCamera(dataclasses.replace(world, texture_seed=8), CLEAN).surfaces
    assert [s.x_min_m for s in other] != [s.x_min_m for s in a]


def linear_motion(v_mps: float, omega_radps: float = 0.0):
    def pose_at(t):
        t = np.asarray(t, dtype=float)
        return v_mps * t, 0.02 * t, omega_radps * t

    return pose_at


@pytest.mark.parametrize("distorted", [False, True])
def test_rolling_shutter_row_shows_the_pose_of_its_time(distorted) -> None:
    world = WorldParams(texture_size_m=8.0)
    extra = D_REAL if distorted else {}
    gs = CeilingCamera(world, dataclasses.replace(CLEAN, **extra))
    readout = 0.03
    rs = CeilingCamera(world, dataclasses.replace(CLEAN, readout_time_s=readout, **extra),
                       texture=gs.ceiling.texture)  # fmt: skip
    pose_at = linear_motion(1.0, 0.5)  # fast: 3 cm and 0.86 deg over the readout
    t_s = 1.0
    x, y, th = (float(v[0]) for v in pose_at(np.array([t_s])))
    img = rs.render_clean(x, y, th, t_s=t_s, pose_at=pose_at)
    H = 480
    t0 = t_s - readout * (H - 1) / H
    for r in (8, 120, 240, 360, 472):
        t_r = t0 + r * readout / H
        ref = gs.render_clean(*(float(v[0]) for v in pose_at(np.array([t_r]))))
        diff = np.abs(img[r].astype(float) - ref[r]).mean()
        wrong = gs.render_clean(x, y, th)  # the pose at the tick time
        diff_wrong = np.abs(img[r].astype(float) - wrong[r]).mean()
        assert diff < 1.5, f"row {r}: mean |diff| {diff:.2f}"
        if r < 400:
            assert diff_wrong > 5.0 * diff + 3.0


def test_motion_blur_spreads_a_dot_along_the_motion() -> None:
    tex, ab = dots()
    v = 2.0  # m/s: 2 cm over 10 ms, 4.5 px at d* = 2.22 m
    e = 0.01
    sharp = CeilingCamera(WorldParams(), CLEAN, texture=tex)
    blur = CeilingCamera(WorldParams(), dataclasses.replace(CLEAN, exposure_time_s=e),
                         texture=tex)  # fmt: skip

    def pose_at(t):
        t = np.asarray(t, dtype=float)
        return v * t, 0.0 * t, 0.0 * t

    t_s = 0.5
    img_b = blur.render_clean(v * t_s, 0.0, 0.0, t_s=t_s, pose_at=pose_at)
    img_s = sharp.render_clean(v * (t_s - e / 2), 0.0, 0.0)  # mid-exposure pose

    var_s, var_b = _dot_moments(img_s), _dot_moments(img_b)
    L_px = v * e * 500.0 / 2.22
    # camera y = robot x (R_robot_camera): robot-x motion moves the image along v.
    grow = var_b - var_s
    assert abs(grow[1] - L_px**2 / 12.0) < 0.15 * L_px**2 / 12.0, (grow, L_px**2 / 12)
    assert abs(grow[0]) < 0.1


@pytest.mark.parametrize("v_mps, fold_max", [(0.25, 0.75), (2.0, 10.0)])
def test_motion_blur_fold_spreads_a_dot_by_the_motion_variance(v_mps, fold_max) -> None:
    # "fold": one render at mid-exposure, then a kernel of variance L^2 / 12 along the
    # motion (three taps at 0.56 px, a sampled Gaussian at 4.5 px): the dot's variance
    # grows by that of a uniform blur of length L, on the map path (rolling shutter)
    tex, ab = dots()
    e, readout = 0.01, 0.03
    rs = dataclasses.replace(CLEAN, readout_time_s=readout)
    sharp = CeilingCamera(WorldParams(), rs, texture=tex)
    fc = dataclasses.replace(rs, exposure_time_s=e, motion_blur="fold", fold_max_blur_px=fold_max)
    fold = CeilingCamera(WorldParams(), fc, texture=tex)

    def pose_at(t):
        t = np.asarray(t, dtype=float)
        return v_mps * t, 0.0 * t, 0.0 * t

    def mid(t):
        return pose_at(np.asarray(t, dtype=float) - e / 2)

    t_s = 0.5
    img_b = fold.render_clean(v_mps * t_s, 0.0, 0.0, t_s=t_s, pose_at=pose_at)
    img_s = sharp.render_clean(v_mps * (t_s - e / 2), 0.0, 0.0, t_s=t_s, pose_at=mid)
    L_px = v_mps * e * 500.0 / 2.22
    grow = _dot_moments(img_b) - _dot_moments(img_s)
    assert abs(grow[1] - L_px**2 / 12.0) < 0.15 * L_px**2 / 12.0 + 0.004, (grow, L_px**2 / 12)
    assert abs(grow[0]) < 0.1 * L_px**2 / 12.0 + 0.004


def test_motion_blur_fold_renders_exact_beyond_its_largest_motion() -> None:
    # 2 m/s: 4.5 px of motion, above fold_max_blur_px: the "exact" sub-exposures, bit for bit
    tex, _ = dots()
    cam = dataclasses.replace(CLEAN, exposure_time_s=0.01, readout_time_s=0.03)
    fold = CeilingCamera(WorldParams(), dataclasses.replace(cam, motion_blur="fold"), texture=tex)
    exact = CeilingCamera(WorldParams(), dataclasses.replace(cam, motion_blur="exact"),
                          texture=tex)  # fmt: skip

    def pose_at(t):
        t = np.asarray(t, dtype=float)
        return 2.0 * t, 0.0 * t, 0.1 * t

    kw = {"t_s": 0.5, "pose_at": pose_at}
    np.testing.assert_array_equal(
        fold.render(1.0, 0.0, 0.05, **kw), exact.render(1.0, 0.0, 0.05, **kw)
    )


def _psnr_on_arc(
    ref: CeilingCamera, cams: list[CeilingCamera], rate_radps: float
) -> list[list[float]]:
    """PSNR of each of ``cams`` against ``ref`` at 4 instants of a 1 m-radius arc turning at
    ``rate_radps`` (the arc is the renderers' pose history)."""

    def arc(t):
        a = rate_radps * np.asarray(t, dtype=float)
        return np.sin(a), 1.0 - np.cos(a), a

    out: list[list[float]] = [[] for _ in cams]
    for i in range(4):
        t_s = 1.0 + 0.37 * i
        x, y, th = (float(q[0]) for q in arc(np.array([t_s])))
        want = ref.render(x, y, th, t_s=t_s, pose_at=arc)
        for values, cam in zip(out, cams, strict=True):
            values.append(psnr(want, cam.render(x, y, th, t_s=t_s, pose_at=arc)))
    return out


def test_motion_blur_fold_psnr_against_exact() -> None:
    # lab_realistic lens, readout and exposure at 0.25 m/s on a 1 m arc (~0.6 px of
    # motion): "fold" within 45 dB of the exact sub-exposures after the optics blur
    # (52-58 dB on the lab's texture, experiments/motion_blur_psnr.py), and closer to
    # them than the sharp mid-exposure image ("mid") frame by frame
    world = WorldParams(texture_size_m=8.0)
    real = dict(D_REAL, readout_time_s=0.03, exposure_time_s=0.01, pixel_noise_std=0.0)
    exact = CeilingCamera(world, CameraParams(**real, motion_blur="exact"))
    tex = exact.ceiling.texture
    fold = CeilingCamera(world, CameraParams(**real, motion_blur="fold"), texture=tex)
    mid = CeilingCamera(world, CameraParams(**real, motion_blur="mid"), texture=tex)
    values, wrong = _psnr_on_arc(exact, [fold, mid], 0.25)
    assert min(values) >= 45.0, f"PSNR {np.round(values, 2)} dB"
    assert np.all(np.array(wrong) < np.array(values)), (wrong, values)


@pytest.mark.parametrize("var_px2", [0.0, 0.03, 0.2, 0.5, 0.8, 2.5])
def test_variance_kernel_has_unit_sum_and_the_asked_variance(var_px2) -> None:
    k = variance_kernel(var_px2)
    x = np.arange(len(k)) - (len(k) - 1) / 2.0
    assert abs(k.sum() - 1.0) < 1e-12 and np.all(k >= 0.0)
    assert abs((k * x**2).sum() - var_px2) < 0.002 * max(var_px2, 1.0)


def test_static_camera_exposure_changes_nothing() -> None:
    world = WorldParams(texture_size_m=8.0)
    a = CeilingCamera(world, CLEAN)
    b = CeilingCamera(world, dataclasses.replace(CLEAN, exposure_time_s=0.01),
                      texture=a.ceiling.texture)  # fmt: skip

    def still(t):
        t = np.asarray(t, dtype=float)
        return 0.3 + 0 * t, -0.2 + 0 * t, 0.5 + 0 * t

    np.testing.assert_array_equal(
        a.render_clean(0.3, -0.2, 0.5), b.render_clean(0.3, -0.2, 0.5, t_s=2.0, pose_at=still)
    )


def test_two_sub_exposure_mean_equals_the_uint16_mean_for_every_grey_pair() -> None:
    # the renderer averages two sub-exposures with addWeighted (graphnav.sim.render.camera):
    # it must equal round((a + b) / 2) as the uint16 accumulation rounds it, bit for bit
    a, b = np.meshgrid(np.arange(256, dtype=np.uint8), np.arange(256, dtype=np.uint8))
    a, b = np.ascontiguousarray(a), np.ascontiguousarray(b)
    acc = a.astype(np.uint16)
    cv2.add(acc, b, dst=acc, dtype=cv2.CV_16U)
    np.testing.assert_array_equal(
        cv2.addWeighted(a, 0.5, b, 0.5, 0.0), cv2.convertScaleAbs(acc, alpha=0.5)
    )


@pytest.mark.parametrize("motion_blur", ["exact", "warp"])
def test_motion_blur_on_the_map_path_spreads_a_dot_along_the_motion(motion_blur) -> None:
    # rolling shutter on: the map path, where "warp" makes the later sub-exposures by
    # warping the first (graphnav.sim.render.camera); the sharp reference has the same readout
    tex, ab = dots()
    v, e, readout = 2.0, 0.01, 0.03  # 4.5 px over the exposure: 5 sub-exposures
    rs = dataclasses.replace(CLEAN, readout_time_s=readout)
    sharp = CeilingCamera(WorldParams(), rs, texture=tex)
    blur = CeilingCamera(WorldParams(), dataclasses.replace(rs, exposure_time_s=e,
                         motion_blur=motion_blur), texture=tex)  # fmt: skip

    def pose_at(t):
        t = np.asarray(t, dtype=float)
        return v * t, 0.0 * t, 0.0 * t

    def mid(t):  # the same drive, half an exposure later: the mid-exposure images
        return pose_at(np.asarray(t, dtype=float) - e / 2)

    t_s = 0.5
    img_b = blur.render_clean(v * t_s, 0.0, 0.0, t_s=t_s, pose_at=pose_at)
    img_s = sharp.render_clean(v * (t_s - e / 2), 0.0, 0.0, t_s=t_s, pose_at=mid)

    L_px = v * e * 500.0 / 2.22
    grow = _dot_moments(img_b) - _dot_moments(img_s)
    assert abs(grow[1] - L_px**2 / 12.0) < 0.15 * L_px**2 / 12.0, (grow, L_px**2 / 12)
    assert abs(grow[0]) < 0.1


def test_motion_blur_warp_psnr_against_exact() -> None:
    # lab_realistic lens, readout and exposure at the lab's speed (0.15 m/s on a 1 m arc):
    # the warp approximation stays >= 40 dB (2.6 grey levels rms, under twice the lab's
    # 1.5-grey pixel noise) from the exact sub-exposures after the 0.6 px optics blur
    # (measured 44.0-45.2 dB on this texture, 49.3 dB min on the lab's with
    # experiments/motion_blur_psnr.py) ...
    world = WorldParams(texture_size_m=8.0)
    real = dict(D_REAL, readout_time_s=0.03, exposure_time_s=0.01, pixel_noise_std=0.0)
    exact = CeilingCamera(world, CameraParams(**real, motion_blur="exact"))
    sharp = CeilingCamera(world, CameraParams(**dict(real, exposure_time_s=0.0)),
                          texture=exact.ceiling.texture)  # fmt: skip
    warp = CeilingCamera(world, CameraParams(**real, motion_blur="warp"),
                         texture=exact.ceiling.texture)  # fmt: skip
    # ... and the test can fail: the image without motion blur is further away
    values, wrong = _psnr_on_arc(exact, [warp, sharp], 0.15)
    assert min(values) >= 40.0, f"PSNR {np.round(values, 2)} dB"
    assert max(wrong) < min(values) - 5.0, (wrong, values)
