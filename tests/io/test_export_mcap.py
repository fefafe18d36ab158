"""The exported MCAP read back with the ``mcap`` reader: channels, schemas, message
counts, first and last stamps as written; the ROS 1 bag read back with rosbags."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from graphnav.logs.runlog import read_npz

EXPECTED_TYPES = {
    "/camera/image_raw": "sensor_msgs/msg/Image",
    "/camera/camera_info": "sensor_msgs/msg/CameraInfo",
    "/imu/data": "sensor_msgs/msg/Imu",
    "/joint_states": "sensor_msgs/msg/JointState",
    "/wheel_odom": "nav_msgs/msg/Odometry",
    "/cmd_vel": "geometry_msgs/msg/TwistStamped",
    "/ground_truth": "nav_msgs/msg/Odometry",
    "/graphnav/odom": "nav_msgs/msg/Odometry",
    "/tf": "tf2_msgs/msg/TFMessage",
    "/graphnav/path": "nav_msgs/msg/Path",
    "/graphnav/vision": "diagnostic_msgs/msg/DiagnosticArray",
}


def _ns(t_s) -> int:
    return int(round(float(t_s) * 1e9))


def _expected_counts_and_stamps(run: Path) -> dict[str, tuple[int, int, int]]:
    """topic -> (count, first ns, last ns) from the run folder itself."""
    names = ("gyro", "encoder", "command", "groundtruth", "estimate", "vision", "camera")
    cols = {name: read_npz(run / f"{name}.npz") for name in names}
    src = {
        "/imu/data": "gyro", "/joint_states": "encoder", "/wheel_odom": "encoder",
        "/cmd_vel": "command", "/ground_truth": "groundtruth", "/graphnav/odom": "estimate",
        "/tf": "estimate", "/graphnav/vision": "vision", "/camera/image_raw": "camera",
        "/camera/camera_info": "camera",
    }  # fmt: skip
    out = {}
    for topic, name in src.items():
        t = cols[name]["t_s"]
        out[topic] = (len(t), _ns(t[0]), _ns(t[-1]))
    first = min(v[1] for v in out.values())
    out["/graphnav/path"] = (1, first, first)
    return out


def test_mcap_read_back_with_the_mcap_reader(short_run, exported) -> None:
    path, summary = exported["ros2"]
    expected = _expected_counts_and_stamps(short_run)
    with path.open("rb") as f:
        reader = make_reader(f)
        s = reader.get_summary()
        channels = {c.topic: c for c in s.channels.values()}
        assert set(channels) == set(EXPECTED_TYPES)
        for topic, ch in channels.items():
            schema = s.schemas[ch.schema_id]
            assert schema.name == EXPECTED_TYPES[topic]
            assert schema.encoding == "ros2msg" and ch.message_encoding == "cdr"
            assert s.statistics.channel_message_counts[ch.id] == expected[topic][0], topic
        seen: dict[str, list[int]] = {}
        for _, channel, message in reader.iter_messages(log_time_order=True):
            seen.setdefault(channel.topic, []).append(message.log_time)
    for topic, (n, first, last) in expected.items():
        stamps = seen[topic]
        assert (len(stamps), stamps[0], stamps[-1]) == (n, first, last), topic
        assert summary["counts"][topic] == n
    assert s.statistics.message_count == sum(v[0] for v in expected.values())


def test_mcap_header_stamps_and_payload_as_written(short_run, exported) -> None:
    """Decode a few messages (rosbags) and check header stamps and values."""
    from rosbags.highlevel import AnyReader

    path, _ = exported["ros2"]
    gyro = read_npz(short_run / "gyro.npz")
    gt = read_npz(short_run / "groundtruth.npz")
    with AnyReader([path]) as r:
        conns = [c for c in r.connections if c.topic in ("/imu/data", "/ground_truth")]
        w, x = [], []
        for c, t_log, raw in r.messages(connections=conns):
            m = r.deserialize(raw, c.msgtype)
            assert m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec == t_log
            (w if c.topic == "/imu/data" else x).append(
                m.angular_velocity.z if c.topic == "/imu/data" else m.pose.pose.position.x
            )
    np.testing.assert_array_equal(w, gyro["omega_radps"])
    np.testing.assert_array_equal(x, gt["x_m"])


def test_ros1_bag_read_back(short_run, exported) -> None:
    from rosbags.highlevel import AnyReader

    path, summary = exported["ros1"]
    expected = _expected_counts_and_stamps(short_run)
    with AnyReader([path]) as r:
        counts = {}
        for c in r.connections:
            counts[c.topic] = counts.get(c.topic, 0) + c.msgcount
    assert counts == {t: v[0] for t, v in expected.items()}
    assert summary["first_ns"]["/imu/data"] == expected["/imu/data"][1]


def test_export_refuses_to_overwrite_and_wrong_suffix(short_run, tmp_path) -> None:
    from graphnav.core.errors import UserError
    from graphnav.io.export import export_run

    (tmp_path / "x.mcap").write_text("")
    with pytest.raises(UserError, match="exists already"):
        export_run(short_run, tmp_path / "x.mcap")
    with pytest.raises(UserError, match="is a .bag file"):
        export_run(short_run, tmp_path / "x.mcap2", fmt="ros1")
