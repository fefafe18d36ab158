"""``graphnav export``: a run folder -> a ROS 2 MCAP file (CDR) or a ROS 1 bag.

Standard messages only (sensor_msgs, nav_msgs, geometry_msgs, tf2_msgs,
diagnostic_msgs), in the frames ``world`` (the run's world frame, the robot's initial
pose) and ``base_link``; a topic is written when its source is in the folder. The topics
and their sources: docs/design/runtime.md, "Logs in and out". Stamps: header stamp =
log time = ``round(t_s * 1e9)`` ns plus, for an imported log, its recorded time origin,
so an imported bag's stamps come back as they were; a simulated log's start at 0.
"""

from __future__ import annotations

import heapq
import math
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from graphnav.core.errors import UserError

__all__ = ["RosMessages", "export_format", "export_run"]

_TF2_MSG = "geometry_msgs/TransformStamped[] transforms"


class RosMessages:
    """Message constructors for one typestore (ROS 1 or ROS 2 field names)."""

    def __init__(self, fmt: str) -> None:
        from rosbags.typesys import Stores, get_types_from_msg, get_typestore

        self.ros1 = fmt == "ros1"
        self.ts = get_typestore(Stores.ROS1_NOETIC if self.ros1 else Stores.ROS2_HUMBLE)
        if "tf2_msgs/msg/TFMessage" not in self.ts.types:
            self.ts.register(get_types_from_msg(_TF2_MSG, "tf2_msgs/msg/TFMessage"))
        self.T = self.ts.types

    def serialize(self, msg: Any, msgtype: str) -> bytes:
        if self.ros1:
            return bytes(self.ts.serialize_ros1(msg, msgtype))
        return bytes(self.ts.serialize_cdr(msg, msgtype))

    def header(self, t_ns: int, frame: str) -> Any:
        stamp = self.T["builtin_interfaces/msg/Time"](
            sec=int(t_ns // 1_000_000_000), nanosec=int(t_ns % 1_000_000_000)
        )
        if self.ros1:
            return self.T["std_msgs/msg/Header"](seq=0, stamp=stamp, frame_id=frame)
        return self.T["std_msgs/msg/Header"](stamp=stamp, frame_id=frame)

    def vec3(self, x: float = 0.0, y: float = 0.0, z: float = 0.0) -> Any:
        return self.T["geometry_msgs/msg/Vector3"](x=float(x), y=float(y), z=float(z))

    def quat_yaw(self, theta: float) -> Any:
        return self.T["geometry_msgs/msg/Quaternion"](
            x=0.0, y=0.0, z=math.sin(theta / 2), w=math.cos(theta / 2)
        )

    def pose(self, x: float, y: float, theta: float) -> Any:
        p = self.T["geometry_msgs/msg/Point"](x=float(x), y=float(y), z=0.0)
        return self.T["geometry_msgs/msg/Pose"](position=p, orientation=self.quat_yaw(theta))

    def odometry(
        self, t_ns: int, frame: str, child: str, x, y, th, v, w, cov: np.ndarray | None = None
    ) -> Any:
        pc = np.zeros(36)
        if cov is not None and np.all(np.isfinite(cov)):
            idx = (0, 1, 5)  # (x, y, yaw) in the 6x6 (x, y, z, roll, pitch, yaw) matrix
            for i, a in enumerate(idx):
                for j, b in enumerate(idx):
                    pc[6 * a + b] = cov[i, j]
        T = self.T
        pwc = T["geometry_msgs/msg/PoseWithCovariance"](pose=self.pose(x, y, th), covariance=pc)
        twist = T["geometry_msgs/msg/Twist"](linear=self.vec3(v), angular=self.vec3(0, 0, w))
        twc = T["geometry_msgs/msg/TwistWithCovariance"](twist=twist, covariance=np.zeros(36))
        return T["nav_msgs/msg/Odometry"](
            header=self.header(t_ns, frame), child_frame_id=child, pose=pwc, twist=twc
        )

    def camera_info(self, t_ns: int, width: int, height: int, K: np.ndarray, D: np.ndarray) -> Any:
        P = np.hstack([K, np.zeros((3, 1))]).ravel()
        roi = self.T["sensor_msgs/msg/RegionOfInterest"](
            x_offset=0, y_offset=0, height=0, width=0, do_rectify=False
        )
        names = ("D", "K", "R", "P") if self.ros1 else ("d", "k", "r", "p")
        arrays = (
            np.asarray(D, float).ravel(), K.ravel().astype(float), np.eye(3).ravel(),
            P.astype(float),
        )  # fmt: skip
        return self.T["sensor_msgs/msg/CameraInfo"](
            header=self.header(t_ns, "camera"),
            height=int(height),
            width=int(width),
            distortion_model="plumb_bob",
            binning_x=0,
            binning_y=0,
            roi=roi,
            **dict(zip(names, arrays)),
        )


def _ns(t_s: float, origin_ns: int) -> int:
    return int(round(float(t_s) * 1e9)) + origin_ns


def _load(run_dir: Path, name: str) -> dict[str, np.ndarray] | None:
    from graphnav.logs.runlog import read_npz

    p = run_dir / f"{name}.npz"
    return read_npz(p) if p.is_file() else None


def _messages(
    run_dir: Path, m: RosMessages, cfg, origin_ns: int
) -> list[tuple[int, str, str, Any]]:
    """(t_ns, topic, msgtype, message) of every non-image topic."""
    out: list[tuple[int, str, str, Any]] = []
    T = m.T
    g = _load(run_dir, "gyro")
    if g is not None:
        cov = np.zeros(9)
        cov_o = np.zeros(9)
        cov_o[0] = -1.0  # REP 145: no orientation estimate
        for t, w in zip(g["t_s"], g["omega_radps"]):
            n = _ns(t, origin_ns)
            msg = T["sensor_msgs/msg/Imu"](
                header=m.header(n, "base_link"),
                orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
                orientation_covariance=cov_o,
                angular_velocity=m.vec3(0, 0, w),
                angular_velocity_covariance=cov,
                linear_acceleration=m.vec3(),
                linear_acceleration_covariance=cov_o.copy(),
            )
            out.append((n, "/imu/data", "sensor_msgs/msg/Imu", msg))
    e = _load(run_dir, "encoder")
    if e is not None:
        tpr = cfg.sensors.encoder.ticks_per_rev
        x = y = th = 0.0
        for i in range(len(e["t_s"])):
            n = _ns(e["t_s"][i], origin_ns)
            pos = np.array([e["ticks_left"][i], e["ticks_right"][i]], float) * 2 * math.pi / tpr
            js = T["sensor_msgs/msg/JointState"](
                header=m.header(n, "base_link"),
                name=["left_wheel_joint", "right_wheel_joint"],
                position=pos,
                velocity=np.zeros(0),
                effort=np.zeros(0),
            )
            out.append((n, "/joint_states", "sensor_msgs/msg/JointState", js))
            v, w, dt = float(e["v_mps"][i]), float(e["omega_radps"][i]), float(e["dt_s"][i])
            x, y, th = x + v * dt * math.cos(th), y + v * dt * math.sin(th), th + w * dt
            od = m.odometry(n, "odom", "base_link", x, y, th, v, w)
            out.append((n, "/wheel_odom", "nav_msgs/msg/Odometry", od))
    c = _load(run_dir, "command")
    if c is not None:
        for t, v, w in zip(c["t_s"], c["v_mps"], c["omega_radps"]):
            n = _ns(t, origin_ns)
            tw = T["geometry_msgs/msg/Twist"](linear=m.vec3(v), angular=m.vec3(0, 0, w))
            msg = T["geometry_msgs/msg/TwistStamped"](header=m.header(n, "base_link"), twist=tw)
            out.append((n, "/cmd_vel", "geometry_msgs/msg/TwistStamped", msg))
    gt = _load(run_dir, "groundtruth")
    if gt is not None:
        for i in range(len(gt["t_s"])):
            n = _ns(gt["t_s"][i], origin_ns)
            msg = m.odometry(n, "world", "base_link", gt["x_m"][i], gt["y_m"][i],
                             gt["theta_rad"][i], gt["v_mps"][i], gt["omega_radps"][i])  # fmt: skip
            out.append((n, "/ground_truth", "nav_msgs/msg/Odometry", msg))
    es = _load(run_dir, "estimate")
    if es is not None:
        for i in range(len(es["t_s"])):
            n = _ns(es["t_s"][i], origin_ns)
            args = (es["x_m"][i], es["y_m"][i], es["theta_rad"][i])
            od = m.odometry(n, "world", "base_link_estimate", *args, es["v_mps"][i],
                            es["omega_radps"][i], es["P_pose"][i])  # fmt: skip
            out.append((n, "/graphnav/odom", "nav_msgs/msg/Odometry", od))
            tf = T["geometry_msgs/msg/Transform"](
                translation=m.vec3(args[0], args[1], 0.0), rotation=m.quat_yaw(args[2])
            )
            ts_msg = T["geometry_msgs/msg/TransformStamped"](
                header=m.header(n, "world"), child_frame_id="base_link_estimate", transform=tf
            )
            out.append((n, "/tf", "tf2_msgs/msg/TFMessage",
                        T["tf2_msgs/msg/TFMessage"](transforms=[ts_msg])))  # fmt: skip
    p = _load(run_dir, "path")
    if p is not None and out:
        n0 = min(o[0] for o in out)
        poses = [
            T["geometry_msgs/msg/PoseStamped"](header=m.header(n0, "world"), pose=m.pose(x, y, 0))
            for x, y in p["xy_m"]
        ]
        out.append((n0, "/graphnav/path", "nav_msgs/msg/Path",
                    T["nav_msgs/msg/Path"](header=m.header(n0, "world"), poses=poses)))  # fmt: skip
    vis = _load(run_dir, "vision")
    if vis is not None:
        for i in range(len(vis["t_s"])):
            n = _ns(vis["t_s"][i], origin_ns)
            kv = [
                T["diagnostic_msgs/msg/KeyValue"](key=k, value=str(vis[k][i]))
                for k in (
                    "n_features",
                    "inlier_ratio",
                    "reproj_error_px",
                    "pose_valid",
                    "velocity_valid",
                    "chain_event",
                    "anchor_id",
                )  # fmt: skip
            ]
            level = 0 if bool(vis["pose_valid"][i]) else 1
            st = T["diagnostic_msgs/msg/DiagnosticStatus"](
                level=level, name="graphnav/vision", message=str(vis["reason"][i]) or "ok",
                hardware_id="camera", values=kv,
            )  # fmt: skip
            msg = T["diagnostic_msgs/msg/DiagnosticArray"](
                header=m.header(n, "camera"), status=[st]
            )
            out.append((n, "/graphnav/vision", "diagnostic_msgs/msg/DiagnosticArray", msg))
    return out


def _camera_messages(
    run_dir: Path, m: RosMessages, cfg, origin_ns: int
) -> Iterator[tuple[int, str, str, Any]]:
    """Image and CameraInfo messages, decoded one frame at a time, in time order."""
    from graphnav.logs.images import open_images
    from graphnav.logs.runlog import read_meta
    from graphnav.sim.calibration import calibrated_copy

    cam = _load(run_dir, "camera")
    images = open_images(run_dir)
    if cam is None or images is None:
        return
    # CameraInfo carries what the robot was calibrated to (the calibrated copy), as a
    # real robot's camera driver publishes its calibration file, not the truth.
    calib = calibrated_copy(cfg, read_meta(run_dir).get("seed"))
    K, D = calib.K, calib.dist_coeffs
    with images:
        for t, idx in sorted(zip(cam["t_s"], cam["index"])):
            if int(idx) not in images:
                continue
            img = images.get(int(idx))
            n = _ns(t, origin_ns)
            h, w = img.shape[:2]
            msg = m.T["sensor_msgs/msg/Image"](
                header=m.header(n, "camera"), height=h, width=w, encoding="mono8",
                is_bigendian=0, step=w, data=np.ascontiguousarray(img).ravel(),
            )  # fmt: skip
            yield (n, "/camera/image_raw", "sensor_msgs/msg/Image", msg)
            yield (n, "/camera/camera_info", "sensor_msgs/msg/CameraInfo",
                   m.camera_info(n, w, h, K, D))  # fmt: skip


def export_format(out: Path, fmt: str | None = None) -> str:
    """The bag flavour of an export to ``out``: ``fmt`` when given, else from the suffix
    (``.bag`` -> "ros1", ``.mcap`` -> "ros2"); a :class:`UserError` for any other name."""
    if fmt is not None:
        return fmt
    by_suffix = {".bag": "ros1", ".mcap": "ros2"}
    if Path(out).suffix not in by_suffix:
        raise UserError(
            f"--out {out}: an export is a .mcap (ROS 2) or .bag (ROS 1) file; name it so "
            "or give --format"
        )
    return by_suffix[Path(out).suffix]


def export_run(run_dir: Path, out: Path, fmt: str = "ros2") -> dict[str, Any]:
    """Write the bag; returns {"counts": topic -> n, "first_ns": ..., "last_ns": ...}."""
    from graphnav import config as config_mod
    from graphnav.logs.runlog import read_meta

    run_dir, out = Path(run_dir), Path(out)
    if fmt not in ("ros1", "ros2"):
        raise UserError(f"--format {fmt!r}: expected ros1 or ros2")
    want = ".bag" if fmt == "ros1" else ".mcap"
    if out.suffix != want:
        raise UserError(f"--out {out}: a {fmt} export is a {want} file")
    if out.exists():
        raise UserError(f"--out {out}: exists already (an export never overwrites)")
    meta = read_meta(run_dir)
    cfg = config_mod.from_dict(meta["config"], source=str(run_dir / "meta.json"))
    origin_ns = int(meta.get("extra", {}).get("import", {}).get("time_origin_ns", 0))
    m = RosMessages(fmt)
    msgs = sorted(_messages(run_dir, m, cfg, origin_ns), key=lambda r: r[0])
    stream = heapq.merge(msgs, _camera_messages(run_dir, m, cfg, origin_ns), key=lambda r: r[0])
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.partial-", dir=out.parent or "."))
    summary: dict[str, Any] = {"counts": {}, "first_ns": {}, "last_ns": {}}
    try:
        if fmt == "ros1":
            from rosbags.rosbag1 import Writer as Writer1

            writer: Any = Writer1(tmp / out.name)
        else:
            from rosbags.rosbag2 import StoragePlugin
            from rosbags.rosbag2 import Writer as Writer2

            writer = Writer2(tmp / "bag", version=9, storage_plugin=StoragePlugin.MCAP)
        conns: dict[str, Any] = {}
        with writer:
            for n, topic, msgtype, msg in stream:
                if topic not in conns:
                    conns[topic] = writer.add_connection(topic, msgtype, typestore=m.ts)
                writer.write(conns[topic], n, m.serialize(msg, msgtype))
                summary["counts"][topic] = summary["counts"].get(topic, 0) + 1
                summary["first_ns"].setdefault(topic, n)
                summary["last_ns"][topic] = n
        if not conns:
            raise UserError(f"{run_dir}: nothing to export (no stream files)")
        produced = tmp / out.name if fmt == "ros1" else next((tmp / "bag").glob("*.mcap"))
        shutil.move(str(produced), str(out))
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return summary
