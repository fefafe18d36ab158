"""graphnav import: the messages' covariances, the orientation stream through the IMU's
mount, GPS fixes in local ENU, and the checks of bad input (one line each, counted)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from bag_helpers import diag_cov, imu_msg, navsatfix_msg, odom_msg, write_bag
from scipy.spatial.transform import Rotation

from graphnav.cli import main
from graphnav.core.errors import UserError
from graphnav.io.export import RosMessages
from graphnav.io.import_overlay import IMPORT_OVERLAY, read_overlay
from graphnav.io.importer import import_log
from graphnav.io.topic_map import load_map
from graphnav.logs.runlog import read_meta, read_npz

T0 = 1_700_000_000 * 10**9
# test1.bag's IMU mount (tests/data/bags/robot_localization_test1.map.toml)
MOUNT = (math.pi / 2, 0.0, -math.pi / 2)
R_BASE_IMU = Rotation.from_euler("ZYX", [MOUNT[2], MOUNT[1], MOUNT[0]])
COV_AV_IMU = diag_cov(1e-4, 4e-4, 9e-4)  # angular velocity, in imu_link
COV_O = diag_cov(1e-3, 2e-3, 3e-3)  # orientation: roll, pitch, yaw
TWIST_COV = diag_cov(0.01, 1, 1, 1, 1, 0.04)  # vx ... wz


def _rpy_truth(t: float) -> tuple[float, float, float]:
    """The robot's roll, pitch, yaw at t (a slow turn on a tilted plane)."""
    return 0.05 * math.sin(t), 0.03, math.remainder(0.3 + 0.2 * t, 2 * math.pi)


def _drive(m: RosMessages, n: int = 201, *, imu_edit=None, odom_edit=None, fixes=()):
    """Imu (100 Hz, imu_link mounted as test1's), Odometry (50 Hz) and the given
    NavSatFix records; ``imu_edit(k, kwargs)`` / ``odom_edit`` change one message."""
    recs = []
    for k in range(n):
        t = k / 100
        r, p, y = _rpy_truth(t)
        R_world_imu = Rotation.from_euler("ZYX", [y, p, r]) * R_BASE_IMU
        kw = {"q": R_world_imu.as_quat(), "av": R_BASE_IMU.inv().apply([0.01, -0.02, 0.2]),
              "cov_o": COV_O.copy(), "cov_av": COV_AV_IMU.copy()}  # fmt: skip
        if imu_edit:
            imu_edit(k, kw)
        recs.append((T0 + k * 10**7, "/imu/data", "sensor_msgs/msg/Imu",
                     imu_msg(m, T0 + k * 10**7, **kw)))  # fmt: skip
    for k in range(1, n // 2 + 1):
        cov = TWIST_COV.copy()
        if odom_edit:
            odom_edit(k, cov)
        recs.append((T0 + k * 2 * 10**7, "/odom", "nav_msgs/msg/Odometry",
                     odom_msg(m, T0 + k * 2 * 10**7, 0.5, 0.2, cov)))  # fmt: skip
    recs += list(fixes)
    recs.sort(key=lambda r: r[0])
    return recs


MAP = """\
[topics]
gyro = "/imu/data"
orientation = "/imu/data"
encoder = "/odom"
[imu]
mount_rpy_rad = [1.5707963267948966, 0.0, -1.5707963267948966]
"""


def _import(tmp_path, recs, m, capsys, map_text: str = MAP) -> tuple[object, list[str]]:
    bag = write_bag(tmp_path / "drive", "ros2", recs, m)
    mp = tmp_path / "map.toml"
    mp.write_text(map_text)
    out = tmp_path / "out"
    assert main(["import", str(bag), "--out", str(out), "--map", str(mp)]) == 0
    err = capsys.readouterr().err.splitlines()
    return out, err


def test_covariances_mount_and_overlay(tmp_path, capsys) -> None:
    m = RosMessages("ros2")
    out, notes = _import(tmp_path, _drive(m), m, capsys)
    assert notes == []  # every covariance given, every quaternion unit
    gyro, enc, ori = (read_npz(out / f"{s}.npz") for s in ("gyro", "encoder", "orientation"))
    # The yaw rate and its variance in base_link: R C R^T's z element (scipy's rotation).
    R = R_BASE_IMU.as_matrix()
    var_z = (R @ COV_AV_IMU.reshape(3, 3) @ R.T)[2, 2]
    np.testing.assert_allclose(gyro["omega_radps"], 0.2, atol=1e-12)
    np.testing.assert_allclose(gyro["omega_var_rad2ps2"], var_z, rtol=1e-12)
    assert var_z == pytest.approx(4e-4)  # imu_link y is base_link z
    np.testing.assert_allclose(enc["v_var_m2ps2"], 0.01)
    np.testing.assert_allclose(enc["omega_var_rad2ps2"], 0.04)
    truth = np.array([_rpy_truth(t) for t in ori["t_s"]])
    np.testing.assert_allclose(ori["roll_rad"], truth[:, 0], atol=1e-9)
    np.testing.assert_allclose(ori["pitch_rad"], truth[:, 1], atol=1e-9)
    np.testing.assert_allclose(ori["yaw_rad"], truth[:, 2], atol=1e-9)
    np.testing.assert_allclose(ori["yaw_var_rad2"], 3e-3)
    overlay = dict(read_overlay(out / IMPORT_OVERLAY))
    assert overlay["estimator.noise.noise_from"] == "message"
    # The sensor model's keys: (16) with delta 0 and the message's std as its floor; the
    # gyro's per-sample std as a density at the measured rate; no orientation figure
    # (its per-message variance applies).
    assert overlay["estimator.noise.encoder.delta_v"] == 0.0
    assert overlay["estimator.noise.encoder.v_std_floor_mps"] == pytest.approx(0.1)
    assert overlay["estimator.noise.encoder.delta_omega"] == 0.0
    assert overlay["estimator.noise.encoder.omega_std_floor_radps"] == pytest.approx(0.2)
    gyro_std = overlay["estimator.noise.gyro.noise_density_radps_sqrthz"] * math.sqrt(
        overlay["estimator.noise.gyro.rate_hz"]
    )
    assert gyro_std == pytest.approx(0.02)
    assert not any(k.startswith("estimator.noise.orientation") for k in overlay)
    assert overlay["sensors.gyro.rate_hz"] == 100.0 and overlay["sensors.encoder.rate_hz"] == 50.0
    meta = read_meta(out)
    assert meta["streams"] == {"encoder": 100, "gyro": 201, "orientation": 201}
    assert meta["extra"]["import"]["map"]["imu"]["mount_rpy_rad"] == pytest.approx(list(MOUNT))


def test_without_a_mount_the_imu_frame_is_base_link(tmp_path, capsys) -> None:
    """The same bag without [imu]: the yaw rate is imu_link's z (not the robot's)."""
    m = RosMessages("ros2")
    out, _ = _import(tmp_path, _drive(m), m, capsys, MAP.split("[imu]")[0])
    w_imu_z = R_BASE_IMU.inv().apply([0.01, -0.02, 0.2])[2]
    np.testing.assert_allclose(read_npz(out / "gyro.npz")["omega_radps"], w_imu_z, atol=1e-12)
    assert abs(w_imu_z - 0.2) > 0.1  # the mount matters: the check can fail


def _one(notes: list[str], *needles: str) -> str:
    hits = [n for n in notes if all(s in n for s in needles)]
    assert len(hits) == 1, (needles, notes)
    return hits[0]


def test_minus_one_marker_drops_the_field_and_says_so(tmp_path, capsys) -> None:
    def edit(k, kw):
        if k in (10, 11, 12):
            kw["cov_av"][0] = -1.0
        kw["cov_o"][0] = -1.0  # no orientation in any message

    m = RosMessages("ros2")
    out, notes = _import(tmp_path, _drive(m, imu_edit=edit), m, capsys)
    line = _one(notes, "(gyro)", "covariance[0] = -1")
    assert "3 of 201 messages" in line and "message 10" in line and "not imported" in line
    line = _one(notes, "(orientation)", "covariance[0] = -1")
    assert "every message" in line
    assert read_meta(out)["streams"] == {"encoder": 100, "gyro": 198}
    assert "estimator.noise.orientation.yaw_std_rad" not in dict(read_overlay(out / IMPORT_OVERLAY))


def test_zero_nan_and_negative_covariances_give_the_configs_figure(tmp_path, capsys) -> None:
    def imu_edit(k, kw):
        if k < 5:
            kw["cov_av"][:] = 0.0  # unknown
        elif k < 7:
            kw["cov_av"][4] = math.nan  # bad (NaN on the diagonal)
        elif k == 7:
            kw["cov_av"][8] = -0.5  # bad (negative, not the -1 marker at [0])

    def odom_edit(k, cov):
        if k == 3:
            cov[35] = -1.0  # negative elsewhere than [0]: bad, not the marker

    m = RosMessages("ros2")
    out, notes = _import(tmp_path, _drive(m, imu_edit=imu_edit, odom_edit=odom_edit), m, capsys)
    assert "5 of 201" in _one(notes, "(gyro)", "all zeros", "config's figure")
    assert "3 of 201" in _one(notes, "(gyro)", "NaN, negative", "config's figure")
    assert "1 of 100" in _one(notes, "(encoder)", "NaN, negative", "config's figure")
    gyro = read_npz(out / "gyro.npz")
    assert gyro["t_s"].size == 201  # every sample kept
    assert np.isnan(gyro["omega_var_rad2ps2"][:8]).all()
    assert np.isfinite(gyro["omega_var_rad2ps2"][8:]).all()
    enc = read_npz(out / "encoder.npz")
    assert np.isnan(enc["omega_var_rad2ps2"][2]) and np.isnan(enc["v_var_m2ps2"][2])
    assert np.isfinite(enc["v_var_m2ps2"]).sum() == 99
    assert read_meta(out)["extra"]["import"]["checks"]["messages"]["gyro"] == 201


def test_quaternion_off_unit_is_refused_within_tolerance_normalised(tmp_path, capsys) -> None:
    def edit(k, kw):
        if k in (3, 4):
            kw["q"] = 1.01 * np.asarray(kw["q"])  # |q| = 1.01: refused
        elif k == 5:
            kw["q"] = 1.0005 * np.asarray(kw["q"])  # within 1e-3: normalised
        elif k == 6:
            kw["q"] = np.zeros(4)  # a driver's "no orientation" without the -1 marker

    m = RosMessages("ros2")
    out, notes = _import(tmp_path, _drive(m, imu_edit=edit), m, capsys)
    line = _one(notes, "(orientation)", "quaternion not unit")
    assert "3 of 201 messages" in line and "message 3" in line and "not imported" in line
    ori = read_npz(out / "orientation.npz")
    assert ori["t_s"].size == 198 and read_npz(out / "gyro.npz")["t_s"].size == 201
    k5 = int(np.argmin(np.abs(ori["t_s"] - 0.05)))
    assert ori["yaw_rad"][k5] == pytest.approx(_rpy_truth(0.05)[2], abs=1e-12)


# WGS-84 radii of curvature: a small offset (dn, de) [m] from (lat0, lon0) is
# dlat = dn / M, dlon = de / (N cos lat0) to second order in the offset.
_A, _E2 = 6378137.0, 6.69437999014e-3


def _latlon(lat0: float, lon0: float, de: float, dn: float) -> tuple[float, float]:
    s = math.sin(math.radians(lat0))
    M = _A * (1 - _E2) / (1 - _E2 * s * s) ** 1.5
    N = _A / math.sqrt(1 - _E2 * s * s)
    return lat0 + math.degrees(dn / M), lon0 + math.degrees(de / (N * math.cos(math.radians(lat0))))


def test_gps_fixes_in_local_enu_with_status_and_covariance(tmp_path, capsys) -> None:
    m = RosMessages("ros2")
    lat0, lon0 = 42.375812, -71.147394
    track = [(0.4 * k, 0.25 * k) for k in range(12)]  # (east, north) [m]
    fixes = []
    for k, (de, dn) in enumerate(track):
        lat, lon = _latlon(lat0, lon0, de, dn)
        kw = {}
        if k == 0:
            kw = {"status": -1, "cov_type": 0}  # no fix: before the first valid one
        elif k == 5:
            kw = {"status": -1}
        elif k == 7:
            kw = {"cov_type": 0, "cov": np.zeros(9)}
        t = T0 + k * 10**8
        fixes.append((t, "/fix", "sensor_msgs/msg/NavSatFix",
                      navsatfix_msg(m, t, lat, lon, status=kw.get("status", 1),
                                    cov=kw.get("cov", diag_cov(1.0, 2.0, 4.0)),
                                    cov_type=kw.get("cov_type", 2))))  # fmt: skip
    gps_map = MAP.replace('encoder = "/odom"', 'encoder = "/odom"\ngps = "/fix"')
    out, notes = _import(tmp_path, _drive(m, fixes=fixes), m, capsys, gps_map)
    assert "2 of 12 messages" in _one(notes, "(gps)", "status -1", "not used as truth")
    assert "1 of 12" in _one(notes, "(gps)", "position_covariance_type 0")
    gps = read_npz(out / "gps.npz")
    kept = [i for i in range(12) if i not in (0, 5)]
    origin_e, origin_n = track[1]  # the first valid fix
    np.testing.assert_allclose(gps["x_m"], [track[i][0] - origin_e for i in kept], atol=1e-4)
    np.testing.assert_allclose(gps["y_m"], [track[i][1] - origin_n for i in kept], atol=1e-4)
    assert gps["status"].dtype == np.int64 and set(gps["status"]) == {1}
    var_x = gps["var_x_m2"]
    assert np.isnan(var_x[kept.index(7)]) and np.nansum(var_x) == 9.0
    np.testing.assert_allclose(np.delete(gps["var_y_m2"], kept.index(7)), 2.0)
    rec = read_meta(out)["extra"]["import"]
    assert rec["checks"]["gps_status"] == {"-1": 2, "1": 10}
    assert rec["gps_origin"]["lat_deg"] == pytest.approx(_latlon(lat0, lon0, *track[1])[0])


def test_map_mount_errors(tmp_path) -> None:
    mp = tmp_path / "m.toml"
    for text, match in (
        ("[imu]\nmount_rpy_rad = [0.0, 1.0]\n", r"imu.mount_rpy_rad: expected \[roll, pitch"),
        ("[imu]\nmount = [0.0, 0.0, 1.0]\n", "imu.mount: unknown key"),
        ('[options]\ngyro_axis = "-y"\n[imu]\nmount_rpy_rad = [0, 0, 1]\n', "not both"),
    ):
        mp.write_text(text)
        with pytest.raises(UserError, match=match):
            load_map(mp)
    mp.write_text("[imu]\nmount_rpy_rad = [1, 0, -1.5]\n")
    assert load_map(mp).imu_mount_rpy_rad == (1.0, 0.0, -1.5)


def test_python_api_returns_counts(tmp_path) -> None:
    m = RosMessages("ros1")
    bag = write_bag(tmp_path / "d.bag", "ros1", _drive(m, 21), m)
    rec = import_log(bag, tmp_path / "out")  # no map: the Imu is the gyro only
    assert rec["counts"] == {"encoder": 10, "gyro": 21}
    assert rec["overlay"] == IMPORT_OVERLAY and (tmp_path / "out" / IMPORT_OVERLAY).is_file()


def test_replay_loads_the_overlay_and_says_where_figures_came_from(tmp_path, capsys) -> None:
    """CLI: import, then replay; the import overlay's noise keys are applied (no line)
    or, in a graphnav whose config lacks them, named, with the default.toml line."""
    from graphnav.runtime.overlays import is_config_key

    m = RosMessages("ros2")
    out, _ = _import(tmp_path, _drive(m), m, capsys)
    user = tmp_path / "user.toml"
    user.write_text("[sensors.encoder]\nrate_hz = 51.0\n")
    rp = tmp_path / "rp"
    argv = ["replay", str(out), "--backend", "deadreckoning", "--out", str(rp), "--quiet"]
    assert main([*argv, "--overlay", str(user)]) == 0
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("replay: ")]
    metrics = json.loads((rp / "metrics.json").read_text())
    layers = metrics["config_layers"]["applied"]
    assert layers[str(user)] == ["sensors.encoder.rate_hz"]
    keys = [k for k, _ in read_overlay(out / IMPORT_OVERLAY) if k.startswith("estimator.noise")]
    assert len(keys) == 7  # noise_from, (16)'s four encoder keys, the gyro's density and rate
    assert all(map(is_config_key, keys))
    assert err == [] and set(metrics["noise_figures_from"].values()) == {"messages"}


def test_orientation_from_a_motion_capture_pose(tmp_path, capsys) -> None:
    """PoseStamped as the orientation source (yaw as recorded, no mount, no covariance:
    one line, the config's figure)."""
    from bag_helpers import circle_drive

    bag = circle_drive("ros1", tmp_path / "c.bag", duration_s=1.0)
    mp = tmp_path / "m.toml"
    mp.write_text('[topics]\norientation = "/mocap/robot/pose"\n')
    out = tmp_path / "out"
    assert main(["import", str(bag), "--out", str(out), "--map", str(mp)]) == 0
    notes = capsys.readouterr().err.splitlines()
    assert "every message" in _one(notes, "(orientation)", "PoseStamped (no covariance)")
    ori = read_npz(out / "orientation.npz")
    # circle_drive: mocap yaw = 0.7 + 0.1 t (its mocap_offset and omega)
    np.testing.assert_allclose(ori["yaw_rad"], 0.7 + 0.1 * ori["t_s"], atol=1e-9)
    assert read_meta(out)["extra"]["import"]["counts"]["orientation"] == 101  # 1 s at 100 Hz
    assert "yaw_var_rad2" not in ori  # NaN throughout: not written (schema 3)
