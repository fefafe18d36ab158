"""A test helper until ``graphnav import`` writes an ``orientation`` stream: the
``sensor_msgs/Imu`` orientations of a bag as OrientationSample, on an imported run
log's clock (its ``time_origin_ns``, header stamps). The IMU must sit in the robot
frame (frame_id ``base_link``: test2.bag's Jackal, whose robot_localization launch
file publishes no IMU transform), so no mount rotation is applied."""

from __future__ import annotations

import math
from pathlib import Path

from rosbags.highlevel import AnyReader

from graphnav.core.measurements import OrientationSample

__all__ = ["imu_orientations"]


def imu_orientations(bag: Path, topic: str, time_origin_ns: int) -> list[OrientationSample]:
    """Yaw, roll, pitch (ZYX) of each message's normalised quaternion; the yaw variance
    from ``orientation_covariance[8]`` (NaN when its first element is -1, ROS's "not
    provided", or all are zero, "unknown")."""
    out = []
    with AnyReader([bag]) as reader:
        conns = [c for c in reader.connections if c.topic == topic]
        for conn, _, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            if msg.header.frame_id != "base_link":
                raise ValueError(f"{bag}: {topic} in {msg.header.frame_id!r}, not base_link")
            q = msg.orientation
            n = math.sqrt(q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w)
            x, y, z, w = q.x / n, q.y / n, q.z / n, q.w / n
            yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
            roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
            pitch = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
            cov = msg.orientation_covariance
            given = cov[0] != -1.0 and any(c != 0.0 for c in cov)
            var = float(cov[8]) if given else math.nan
            stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            out.append(OrientationSample((stamp - time_origin_ns) / 1e9, yaw, roll, pitch, var))
    return out
