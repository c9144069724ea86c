"""The ROS 2 messages mapp publishes: their definitions, DDS names, type hashes and CDR.

geometry_msgs/msg/Twist and TwistStamped (velocity commands), nav_msgs/msg/Path (the plan).
The definitions are those of ROS 2 Jazzy (the type hashes depend on them).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable, Sequence

from common.ros2.cdr import CdrReader, CdrWriter
from common.ros2.type_hash import Field, type_hash

F = Field
DEFINITIONS: dict[str, tuple[Field, ...]] = {
    "builtin_interfaces/msg/Time": (F("sec", "int32"), F("nanosec", "uint32")),
    "std_msgs/msg/Header": (F("stamp", "builtin_interfaces/msg/Time"), F("frame_id", "string")),
    "geometry_msgs/msg/Vector3": (F("x", "float64"), F("y", "float64"), F("z", "float64")),
    "geometry_msgs/msg/Twist": (F("linear", "geometry_msgs/msg/Vector3"),
                                F("angular", "geometry_msgs/msg/Vector3")),
    "geometry_msgs/msg/TwistStamped": (F("header", "std_msgs/msg/Header"),
                                       F("twist", "geometry_msgs/msg/Twist")),
    "geometry_msgs/msg/Point": (F("x", "float64"), F("y", "float64"), F("z", "float64")),
    "geometry_msgs/msg/Quaternion": (F("x", "float64"), F("y", "float64"), F("z", "float64"),
                                     F("w", "float64")),
    "geometry_msgs/msg/Pose": (F("position", "geometry_msgs/msg/Point"),
                               F("orientation", "geometry_msgs/msg/Quaternion")),
    "geometry_msgs/msg/PoseStamped": (F("header", "std_msgs/msg/Header"),
                                      F("pose", "geometry_msgs/msg/Pose")),
    "nav_msgs/msg/Path": (F("header", "std_msgs/msg/Header"),
                          F("poses", "geometry_msgs/msg/PoseStamped", sequence=True)),
    "geometry_msgs/msg/PoseWithCovariance": (F("pose", "geometry_msgs/msg/Pose"),
                                             F("covariance", "float64", array=36)),
    "geometry_msgs/msg/TwistWithCovariance": (F("twist", "geometry_msgs/msg/Twist"),
                                              F("covariance", "float64", array=36)),
    "nav_msgs/msg/Odometry": (F("header", "std_msgs/msg/Header"), F("child_frame_id", "string"),
                              F("pose", "geometry_msgs/msg/PoseWithCovariance"),
                              F("twist", "geometry_msgs/msg/TwistWithCovariance")),
}


@dataclass(frozen=True)
class MessageType:
    name: str          # "geometry_msgs/msg/Twist"

    @property
    def dds_name(self) -> str:
        """What rmw_zenoh puts in key expressions: "geometry_msgs::msg::dds_::Twist_"."""
        package, kind, base = self.name.split("/")
        return f"{package}::{kind}::dds_::{base}_"

    @property
    def hash(self) -> str:
        return type_hash(self.name, DEFINITIONS)


TWIST = MessageType("geometry_msgs/msg/Twist")
TWIST_STAMPED = MessageType("geometry_msgs/msg/TwistStamped")
PATH = MessageType("nav_msgs/msg/Path")
ODOMETRY = MessageType("nav_msgs/msg/Odometry")


def _stamp(t: float) -> tuple[int, int]:
    sec = math.floor(t)
    nanosec = min(int(round((t - sec) * 1e9)), 999_999_999)
    return int(sec), nanosec


def _header(w: CdrWriter, t: float, frame_id: str) -> None:
    sec, nanosec = _stamp(t)
    w.int32(sec).uint32(nanosec).string(frame_id)


def _twist(w: CdrWriter, v: float, omega: float) -> None:
    for value in (v, 0.0, 0.0, 0.0, 0.0, omega):   # linear x, y, z; angular x, y, z
        w.float64(value)


def twist(v: float, omega: float) -> bytes:
    """A unicycle's command: linear.x = v (m/s), angular.z = omega (rad/s)."""
    w = CdrWriter()
    _twist(w, v, omega)
    return w.payload()


def twist_stamped(v: float, omega: float, t: float, frame_id: str = "") -> bytes:
    """The same with a header stamped at `t` (seconds since the epoch)."""
    w = CdrWriter()
    _header(w, t, frame_id)
    _twist(w, v, omega)
    return w.payload()


def path(poses: Iterable[Sequence[float]], t: float, frame_id: str = "map") -> bytes:
    """nav_msgs/Path of (x, y, heading) poses, every pose stamped like the path."""
    poses = list(poses)
    w = CdrWriter()
    _header(w, t, frame_id)
    w.sequence_length(len(poses))
    for x, y, heading in poses:
        _header(w, t, frame_id)
        for value in (x, y, 0.0, 0.0, 0.0, math.sin(heading / 2), math.cos(heading / 2)):
            w.float64(value)
    return w.payload()


def odometry_pose(payload: bytes) -> tuple[float, float, float, float]:
    """(x, y, yaw, stamp in s) of a nav_msgs/Odometry payload; CdrError if malformed."""
    r = CdrReader(payload)
    sec, nanosec = r.int32(), r.uint32()
    r.string()            # header.frame_id
    r.string()            # child_frame_id
    x, y, _z = r.float64(), r.float64(), r.float64()
    qx, qy, qz, qw = r.float64(), r.float64(), r.float64(), r.float64()
    yaw = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
    return x, y, yaw, sec + nanosec * 1e-9
