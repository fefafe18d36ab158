"""ROS 1 (.bag) and ROS 2 (sqlite3 .db3, MCAP, rosbag2 folder) bags -> run logs, read
by ``rosbags.highlevel.AnyReader`` (no ROS install). Roles (:mod:`graphnav.io.topic_map`;
the full table: docs/design/import.md "Roles"):

===========  ==========================================  ================================
role         message types                               becomes
===========  ==========================================  ================================
camera       sensor_msgs/Image, CompressedImage          frames (8-bit grey, PNG archive)
camera_info  sensor_msgs/CameraInfo                      K, size (config), D (meta.json)
gyro         sensor_msgs/Imu                             GyroSample (base_link z, variance)
encoder      nav_msgs/Odometry (twist), JointState       EncoderSample (twist, variances;
                                                         or (2a), (2b) from wheel angles)
groundtruth  PoseStamped, TransformStamped, Odometry     GroundTruthSample
command      geometry_msgs/TwistStamped, Twist           ControlCommand (evaluation ticks)
orientation  sensor_msgs/Imu, PoseStamped,               OrientationSample (base_link)
             PoseWithCovarianceStamped, Odometry (pose)
gps          sensor_msgs/NavSatFix                       PositionFixSample (local ENU)
===========  ==========================================  ================================

Stamps: header stamps (``stamp = "header"``) or receive times (``"receive"``; Twist
always). Covariances, quaternions and fixes are checked per message
(:mod:`graphnav.io.ros_fields`): what is not imported as given is counted and said in
one line per stream and outcome.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from graphnav.core.errors import UserError
from graphnav.io.gps import NO_FIX
from graphnav.io.ros_fields import (
    QUATERNION_NORM_TOLERANCE,
    Covariance,
    FieldLedger,
    classify_covariance,
    matrix_from_rpy,
    quaternion_matrix,
    rpy_from_matrix,
    variance_along,
)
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
    mapped: dict[str, str] = {}
    for role, topic in tmap.topics.items():
        if topic:
            mapped[topic] = f"{mapped[topic]}+{role}" if topic in mapped else role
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
    fields = _FieldReader(tmap)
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
            for role in ("gyro", "encoder", "groundtruth", "command", "orientation", "gps"):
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
                    if role in ("gyro", "orientation", "gps") or (
                        role == "encoder" and raw.encoder_kind == "twist"
                    ):
                        cols = fields.read(role, msg, msgtype, t_ns)
                        if cols is not None:
                            raw.streams[role].append(t_ns, **cols)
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
                        raw.camera_info = _camera_info(conn.topic, msg)
    except UserError:
        raise
    except _reader_errors() as exc:
        raise UserError(f"{source}: cannot read the bag ({type(exc).__name__}: {exc})") from None
    raw.notes += fields.ledger.notes({r: s.source for r, s in raw.streams.items()})
    raw.field_counts = fields.summary()
    raw.notes += _camera_notes(raw)
    return raw


def _camera_info(topic: str, msg: Any) -> dict[str, Any]:
    return {
        "topic": topic,
        "width": int(msg.width),
        "height": int(msg.height),
        # ROS 1 names the arrays K, D; ROS 2 k, d.
        "K": [float(v) for v in getattr(msg, "k", getattr(msg, "K", []))],
        "D": [float(v) for v in getattr(msg, "d", getattr(msg, "D", []))],
        "distortion_model": str(msg.distortion_model),
    }


def _camera_notes(raw: RawLog) -> list[str]:
    notes = []
    ci = raw.camera_info
    if ci and (ci["distortion_model"] not in ("plumb_bob", "") or len(ci["D"]) != 5):
        notes.append(
            f"{ci['topic']}: distortion model {ci['distortion_model']!r} is not OpenCV's "
            "5-coefficient radial-tangential (plumb_bob); its coefficients are recorded in "
            "meta.json and not used"
        )
    if raw.camera_ns and ci is None:
        notes.append(f"{raw.camera_source}: no CameraInfo; the config's intrinsics are used")
    return notes


_NAN = float("nan")
_NOT_UNIT = f"quaternion not unit (||q| - 1| > {QUATERNION_NORM_TOLERANCE:g})"
# What graphnav does with a message whose covariance is not given (one wording each).
_OUTCOME = {
    Covariance.NOT_PROVIDED: "the field is not provided: sample not imported (not fused)",
    Covariance.UNKNOWN: "variance unknown: NaN in the log, the config's figure applies",
    Covariance.BAD: "bad covariance: NaN in the log, the config's figure applies",
}
_WHAT = {
    Covariance.NOT_PROVIDED: "covariance[0] = -1",
    Covariance.UNKNOWN: "covariance all zeros (or a zero variance)",
    Covariance.BAD: "covariance with a NaN, negative or infinite variance",
}


class _FieldReader:
    """The gyro, twist, orientation and fix fields of one message, checked; the
    outcomes counted in ``ledger`` (module docstring)."""

    def __init__(self, tmap: TopicMap) -> None:
        self.ledger = FieldLedger()
        mount = tmap.imu_mount_rpy_rad
        self.R_base_imu = matrix_from_rpy(*mount) if mount is not None else None
        axis, sign = tmap.gyro_axis_index_sign
        # The row taking an Imu angular velocity to base_link's z (yaw rate).
        row = np.zeros(3)
        row[axis] = sign
        self.yaw_row = self.R_base_imu[2] if self.R_base_imu is not None else row
        self.fix_status: dict[int, int] = {}
        self.fix_cov_types: dict[int, int] = {}

    def read(self, role: str, msg: Any, msgtype: str, t_ns: int) -> dict[str, float] | None:
        """The stream columns of ``msg`` for ``role``, or None when it is refused."""
        i = self.ledger.seen(role)
        if role == "gyro":
            return self._gyro(msg, i, t_ns)
        if role == "encoder":
            return self._twist(msg, i, t_ns)
        if role == "orientation":
            return self._orientation(msg, msgtype, i, t_ns)
        return self._fix(msg, i, t_ns)

    def _variance(self, role: str, field: str, outcome: Covariance, i: int, t_ns: int) -> bool:
        """Count a covariance that is not GIVEN; True when the sample is kept."""
        if outcome is not Covariance.GIVEN:
            self.ledger.add(role, f"{field} {_WHAT[outcome]}", _OUTCOME[outcome], i, t_ns)
        return outcome is not Covariance.NOT_PROVIDED

    def _gyro(self, msg: Any, i: int, t_ns: int) -> dict[str, float] | None:
        cov = msg.angular_velocity_covariance
        # The variance of the yaw rate: the sensor-frame covariance along yaw_row.
        used = [int(j) for j in np.flatnonzero(np.abs(self.yaw_row) > 1e-9)]
        outcome = classify_covariance(cov, 3, used)
        if not self._variance("gyro", "angular_velocity", outcome, i, t_ns):
            return None
        av = msg.angular_velocity
        var = variance_along(cov, self.yaw_row) if outcome is Covariance.GIVEN else _NAN
        w = float(self.yaw_row @ np.array([av.x, av.y, av.z]))
        return {"omega_radps": w, "omega_var_rad2ps2": var}

    def _twist(self, msg: Any, i: int, t_ns: int) -> dict[str, float] | None:
        cov = msg.twist.covariance  # 6x6 (vx, vy, vz, wx, wy, wz) in child_frame_id
        outcome = classify_covariance(cov, 6, (0, 5))
        if not self._variance("encoder", "twist", outcome, i, t_ns):
            return None
        tw = msg.twist.twist
        given = outcome is Covariance.GIVEN
        return {"v_mps": tw.linear.x, "omega_radps": tw.angular.z,
                "v_var_m2ps2": float(cov[0]) if given else _NAN,
                "omega_var_rad2ps2": float(cov[35]) if given else _NAN}  # fmt: skip

    def _orientation(self, msg: Any, msgtype: str, i: int, t_ns: int) -> dict[str, float] | None:
        is_imu = msgtype.endswith("Imu")
        if is_imu:
            q, cov, n, k = msg.orientation, msg.orientation_covariance, 3, 2
        elif msgtype.endswith("PoseStamped") and not msgtype.endswith("CovarianceStamped"):
            q, cov, n, k = msg.pose.orientation, None, 6, 5
        else:  # PoseWithCovarianceStamped, Odometry: pose.pose, 6x6 (x y z roll pitch yaw)
            q, cov, n, k = msg.pose.pose.orientation, msg.pose.covariance, 6, 5
        if cov is None:
            outcome = Covariance.UNKNOWN
            self.ledger.add("orientation", "PoseStamped (no covariance)", _OUTCOME[outcome], i,
                            t_ns)  # fmt: skip
        else:
            outcome = classify_covariance(cov, n, (k,))
            if not self._variance("orientation", "orientation", outcome, i, t_ns):
                return None
        R, norm = quaternion_matrix(q.x, q.y, q.z, q.w)
        if R is None:
            self.ledger.add("orientation", _NOT_UNIT, "sample not imported", i, t_ns)
            return None
        if is_imu and self.R_base_imu is not None:
            R = R @ self.R_base_imu.T  # R_world_base = R_world_imu R_imu_base
        roll, pitch, yaw = rpy_from_matrix(R)
        # Yaw variance: the covariance's yaw element (RPY about fixed axes, as
        # robot_localization reads it; a mount's yaw leaves it unchanged).
        var = float(cov[n * k + k]) if outcome is Covariance.GIVEN else _NAN
        return {"yaw_rad": yaw, "roll_rad": roll, "pitch_rad": pitch, "yaw_var_rad2": var}

    def _fix(self, msg: Any, i: int, t_ns: int) -> dict[str, float] | None:
        status = int(msg.status.status)
        self.fix_status[status] = self.fix_status.get(status, 0) + 1
        if status <= NO_FIX:
            self.ledger.add("gps", "status -1 (no fix)", "not used as truth", i, t_ns)
            return None
        if not (math.isfinite(msg.latitude) and math.isfinite(msg.longitude)):
            self.ledger.add("gps", "latitude or longitude not finite", "not used as truth", i,
                            t_ns)  # fmt: skip
            return None
        ctype = int(msg.position_covariance_type)
        self.fix_cov_types[ctype] = self.fix_cov_types.get(ctype, 0) + 1
        cov = msg.position_covariance  # ENU at the fix
        if ctype == 0:
            outcome = Covariance.UNKNOWN
            self.ledger.add("gps", "position_covariance_type 0 (unknown)", _OUTCOME[outcome], i,
                            t_ns)  # fmt: skip
        else:
            outcome = classify_covariance(cov, 3, (0, 1))
            if outcome is Covariance.NOT_PROVIDED:  # a fix without its covariance: kept
                self.ledger.add("gps", "position_covariance[0] = -1", "variances NaN, fix kept",
                                i, t_ns)  # fmt: skip
            else:
                self._variance("gps", "position", outcome, i, t_ns)
        given = outcome is Covariance.GIVEN
        return {"lat_deg": msg.latitude, "lon_deg": msg.longitude, "alt_m": msg.altitude,
                "status": status, "var_x_m2": float(cov[0]) if given else _NAN,
                "var_y_m2": float(cov[4]) if given else _NAN}  # fmt: skip

    def summary(self) -> dict[str, Any]:
        """Counts for meta.json: messages per stream, fix statuses, covariance types."""
        out: dict[str, Any] = {"messages": dict(self.ledger.totals)}
        if self.fix_status:
            out["gps_status"] = {str(k): v for k, v in sorted(self.fix_status.items())}
            out["gps_covariance_type"] = {str(k): v for k, v in sorted(self.fix_cov_types.items())}
        return out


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
