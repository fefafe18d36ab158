"""ROS 1 (.bag) and ROS 2 (sqlite3 .db3, MCAP, or a rosbag2 folder) bags -> run logs.

``rosbags.highlevel.AnyReader`` reads all of them without a ROS install. Each topic is
mapped to a role by its message type (:mod:`graphnav.io.topic_map`):

==============  ==========================================  ================================
role            message types                               becomes
==============  ==========================================  ================================
camera          sensor_msgs/Image (mono8, rgb8, bgr8,       camera frames (8-bit grey, PNG
                mono16), sensor_msgs/CompressedImage        in camera_images.zip)
camera_info     sensor_msgs/CameraInfo                      K, size (config), D (meta.json)
gyro            sensor_msgs/Imu                             GyroSample: angular_velocity.z
                                                            (or the map's gyro_axis)
encoder         nav_msgs/Odometry (twist), or               EncoderSample: v = twist.linear.x,
                sensor_msgs/JointState (wheel positions)    omega = twist.angular.z; or (2a),
                                                            (2b) from wheel positions
groundtruth     geometry_msgs/PoseStamped,                  GroundTruthSample (x, y, yaw; v,
                TransformStamped, nav_msgs/Odometry         omega from Odometry's twist)
command         geometry_msgs/TwistStamped, Twist           ControlCommand (evaluation ticks)
==============  ==========================================  ================================

Stamps are the messages' header stamps (``stamp = "header"``), or the bag's receive
(log) times with ``stamp = "receive"``; Twist has no header and always uses the
receive time.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from graphnav.core.errors import UserError
from graphnav.io.streams import RawLog, Stream
from graphnav.io.topic_map import ROLE_TYPES, TopicMap, auto_role, normalise_type, resolve_roles

__all__ = ["image_to_gray", "list_topics", "read_bag"]


def _reader_errors() -> tuple[type[BaseException], ...]:
    from rosbags.highlevel import AnyReaderError
    from rosbags.rosbag1 import ReaderError as Reader1Error
    from rosbags.rosbag2 import ReaderError as Reader2Error
    from rosbags.serde import SerdeError

    return (AnyReaderError, Reader1Error, Reader2Error, SerdeError, EOFError, OSError,
            ValueError, KeyError, IndexError, AssertionError)  # fmt: skip


def _open(source: Path):
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    if not source.exists():
        raise UserError(f"{source}: no such bag")
    # Bags without embedded definitions (ROS 2 sqlite3 of older distros): Humble types.
    return AnyReader([source], default_typestore=get_typestore(Stores.ROS2_HUMBLE))


def _format_of(source: Path) -> str:
    if source.suffix == ".bag":
        return "ros1"
    if source.suffix == ".mcap":
        return "ros2-mcap"
    if source.suffix == ".db3":
        return "ros2-sqlite3"
    if source.is_dir():
        storage = "mcap" if any(source.glob("*.mcap")) else "sqlite3"
        return f"ros2-{storage}"
    return "unknown"


def list_topics(source: Path, tmap: TopicMap) -> list[dict[str, Any]]:
    """Per topic: topic, type, count, rate_hz (mean, from receive times), role."""
    try:
        with _open(source) as reader:
            topics: dict[str, dict[str, Any]] = {}
            for conn in reader.connections:
                t = topics.setdefault(
                    conn.topic, {"topic": conn.topic, "type": normalise_type(conn.msgtype),
                                 "count": 0, "t0": math.inf, "t1": -math.inf}
                )  # fmt: skip
                t["count"] += conn.msgcount
            for conn, ts, _ in reader.messages():
                t = topics[conn.topic]
                t["t0"], t["t1"] = min(t["t0"], ts), max(t["t1"], ts)
    except UserError:
        raise
    except _reader_errors() as exc:
        raise UserError(f"{source}: cannot read the bag ({type(exc).__name__}: {exc})") from None
    mapped = {v: k for k, v in tmap.topics.items() if v}
    out = []
    for t in sorted(topics.values(), key=lambda r: r["topic"]):
        span = (t["t1"] - t["t0"]) / 1e9
        rate = (t["count"] - 1) / span if t["count"] > 1 and span > 0 else float("nan")
        role = mapped.get(t["topic"]) or (
            None
            if t["topic"] in mapped or _role_taken(t, tmap)
            else auto_role(t["topic"], t["type"])
        )
        out.append({"topic": t["topic"], "type": t["type"], "count": t["count"], "rate_hz": rate,
                    "role": role or "-"})  # fmt: skip
    return out


def _role_taken(t: dict[str, Any], tmap: TopicMap) -> bool:
    role = auto_role(t["topic"], t["type"])
    return role is not None and role in tmap.topics


def _stamp_ns(msg: Any, logtime_ns: int, use_header: bool) -> int:
    header = getattr(msg, "header", None)
    if use_header and header is not None:
        return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)
    return int(logtime_ns)


def _yaw(q: Any) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def image_to_gray(msg: Any, msgtype: str, where: str) -> np.ndarray:
    """8-bit grey (H, W) image of a sensor_msgs Image or CompressedImage."""
    if msgtype.endswith("CompressedImage"):
        img = cv2.imdecode(np.frombuffer(bytes(msg.data), np.uint8), cv2.IMREAD_GRAYSCALE)
        if img is None:
            raise UserError(f"{where}: CompressedImage ({msg.format!r}) could not be decoded")
        return img
    enc = msg.encoding.lower()
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    data = np.frombuffer(bytes(msg.data), np.uint8)
    if data.size < h * step:
        raise UserError(f"{where}: Image data has {data.size} bytes, expected {h * step}")
    rows = data[: h * step].reshape(h, step)
    if enc in ("mono8", "8uc1"):
        return rows[:, :w].copy()
    if enc in ("rgb8", "bgr8"):
        img = rows[:, : 3 * w].reshape(h, w, 3)
        return cv2.cvtColor(img, cv2.COLOR_RGB2GRAY if enc == "rgb8" else cv2.COLOR_BGR2GRAY)
    if enc in ("mono16", "16uc1"):
        dt = ">u2" if msg.is_bigendian else "<u2"
        img16 = rows[:, : 2 * w].copy().view(dt).reshape(h, w)
        return (img16 >> 8).astype(np.uint8)
    raise UserError(f"{where}: Image encoding {msg.encoding!r} not supported (mono8, rgb8, "
                    "bgr8, mono16)")  # fmt: skip


def _wheel_joint_indices(names: list[str], tmap: TopicMap, where: str) -> tuple[int, int]:
    g = tmap.encoder

    def find(wanted: str, hint: str) -> int:
        if wanted:
            if wanted not in names:
                raise UserError(f"{where}: joint {wanted!r} not in JointState names {names}")
            return names.index(wanted)
        for i, n in enumerate(names):
            if hint in n.lower():
                return i
        raise UserError(
            f"{where}: no JointState name contains {hint!r} ({names}); set "
            f"encoder.{hint}_joint in the --map file"
        )

    return find(g.left_joint, "left"), find(g.right_joint, "right")


def read_bag(source: Path, tmap: TopicMap, images) -> RawLog:
    """Read the mapped topics of a bag; camera frames go straight into ``images``
    (an :class:`graphnav.logs.images.ImageWriter`)."""
    source = Path(source)
    raw = RawLog(source=source, source_format=_format_of(source))
    use_header = tmap.stamp == "header"
    axis, sign = tmap.gyro_axis_index_sign
    try:
        with _open(source) as reader:
            types = {c.topic: c.msgtype for c in reader.connections}
            roles = resolve_roles(types, tmap, str(source))
            if not roles or set(roles) <= {"camera_info"}:
                raise UserError(
                    f"{source}: no mappable topic (types: "
                    f"{', '.join(sorted(set(map(normalise_type, types.values()))))}; "
                    f"mappable: {', '.join(sorted({t for v in ROLE_TYPES.values() for t in v}))})"
                )
            raw.mapping = {
                r: {"topic": t, "type": normalise_type(types[t])} for r, t in roles.items()
            }
            by_topic: dict[str, list[str]] = {}
            for role, topic in roles.items():
                by_topic.setdefault(topic, []).append(role)
            for role in ("gyro", "encoder", "groundtruth", "command"):
                if role in roles:
                    raw.streams[role] = Stream(role, roles[role])
            enc_type = normalise_type(types[roles["encoder"]]) if "encoder" in roles else ""
            raw.encoder_kind = "wheels" if enc_type.endswith("JointState") else "twist"
            raw.camera_source = roles.get("camera", "")
            conns = [c for c in reader.connections if c.topic in by_topic]
            joints: tuple[int, int] | None = None
            for conn, logtime, data in reader.messages(connections=conns):
                msgtype = normalise_type(conn.msgtype)
                msg = reader.deserialize(data, conn.msgtype)
                t_ns = _stamp_ns(msg, logtime, use_header)
                for role in by_topic[conn.topic]:
                    where = f"{source}: {conn.topic}"
                    if role == "gyro":
                        av = msg.angular_velocity
                        raw.streams[role].append(t_ns, omega_radps=sign * (av.x, av.y, av.z)[axis])
                    elif role == "encoder" and raw.encoder_kind == "twist":
                        tw = msg.twist.twist
                        raw.streams[role].append(t_ns, v_mps=tw.linear.x, omega_radps=tw.angular.z)
                    elif role == "encoder":
                        if joints is None:
                            joints = _wheel_joint_indices(list(msg.name), tmap, where)
                        pos = np.asarray(msg.position, dtype=float)
                        raw.streams[role].append(
                            t_ns, left_rad=pos[joints[0]], right_rad=pos[joints[1]]
                        )
                    elif role == "groundtruth":
                        raw.streams[role].append(t_ns, **_pose_columns(msg, msgtype))
                    elif role == "command":
                        tw = msg.twist if msgtype.endswith("TwistStamped") else msg
                        raw.streams[role].append(t_ns, v_mps=tw.linear.x, omega_radps=tw.angular.z)
                    elif role == "camera":
                        images.add(len(raw.camera_ns), image_to_gray(msg, msgtype, where))
                        raw.camera_ns.append(t_ns)
                    elif role == "camera_info" and raw.camera_info is None:
                        raw.camera_info = {
                            "topic": conn.topic,
                            "width": int(msg.width),
                            "height": int(msg.height),
                            # ROS 1 names the arrays K, D; ROS 2 k, d.
                            "K": [float(v) for v in getattr(msg, "k", getattr(msg, "K", []))],
                            "D": [float(v) for v in getattr(msg, "d", getattr(msg, "D", []))],
                            "distortion_model": str(msg.distortion_model),
                        }
    except UserError:
        raise
    except _reader_errors() as exc:
        raise UserError(f"{source}: cannot read the bag ({type(exc).__name__}: {exc})") from None
    if raw.camera_info and (
        raw.camera_info["distortion_model"] not in ("plumb_bob", "")
        or len(raw.camera_info["D"]) != 5
    ):
        raw.notes.append(
            f"{raw.camera_info['topic']}: distortion model "
            f"{raw.camera_info['distortion_model']!r} is not OpenCV's 5-coefficient "
            "radial-tangential (plumb_bob); its coefficients are recorded in meta.json and not used"
        )
    if raw.camera_ns and raw.camera_info is None:
        raw.notes.append(f"{raw.camera_source}: no CameraInfo; the config's intrinsics are used")
    return raw


def _pose_columns(msg: Any, msgtype: str) -> dict[str, float]:
    if msgtype.endswith("Odometry"):
        p, q = msg.pose.pose.position, msg.pose.pose.orientation
        tw = msg.twist.twist
        return {"x_m": p.x, "y_m": p.y, "theta_rad": _yaw(q), "v_mps": tw.linear.x,
                "omega_radps": tw.angular.z}  # fmt: skip
    if msgtype.endswith("TransformStamped"):
        p, q = msg.transform.translation, msg.transform.rotation
    else:
        p, q = msg.pose.position, msg.pose.orientation
    nan = float("nan")
    return {"x_m": p.x, "y_m": p.y, "theta_rad": _yaw(q), "v_mps": nan, "omega_radps": nan}
