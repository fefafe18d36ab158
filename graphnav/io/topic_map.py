"""The ``--map`` file of ``graphnav import`` and the rules that map topics to roles.

A map file is TOML: ``[topics]`` (role = topic for the roles camera, camera_info, gyro,
encoder, groundtruth, command, orientation, gps; a role left out is found by message
type, except orientation, which is imported only when mapped; ``""`` is not imported),
``[options]`` (``stamp`` "header" | "receive", ``time_origin`` "first" or seconds,
``groundtruth_frame`` "initial_pose" | "as_recorded", ``gyro_axis``), ``[imu]``
(``mount_rpy_rad``: the IMU frame in base_link, docs/design/import.md "Mount"),
``[encoder]`` (wheel_radius_m, axle_track_m, ticks_per_rev, left_joint, right_joint) and
``[config]`` (graphnav config overrides, dotted keys). An example and the roles' message
types: docs/guide/your_robot.md. A topic may fill two roles only when the map says so
(e.g. an Imu as gyro and orientation, or wheel odometry as encoder and reference).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from graphnav.core.errors import UserError, read_toml

__all__ = [
    "EncoderGeometry",
    "ROLES",
    "ROLE_TYPES",
    "TopicMap",
    "auto_role",
    "load_map",
    "normalise_type",
    "resolve_roles",
]

ROLES = ("camera", "camera_info", "gyro", "encoder", "groundtruth", "command", "orientation",
         "gps")  # fmt: skip

#: role -> message types it accepts (ROS 2 names; ROS 1 types are normalised to these).
ROLE_TYPES: dict[str, tuple[str, ...]] = {
    "camera": ("sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage"),
    "camera_info": ("sensor_msgs/msg/CameraInfo",),
    "gyro": ("sensor_msgs/msg/Imu",),
    "encoder": ("nav_msgs/msg/Odometry", "sensor_msgs/msg/JointState"),
    "groundtruth": (
        "geometry_msgs/msg/PoseStamped",
        "geometry_msgs/msg/TransformStamped",
        "nav_msgs/msg/Odometry",
    ),
    "command": ("geometry_msgs/msg/TwistStamped", "geometry_msgs/msg/Twist"),
    "orientation": (
        "sensor_msgs/msg/Imu",
        "geometry_msgs/msg/PoseStamped",
        "geometry_msgs/msg/PoseWithCovarianceStamped",
        "nav_msgs/msg/Odometry",
    ),
    "gps": ("sensor_msgs/msg/NavSatFix",),
}

# Topic-name hints that an Odometry topic is motion capture (ground truth), or the
# output of an estimator (never an input: robot_localization's /odometry/filtered,
# graphnav's own /graphnav/... export).
_TRUTH_HINTS = ("mocap", "vicon", "optitrack", "ground_truth", "groundtruth", "truth")
_OUTPUT_HINTS = ("filtered", "/graphnav/")
_AXES = {"x": 0, "y": 1, "z": 2}


@dataclass(frozen=True)
class EncoderGeometry:
    wheel_radius_m: float = 0.0
    axle_track_m: float = 0.0
    ticks_per_rev: int = 0
    left_joint: str = ""
    right_joint: str = ""


@dataclass(frozen=True)
class TopicMap:
    """A parsed map file (all fields optional)."""

    topics: dict[str, str] = field(default_factory=dict)
    stamp: str = "header"
    time_origin: str | float = "first"
    groundtruth_frame: str = "initial_pose"
    gyro_axis: str = "z"
    # The IMU frame in base_link, (roll, pitch, yaw) [rad], R = Rz(yaw) Ry(pitch) Rx(roll)
    # (REP-103, static_transform_publisher's --roll --pitch --yaw); None: not given.
    imu_mount_rpy_rad: tuple[float, float, float] | None = None
    encoder: EncoderGeometry = field(default_factory=EncoderGeometry)
    config: dict[str, Any] = field(default_factory=dict)
    source: str = "<default map>"

    @property
    def gyro_axis_index_sign(self) -> tuple[int, float]:
        """(index 0..2, sign) of the Imu angular-velocity component used as yaw rate."""
        a = self.gyro_axis
        return _AXES[a.lstrip("-")], (-1.0 if a.startswith("-") else 1.0)

    def as_dict(self) -> dict[str, Any]:
        """The map as recorded in meta.json."""
        return {
            "topics": dict(self.topics),
            "stamp": self.stamp,
            "time_origin": self.time_origin,
            "groundtruth_frame": self.groundtruth_frame,
            "gyro_axis": self.gyro_axis,
            "imu": {"mount_rpy_rad": list(self.imu_mount_rpy_rad)}
            if self.imu_mount_rpy_rad is not None
            else {},
            "encoder": dict(self.encoder.__dict__),
            "config": dict(self.config),
            "source": self.source,
        }


def normalise_type(msgtype: str) -> str:
    """ROS 1 ``pkg/Type`` -> ROS 2 ``pkg/msg/Type`` (rosbags' own names)."""
    parts = msgtype.split("/")
    return f"{parts[0]}/msg/{parts[1]}" if len(parts) == 2 else msgtype


def _bad(src: str, key: str, msg: str) -> UserError:
    return UserError(f"{src}: {key}: {msg}")


def load_map(path: str | Path | None) -> TopicMap:
    """Parse and validate a map file (None: the default, everything found by type)."""
    if path is None:
        return TopicMap()
    src = str(Path(path))
    table = read_toml(path, "map")
    unknown = set(table) - {"topics", "options", "imu", "encoder", "config"}
    if unknown:
        raise _bad(src, sorted(unknown)[0], "unknown section (expected topics, options, "
                   "imu, encoder, config)")  # fmt: skip
    topics = table.get("topics", {})
    for role, topic in topics.items():
        if role not in ROLES:
            raise _bad(src, f"topics.{role}", f"unknown role (expected one of {', '.join(ROLES)})")
        if not isinstance(topic, str):
            raise _bad(src, f"topics.{role}", f"expected a topic name string, got {topic!r}")
    opts = dict(table.get("options", {}))
    known_opts = {"stamp", "time_origin", "groundtruth_frame", "gyro_axis"}
    for k in opts:
        if k not in known_opts:
            raise _bad(src, f"options.{k}", f"unknown option (expected {', '.join(known_opts)})")
    stamp = opts.get("stamp", "header")
    if stamp not in ("header", "receive"):
        raise _bad(src, "options.stamp", f"expected 'header' or 'receive', got {stamp!r}")
    origin = opts.get("time_origin", "first")
    if not (origin == "first" or (isinstance(origin, int | float) and math.isfinite(origin))):
        raise _bad(src, "options.time_origin", f"expected 'first' or seconds, got {origin!r}")
    gt_frame = opts.get("groundtruth_frame", "initial_pose")
    if gt_frame not in ("initial_pose", "as_recorded"):
        raise _bad(
            src, "options.groundtruth_frame", f"expected 'initial_pose' or 'as_recorded', got "
            f"{gt_frame!r}"
        )  # fmt: skip
    axis = opts.get("gyro_axis", "z")
    if not isinstance(axis, str) or axis.lstrip("-") not in _AXES or axis.count("-") > 1:
        raise _bad(src, "options.gyro_axis", f"expected x, y, z, -x, -y or -z, got {axis!r}")
    mount = _imu_mount(src, dict(table.get("imu", {})))
    if mount is not None and axis != "z":
        raise _bad(src, "imu.mount_rpy_rad", f"give the mount or options.gyro_axis = {axis!r}, "
                   "not both (the mount rotates the angular velocity into base_link)")  # fmt: skip
    enc = dict(table.get("encoder", {}))
    fields = EncoderGeometry.__dataclass_fields__
    for k, v in enc.items():
        if k not in fields:
            raise _bad(src, f"encoder.{k}", f"unknown key (expected {', '.join(fields)})")
        if k.endswith("_joint"):
            if not isinstance(v, str):
                raise _bad(src, f"encoder.{k}", f"expected a joint name, got {v!r}")
        elif not isinstance(v, int | float) or not v > 0:
            raise _bad(src, f"encoder.{k}", f"must be a number > 0, got {v!r}")
    if "ticks_per_rev" in enc:
        enc["ticks_per_rev"] = int(enc["ticks_per_rev"])
    config = table.get("config", {})
    return TopicMap(
        topics=dict(topics),
        stamp=stamp,
        time_origin=origin if origin == "first" else float(origin),
        groundtruth_frame=gt_frame,
        gyro_axis=axis,
        imu_mount_rpy_rad=mount,
        encoder=EncoderGeometry(**enc),
        config=dict(config),
        source=src,
    )


def _imu_mount(src: str, imu: dict[str, Any]) -> tuple[float, float, float] | None:
    """``[imu] mount_rpy_rad`` as three finite floats (None when not given)."""
    for k in imu:
        if k != "mount_rpy_rad":
            raise _bad(src, f"imu.{k}", "unknown key (expected mount_rpy_rad)")
    if "mount_rpy_rad" not in imu:
        return None
    rpy = imu["mount_rpy_rad"]
    if (
        not isinstance(rpy, list)
        or len(rpy) != 3
        or not all(isinstance(a, int | float) and math.isfinite(a) for a in rpy)
    ):
        raise _bad(src, "imu.mount_rpy_rad", f"expected [roll, pitch, yaw] in rad, got {rpy!r}")
    return (float(rpy[0]), float(rpy[1]), float(rpy[2]))


def auto_role(topic: str, msgtype: str) -> str | None:
    """The role a topic of this type would fill without a map, or None. Never
    "orientation": an Imu is the gyro unless the map also names it the orientation
    source (its orientation is an estimate that the user chooses to import)."""
    t = normalise_type(msgtype)
    name = topic.lower()
    if any(h in name for h in _OUTPUT_HINTS):
        return None
    if t in ROLE_TYPES["camera"]:
        return "camera"
    if t in ROLE_TYPES["camera_info"]:
        return "camera_info"
    if t in ROLE_TYPES["gyro"]:
        return "gyro"
    if t == "nav_msgs/msg/Odometry":
        return "groundtruth" if any(h in name for h in _TRUTH_HINTS) else "encoder"
    if t in ROLE_TYPES["encoder"]:
        return "encoder"
    if t in ROLE_TYPES["groundtruth"]:
        return "groundtruth"
    if t in ROLE_TYPES["command"]:
        return "command"
    if t in ROLE_TYPES["gps"]:
        return "gps"
    return None


def resolve_roles(topic_types: dict[str, str], tmap: TopicMap, source: str) -> dict[str, str]:
    """role -> topic for the bag's topics (``topic_types``: topic -> message type).

    Mapped roles are checked (topic present, type accepted); the others are found by
    type; two candidates for one role stop with a line naming both and the map key.
    """
    out: dict[str, str] = {}
    for role, topic in tmap.topics.items():
        if topic == "":
            continue
        if topic not in topic_types:
            raise UserError(
                f"{tmap.source}: topics.{role} = {topic!r}: no such topic in {source} "
                f"(topics: {', '.join(sorted(topic_types))})"
            )
        t = normalise_type(topic_types[topic])
        if t not in ROLE_TYPES[role]:
            raise UserError(
                f"{tmap.source}: topics.{role} = {topic!r}: message type {t} cannot be the "
                f"{role} (expected {' or '.join(ROLE_TYPES[role])})"
            )
        out[role] = topic
    taken = set(out.values())
    candidates: dict[str, list[str]] = {}
    for topic, msgtype in sorted(topic_types.items()):
        role = auto_role(topic, msgtype)
        if role is None or role in tmap.topics or topic in taken:
            continue
        candidates.setdefault(role, []).append(topic)
    for role, topics in candidates.items():
        if len(topics) > 1:
            raise UserError(
                f"{source}: two topics could be the {role}: {topics[0]} and {topics[1]}; pick "
                f'one with {role} = "<topic>" under [topics] in a --map file'
            )
        out[role] = topics[0]
    return out
