"""robot_localization's test bags imported with their map files (tests/data/bags/*.map.toml):
the stream counts, the covariances, the orientation through test1's IMU mount, GPS."""

from __future__ import annotations

import math

import numpy as np
import pytest
from bag_helpers import REAL_BAG, REPO

from graphnav.io.import_overlay import IMPORT_OVERLAY, read_overlay
from graphnav.io.importer import import_log
from graphnav.logs.runlog import read_meta, read_npz

BAGS = REPO / "tests" / "data" / "bags"
BAG1 = BAGS / "robot_localization_test1.bag"


def _yaw_rate_slope(run) -> float:
    """Least-squares slope of the gyro's yaw rate on the derivative of the orientation's
    yaw (1 when both are the robot's z, whatever the IMU's mount)."""
    gyro, ori = read_npz(run / "gyro.npz"), read_npz(run / "orientation.npz")
    dyaw = np.gradient(np.unwrap(ori["yaw_rad"]), ori["t_s"])
    w = np.interp(ori["t_s"], gyro["t_s"], gyro["omega_radps"])
    return float(np.polyfit(dyaw, w, 1)[0])


def test_test2_with_orientation(tmp_path) -> None:
    out = tmp_path / "t2"
    rec = import_log(REAL_BAG, out, BAGS / "robot_localization_test2.map.toml")
    assert rec["counts"] == {"encoder": 3060, "gyro": 3061, "orientation": 3061}
    assert rec["notes"] == []  # every covariance given, every quaternion unit
    ori = read_npz(out / "orientation.npz")
    # The first IMU yaw, robot_localization's odometry frame's heading (issue figure).
    assert ori["yaw_rad"][0] == pytest.approx(0.362, abs=5e-4)
    assert np.all(ori["yaw_var_rad2"] == 2.5e-5)
    assert np.all(read_npz(out / "gyro.npz")["omega_var_rad2ps2"] == 2.5e-5)
    enc = read_npz(out / "encoder.npz")
    assert np.all(enc["v_var_m2ps2"] == 1e-3) and np.all(enc["omega_var_rad2ps2"] == 0.03)
    assert 0.9 < _yaw_rate_slope(out) < 1.1
    overlay = dict(read_overlay(out / IMPORT_OVERLAY))
    gyro = "estimator.noise.gyro."
    std = overlay[gyro + "noise_density_radps_sqrthz"] * math.sqrt(overlay[gyro + "rate_hz"])
    assert std == pytest.approx(0.005)


@pytest.mark.skipif(not BAG1.is_file(), reason=f"{BAG1} not present (committed with test1)")
def test_test1_with_mount_orientation_and_gps(tmp_path) -> None:
    out = tmp_path / "t1"
    rec = import_log(BAG1, out, BAGS / "robot_localization_test1.map.toml")
    assert rec["counts"] == {"encoder": 3952, "gyro": 11865, "orientation": 11865, "gps": 989}
    assert rec["notes"] == []
    ori = read_npz(out / "orientation.npz")
    # Through the mount, base_link is level (without it the roll would be about pi/2)
    # and the gyro's yaw rate is the derivative of the orientation's yaw.
    assert np.max(np.abs(ori["roll_rad"])) < 0.1 and np.max(np.abs(ori["pitch_rad"])) < 0.1
    assert 0.9 < _yaw_rate_slope(out) < 1.1
    np.testing.assert_allclose(ori["yaw_var_rad2"], 0.001225, rtol=1e-12)
    assert np.all(read_npz(out / "gyro.npz")["omega_var_rad2ps2"] == pytest.approx(4e-4))
    gps = read_npz(out / "gps.npz")
    assert gps["x_m"][0] == gps["y_m"][0] == 0.0 and set(gps["status"]) == {1}
    assert gps["var_x_m2"][0] == 0.81 and np.all(gps["var_x_m2"] == gps["var_y_m2"])
    checks = read_meta(out)["extra"]["import"]["checks"]
    assert checks["gps_status"] == {"1": 989} and checks["gps_covariance_type"] == {"1": 989}
    assert rec["gps_origin"]["lat_deg"] == pytest.approx(42.375812)
