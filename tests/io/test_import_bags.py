"""graphnav import: --list, role mapping, ground-truth frame vs evo, messy stamps, and
bad inputs (exit 2, one line, no output folder)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from bag_helpers import REAL_BAG, circle_drive, imu, write_bag

from graphnav.cli import main
from graphnav.io.export import RosMessages
from graphnav.io.importer import import_log
from graphnav.logs.runlog import read_meta, read_npz
from graphnav.runtime.replay import replay


def _one_line_error(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith("graphnav: error: ")
    return err[0]


@pytest.fixture(scope="module")
def sqlite_bag(tmp_path_factory):
    return circle_drive("ros2", tmp_path_factory.mktemp("b") / "drive", storage="sqlite3")


@pytest.fixture(scope="module")
def ros1_bag(tmp_path_factory):
    return circle_drive("ros1", tmp_path_factory.mktemp("b") / "drive.bag")


@pytest.mark.parametrize("which", ["real", "sqlite3", "ros1", "mcap_export", "bag_export"])
def test_list_prints_every_topic_with_count_and_rate(
    which, sqlite_bag, ros1_bag, exported, capsys
) -> None:
    sources = {"real": REAL_BAG, "sqlite3": sqlite_bag, "ros1": ros1_bag}
    sources.update(mcap_export=exported["ros2"][0], bag_export=exported["ros1"][0])
    src = sources[which]
    from rosbags.highlevel import AnyReader

    with AnyReader([src]) as r:
        counts = {}
        for c in r.connections:
            counts[c.topic] = counts.get(c.topic, 0) + c.msgcount
    code = main(["import", str(src), "--list"])
    out = capsys.readouterr()
    lines = out.out.splitlines()[1:]
    rows = {ln.split()[0]: ln.split() for ln in lines}
    assert set(rows) == set(counts)
    for topic, n in counts.items():
        assert int(rows[topic][2]) == n
        float(rows[topic][3])  # a rate (nan for a single message)
    if which.endswith("export"):  # two encoder candidates: /joint_states and /wheel_odom
        assert code == 2
        assert "/joint_states and /wheel_odom" in out.err and 'encoder = "<topic>"' in out.err
    else:
        assert code == 0
    if which == "real":
        assert rows["/imu/data"][4] == "gyro" and math.isclose(
            float(rows["/imu/data"][3]), 50.0, abs_tol=0.1
        )
        assert rows["/jackal_velocity_controller/odom"][4] == "encoder"


def test_import_ros1_ros2_equal_and_groundtruth_in_initial_pose_frame(
    sqlite_bag, ros1_bag, tmp_path
) -> None:
    runs = []
    for i, src in enumerate((sqlite_bag, ros1_bag)):
        out = tmp_path / f"r{i}"
        rec = import_log(src, out)
        assert rec["mapping"]["groundtruth"]["topic"] == "/mocap/robot/pose"
        assert len(rec["source_sha256"]) == 64
        runs.append(out)
    a, b = (read_npz(r / "groundtruth.npz") for r in runs)
    for k in ("t_s", "x_m", "y_m", "theta_rad"):
        np.testing.assert_array_equal(a[k], b[k])
    # The circle in the robot's start frame: x = v/w sin(wt), y = v/w (1 - cos(wt)).
    t = a["t_s"]
    np.testing.assert_allclose(a["x_m"], 2.0 * np.sin(0.1 * t), atol=1e-12)
    np.testing.assert_allclose(a["y_m"], 2.0 * (1 - np.cos(0.1 * t)), atol=1e-12)
    np.testing.assert_allclose(a["theta_rad"], 0.1 * t, atol=1e-12)
    meta = read_meta(runs[0])
    assert meta["schema_version"] == 3 and meta["config"]["sensors"]["gyro"]["rate_hz"] == 100.0


def test_metrics_agree_with_evo_ape_in_the_initial_pose_frame(sqlite_bag, tmp_path) -> None:
    """rms_l2_m of a replay == evo's APE (translation, no alignment) of estimate.tum
    against the RAW motion-capture trajectory expressed in its first pose's frame."""
    from evo.core import metrics, sync
    from evo.core.trajectory import PoseTrajectory3D
    from evo.tools import file_interface
    from rosbags.highlevel import AnyReader

    out = tmp_path / "imp"
    import_log(sqlite_bag, out)
    res = replay(out, "deadreckoning", tmp_path / "rp", progress=False)
    t, xyz, quat = [], [], []
    with AnyReader([sqlite_bag]) as r:
        conns = [c for c in r.connections if c.topic == "/mocap/robot/pose"]
        for c, _, raw in r.messages(connections=conns):
            msg = r.deserialize(raw, c.msgtype)
            t.append(msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9)
            p, q = msg.pose.position, msg.pose.orientation
            xyz.append([p.x, p.y, p.z])
            quat.append([q.w, q.x, q.y, q.z])
    t0 = min(t)  # the log's time origin: the first stamp of any stream (all start at t0)
    ref = PoseTrajectory3D(np.array(xyz), np.array(quat), np.array(t) - t0)
    ref.transform(np.linalg.inv(ref.poses_se3[0]))  # the run's world frame: first pose
    est = file_interface.read_tum_trajectory_file(str(tmp_path / "rp" / "estimate.tum"))
    ref, est = sync.associate_trajectories(ref, est, max_diff=1e-6)
    ape = metrics.APE(metrics.PoseRelation.translation_part)
    ape.process_data((ref, est))
    assert res["n_associated"] == len(ref.timestamps) > 300
    assert math.isclose(ape.get_statistic(metrics.StatisticsType.rmse), res["rms_l2_m"],
                        abs_tol=1e-8)  # fmt: skip
    assert res["rms_l2_m"] > 1e-5  # dead reckoning is not perfect: the check can fail


def test_real_robot_bag_imports_and_replays_with_both_backends(tmp_path) -> None:
    """robot_localization's test2.bag (Jackal: Imu + wheel odometry, no truth)."""
    out = tmp_path / "jackal"
    import_log(REAL_BAG, out)
    meta = read_meta(out)
    assert meta["streams"] == {"encoder": 3060, "gyro": 3061}
    for backend in ("ekf", "smoother"):
        m = replay(out, backend, tmp_path / backend, progress=False)
        assert m["ground_truth"] is False and "no ground truth" in m["accuracy"]
        assert m["missing_streams"] == ["camera", "groundtruth"]
        assert m["reduced_fraction"] == 1.0 and math.isfinite(m["final_x_m"])
        assert m["rejected_samples"] == 0


def test_messy_stamps_are_reported_and_kept(tmp_path, capsys) -> None:
    # Duplicate stamp at 0.5 s and a 1 s gap in the gyro; the gyro starts 2 s early.
    stamps = [k * 10_000_000 for k in range(0, 300)]
    stamps = stamps[:50] + [stamps[50]] + stamps[50:150] + stamps[250:]
    src = circle_drive(
        "ros1", tmp_path / "messy.bag", gyro_stamps_ns=[s - 2 * 10**9 for s in stamps]
    )
    code = main(["import", str(src), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 0
    assert "1 duplicate stamps" in err and "1 gaps" in err and "gyro starts 2.020 s before" in err
    assert read_meta(tmp_path / "out")["streams"]["gyro"] == len(stamps)
    assert main(["info", str(tmp_path / "out"), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["gyro"]["duplicates"] == 1 and info["gyro"]["gaps"] == 1


# ----------------------------------------------------------------------- bad inputs


def _assert_failed_cleanly(code, capsys, out_dir, match: str) -> None:
    line = _one_line_error(capsys)
    assert code == 2 and match in line, line
    assert not out_dir.exists()
    assert not any(p.name.startswith(f".{out_dir.name}.partial") for p in out_dir.parent.iterdir())


def test_truncated_bag(ros1_bag, tmp_path, capsys) -> None:
    data = ros1_bag.read_bytes()
    bad = tmp_path / "cut.bag"
    bad.write_bytes(data[: len(data) // 2])
    code = main(["import", str(bad), "--out", str(tmp_path / "out")])
    _assert_failed_cleanly(code, capsys, tmp_path / "out", "cannot read the bag")


def test_bag_without_mappable_topic(tmp_path, capsys) -> None:
    m = RosMessages("ros2")
    msg = m.T["std_msgs/msg/String"](data="hello")
    src = write_bag(tmp_path / "strings", "ros2", [(1, "/chatter", "std_msgs/msg/String", msg)], m)
    code = main(["import", str(src), "--out", str(tmp_path / "out")])
    _assert_failed_cleanly(code, capsys, tmp_path / "out", "no mappable topic")


def test_unknown_message_type_in_the_map(ros1_bag, tmp_path, capsys) -> None:
    mp = tmp_path / "m.toml"
    mp.write_text('[topics]\ngyro = "/odom"\n')
    code = main(["import", str(ros1_bag), "--out", str(tmp_path / "out"), "--map", str(mp)])
    _assert_failed_cleanly(
        code, capsys, tmp_path / "out", "nav_msgs/msg/Odometry cannot be the gyro"
    )
    mp.write_text('[topics]\nwheels = "/odom"\n')
    code = main(["import", str(ros1_bag), "--out", str(tmp_path / "out"), "--map", str(mp)])
    _assert_failed_cleanly(code, capsys, tmp_path / "out", "topics.wheels: unknown role")


def test_time_running_backwards(tmp_path, capsys) -> None:
    m = RosMessages("ros2")
    recs = [(k * 10**7, "/imu/data", "sensor_msgs/msg/Imu", imu(m, t, 0.0))
            for k, t in enumerate([0, 10**7, 2 * 10**7, 15 * 10**6, 3 * 10**7])]  # fmt: skip
    src = write_bag(tmp_path / "back", "ros2", recs, m)
    code = main(["import", str(src), "--out", str(tmp_path / "out")])
    _assert_failed_cleanly(code, capsys, tmp_path / "out", "time runs backwards at sample 3")


def test_existing_output_is_not_overwritten(ros1_bag, tmp_path, capsys) -> None:
    """A non-empty --out is refused; --force empties it and imports afresh."""
    out = tmp_path / "out"
    out.mkdir()
    (out / "stale.npz").write_text("an older run's file")
    code = main(["import", str(ros1_bag), "--out", str(out)])
    assert code == 2 and "not empty" in _one_line_error(capsys)
    assert sorted(p.name for p in out.iterdir()) == ["stale.npz"]
    assert main(["import", str(ros1_bag), "--out", str(out), "--force"]) == 0
    assert not (out / "stale.npz").exists() and (out / "meta.json").is_file()
    assert capsys.readouterr().out.startswith(f"wrote {out} ")


def test_header_stamps_by_default_receive_times_on_request(tmp_path) -> None:
    """Each Imu is logged 5 ms after its header stamp (transport delay)."""
    m = RosMessages("ros2")
    recs = [(k * 10**7 + 5 * 10**6, "/imu/data", "sensor_msgs/msg/Imu", imu(m, k * 10**7, 0.1))
            for k in range(1, 51)]  # fmt: skip
    src = write_bag(tmp_path / "delayed", "ros2", recs, m)
    import_log(src, tmp_path / "header")
    mp = tmp_path / "m.toml"
    mp.write_text('[options]\nstamp = "receive"\ntime_origin = 0.0\n')
    import_log(src, tmp_path / "receive", mp)
    t_header = read_npz(tmp_path / "header" / "gyro.npz")["t_s"]
    t_recv = read_npz(tmp_path / "receive" / "gyro.npz")["t_s"]
    np.testing.assert_allclose(t_header, np.arange(50) / 100, atol=1e-12)  # origin: first
    np.testing.assert_allclose(t_recv, np.arange(1, 51) / 100 + 0.005, atol=1e-12)
    assert read_meta(tmp_path / "receive")["extra"]["import"]["map"]["stamp"] == "receive"
