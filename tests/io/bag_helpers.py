"""Small synthetic bags for the import tests (written with rosbags)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from graphnav.config.packaged import CONFIG_DIR
from graphnav.io.export import RosMessages

REPO = Path(__file__).resolve().parents[2]
DEFAULT = CONFIG_DIR / "default.toml"
REAL_BAG = REPO / "tests" / "data" / "bags" / "robot_localization_test2.bag"


def write_bag(path: Path, fmt: str, messages: list[tuple[int, str, str, object]], m: RosMessages,
              storage: str = "mcap") -> Path:  # fmt: skip
    """Write (t_ns, topic, msgtype, msg) records; ``fmt`` ros1 (.bag) or ros2 (a rosbag2
    folder with ``storage`` mcap or sqlite3)."""
    if fmt == "ros1":
        from rosbags.rosbag1 import Writer

        writer = Writer(path)
    else:
        from rosbags.rosbag2 import StoragePlugin, Writer

        plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
        writer = Writer(path, version=9, storage_plugin=plugin)
    conns = {}
    with writer:
        for t_ns, topic, msgtype, msg in messages:
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msgtype, typestore=m.ts)
            writer.write(conns[topic], t_ns, m.serialize(msg, msgtype))
    return path


def imu(m: RosMessages, t_ns: int, wz: float):
    T = m.T
    z9 = np.zeros(9)
    return T["sensor_msgs/msg/Imu"](
        header=m.header(t_ns, "imu"), orientation=m.quat_yaw(0.0), orientation_covariance=z9,
        angular_velocity=m.vec3(0, 0, wz), angular_velocity_covariance=z9,
        linear_acceleration=m.vec3(), linear_acceleration_covariance=z9,
    )  # fmt: skip


def pose_stamped(m: RosMessages, t_ns: int, x: float, y: float, th: float):
    return m.T["geometry_msgs/msg/PoseStamped"](header=m.header(t_ns, "mocap"),
                                                pose=m.pose(x, y, th))  # fmt: skip


def circle_drive(fmt: str, path: Path, *, duration_s: float = 4.0, storage: str = "mcap",
                 mocap_offset=(1.5, -2.0, 0.7), stamp_origin_ns: int = 1_700_000_000 * 10**9,
                 gyro_stamps_ns=None) -> Path:  # fmt: skip
    """A robot on a circle (v = 0.2 m/s, omega = 0.1 rad/s): Imu at 100 Hz, wheel
    Odometry at 50 Hz, motion-capture PoseStamped at 100 Hz in a frame offset by
    ``mocap_offset`` (x, y, yaw), stamps from ``stamp_origin_ns`` (wall-clock epoch)."""
    m = RosMessages(fmt)
    v, w = 0.2, 0.1
    x0, y0, th0 = mocap_offset
    msgs = []
    gyro_t = (
        gyro_stamps_ns
        if gyro_stamps_ns is not None
        else [k * 10_000_000 for k in range(int(duration_s * 100) + 1)]
    )
    for t in gyro_t:
        msgs.append(
            (
                stamp_origin_ns + t,
                "/imu/data",
                "sensor_msgs/msg/Imu",
                imu(m, stamp_origin_ns + t, w),
            )
        )
    for k in range(1, int(duration_s * 50) + 1):
        n = stamp_origin_ns + k * 20_000_000
        msgs.append(
            (n, "/odom", "nav_msgs/msg/Odometry", m.odometry(n, "odom", "base_link", 0, 0, 0, v, w))
        )
    for k in range(int(duration_s * 100) + 1):
        t = k / 100
        # Pose on the circle in the robot's start frame, then in the mocap frame.
        xr, yr, thr = v / w * math.sin(w * t), v / w * (1 - math.cos(w * t)), w * t
        xm = x0 + math.cos(th0) * xr - math.sin(th0) * yr
        ym = y0 + math.sin(th0) * xr + math.cos(th0) * yr
        n = stamp_origin_ns + k * 10_000_000
        msgs.append((n, "/mocap/robot/pose", "geometry_msgs/msg/PoseStamped",
                     pose_stamped(m, n, xm, ym, th0 + thr)))  # fmt: skip
    msgs.sort(key=lambda r: r[0])
    return write_bag(path, fmt, msgs, m, storage)


def imu_msg(m: RosMessages, t_ns: int, *, q=(0.0, 0.0, 0.0, 1.0), av=(0.0, 0.0, 0.0),
            cov_o=None, cov_av=None, frame: str = "imu_link"):  # fmt: skip
    """An Imu with quaternion ``q`` (x, y, z, w), angular velocity ``av`` and the two
    covariances (9 values each; zeros when None)."""
    T = m.T
    z9 = np.zeros(9)
    quat = T["geometry_msgs/msg/Quaternion"](x=float(q[0]), y=float(q[1]), z=float(q[2]),
                                             w=float(q[3]))  # fmt: skip
    return T["sensor_msgs/msg/Imu"](
        header=m.header(t_ns, frame), orientation=quat,
        orientation_covariance=np.asarray(z9 if cov_o is None else cov_o, dtype=float),
        angular_velocity=m.vec3(*av),
        angular_velocity_covariance=np.asarray(z9 if cov_av is None else cov_av, dtype=float),
        linear_acceleration=m.vec3(), linear_acceleration_covariance=z9,
    )  # fmt: skip


def odom_msg(m: RosMessages, t_ns: int, v: float, w: float, twist_cov=None):
    """Wheel odometry (odom -> base_link) with twist (v, w) and its 36-value covariance."""
    msg = m.odometry(t_ns, "odom", "base_link", 0, 0, 0, v, w)
    if twist_cov is not None:
        msg.twist.covariance = np.asarray(twist_cov, dtype=float)
    return msg


def navsatfix_msg(m: RosMessages, t_ns: int, lat: float, lon: float, alt: float = 10.0, *,
                  status: int = 0, cov=(1.0, 0, 0, 0, 2.0, 0, 0, 0, 4.0),
                  cov_type: int = 2):  # fmt: skip
    """A NavSatFix (frame gps) with status, position covariance (ENU) and its type."""
    T = m.T
    st = T["sensor_msgs/msg/NavSatStatus"](status=int(status), service=1)
    return T["sensor_msgs/msg/NavSatFix"](
        header=m.header(t_ns, "gps"), status=st, latitude=float(lat), longitude=float(lon),
        altitude=float(alt), position_covariance=np.asarray(cov, dtype=float),
        position_covariance_type=int(cov_type),
    )  # fmt: skip


def diag_cov(*variances: float) -> np.ndarray:
    """A row-major covariance with ``variances`` on its diagonal."""
    return np.diag(np.asarray(variances, dtype=float)).ravel()
