"""rmw_zenoh's side of the wire, restated for the tests from rmw_zenoh_cpp's sources (2025):
how its graph reads a liveliness token (liveliness_utils.cpp Entity::make and keyexpr_to_qos,
qos.cpp's defaults), how it derives a GID, what its attachment looks like, and how a ROS 2
node with rmw_zenoh subscribes and publishes. Written apart from common.ros2 on purpose: the
tests compare mapp's output with these rules, not with mapp's own code."""
from __future__ import annotations

import math
import queue
import struct
import threading
import time
from dataclasses import dataclass

import numpy as np
import zenoh
from zenoh.ext import HistoryConfig, RecoveryConfig, declare_advanced_subscriber

from common.ros2.xxh3 import xxh3_128   # checked against xxHash's own vectors in the tests

# qos.cpp: reliable (1), volatile (2), keep last (1) 42, deadline / lifespan / lease infinite,
# liveliness automatic (1), in the token's field order
INF_S, INF_NS = 9223372036, 854775807
DEFAULTS = (1, 2, 1, 42, INF_S, INF_NS, INF_S, INF_NS, 1, INF_S, INF_NS)
# how keyexpr_to_qos groups the fields: reliability, durability, history+depth, deadline,
# lifespan, liveliness+lease
GROUPS = (1, 1, 2, 2, 2, 3)


def read_qos(text: str) -> tuple[int, ...]:
    """The 11 QoS numbers a token states, empty fields taking rmw_zenoh's defaults."""
    groups = text.split(":")
    assert len(groups) >= 6, text
    fields: list[str] = []
    for group, size in zip(groups, GROUPS):
        parts = group.split(",")
        assert len(parts) >= size, text
        fields += parts[:size]
    return tuple(int(f) if f else d for f, d in zip(fields, DEFAULTS))


def write_qos(values: tuple[int, ...]) -> str:
    """qos_to_keyexpr: every default left empty."""
    f = ["" if v == d else str(v) for v, d in zip(values, DEFAULTS)]
    return (f"{f[0]}:{f[1]}:{f[2]},{f[3]}:{f[4]},{f[5]}:{f[6]},{f[7]}:"
            f"{f[8]},{f[9]},{f[10]}")


@dataclass
class Entity:
    domain: int
    zid: str
    node_id: str
    entity_id: str
    kind: str
    enclave: str
    namespace: str
    node: str
    topic: str | None = None
    type_name: str | None = None
    type_hash: str | None = None
    qos: tuple[int, ...] | None = None

    @classmethod
    def parse(cls, key: str) -> "Entity":
        """Entity::make(keyexpr): what the graph learns from a token (asserts it is valid)."""
        parts = key.split("/")
        assert parts[0] == "@ros2_lv" and len(parts) >= 9 and all(parts), key
        assert parts[5] in ("NN", "MP", "MS", "SS", "SC"), key
        demangle = lambda s: s.replace("%", "/")   # noqa: E731
        e = cls(int(parts[1]), parts[2], parts[3], parts[4], parts[5], demangle(parts[6]),
                demangle(parts[7]), demangle(parts[8]))
        if e.kind != "NN":
            assert len(parts) >= 13, key
            e.topic, e.type_name, e.type_hash = (demangle(p) for p in parts[9:12])
            e.qos = read_qos(parts[12])
        return e

    def key(self) -> str:
        """The liveliness key the graph rebuilds from what it read (Entity's constructor)."""
        mangle = lambda s: s.replace("/", "%")   # noqa: E731
        parts = ["@ros2_lv", str(self.domain), self.zid, self.node_id, self.entity_id, self.kind,
                 mangle(self.enclave), mangle(self.namespace), mangle(self.node)]
        if self.kind != "NN":
            parts += [mangle(self.topic), mangle(self.type_name), mangle(self.type_hash),
                      write_qos(self.qos)]
        return "/".join(parts)

    def gid(self) -> bytes:
        """The GID `ros2 topic info -v` shows: XXH3-128 of the rebuilt key, low half first."""
        low, high = xxh3_128(self.key().encode())
        return struct.pack("<QQ", low, high)


def attachment(seq: int, stamp_ns: int, gid: bytes) -> bytes:
    """AttachmentData::serialize_to_zbytes: int64, int64, then 16 bytes as a sequence."""
    return struct.pack("<qqB", seq, stamp_ns, 16) + gid


def read_attachment(raw: bytes) -> tuple[int, int, bytes]:
    assert len(raw) == 33 and raw[16] == 16, raw.hex()
    seq, stamp = struct.unpack_from("<qq", raw)
    return seq, stamp, raw[17:]


def transient_local_subscriber(session, key: str, callback, depth: int):
    """How rmw_zenoh subscribes with durability transient local (rmw_subscription_data.cpp):
    an advanced subscriber asking the publishers' caches for history, detecting late
    publishers, recovering missed samples from heartbeats."""
    return declare_advanced_subscriber(
        session, key, callback,
        history=HistoryConfig(detect_late_publishers=True, max_samples=depth),
        recovery=RecoveryConfig(periodic_queries=None, heartbeat=True),
        subscriber_detection=True)


# Jazzy's type hashes, as `ros2 topic info -v` prints them
TWIST_HASH = "RIHS01_9c45bf16fe0983d80e3cfe750d6835843d265a9a6c46bd2e609fcddde6fb8d2a"
ODOMETRY_HASH = "RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0"


class Ros2Robot:
    """A ROS 2 unicycle on rmw_zenoh, as a test double: subscribes to `<ns>/cmd_vel` and
    integrates every command over one command period, turning YAW_BIAS faster than told (a
    wheel slips), and publishes `<ns>/odom` as an rmw_zenoh publisher does (its node and
    publisher tokens with rmw_zenoh's default QoS, its GID, the 33-byte attachment), the
    Odometry serialised by rosbags in the byte order given (big-endian with option bytes set,
    as no ROS 2 mapp knows sends, to show the reader takes it) in an odometry frame of its own,
    rotated and shifted against the scenario's."""

    ODOM_FRAME = (5.0, -3.0, 1.2)   # where the odometry frame puts the robot's start pose
    YAW_BIAS = 0.15                 # rad/s

    def __init__(self, session, namespace: str, period: float, store, little_endian=True):
        self.store, self.little_endian, self.period = store, little_endian, period
        self.pose = list(self.ODOM_FRAME)
        self.commands: queue.Queue = queue.Queue()
        self.command_attachments: list[bytes | None] = []
        zid = str(session.info.zid())
        node = f"@ros2_lv/0/{zid}/0/0/NN/%/%/fake_robot"
        self.odom_token = (f"{node.replace('/0/0/NN/', '/0/1/MP/')}/%{namespace}%odom/"
                           f"nav_msgs::msg::dds_::Odometry_/{ODOMETRY_HASH}/::,:,:,:,,")
        self.gid = Entity.parse(self.odom_token).gid()
        self.seq = 0
        self.tokens = [session.liveliness().declare_token(k) for k in (node, self.odom_token)]
        self.odom = session.declare_publisher(
            f"0/{namespace}/odom/nav_msgs::msg::dds_::Odometry_/{ODOMETRY_HASH}",
            congestion_control=zenoh.CongestionControl.DROP,
            reliability=zenoh.Reliability.RELIABLE)
        self.sub = session.declare_subscriber(
            f"0/{namespace}/cmd_vel/geometry_msgs::msg::dds_::Twist_/{TWIST_HASH}",
            self._on_command)
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run)
        self.thread.start()

    def _on_command(self, sample) -> None:   # zenoh's thread: store only
        self.command_attachments.append(sample.attachment.to_bytes() if sample.attachment
                                        else None)
        self.commands.put(sample.payload.to_bytes())

    def _run(self) -> None:
        while not self.stop.is_set():
            try:
                payload = self.commands.get(timeout=0.02)
            except queue.Empty:
                self._publish()   # idle: odometry at about 50 Hz
                continue
            t = self.store.deserialize_cdr(payload, "geometry_msgs/msg/Twist")
            x, y, yaw = self.pose
            v, w = t.linear.x, t.angular.z + (self.YAW_BIAS if t.linear.x else 0.0)
            self.pose = [x + v * math.cos(yaw) * self.period, y + v * math.sin(yaw) * self.period,
                         yaw + w * self.period]
            self._publish()

    def _publish(self) -> None:
        T = self.store.types
        x, y, yaw = self.pose
        zero = T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)
        msg = T["nav_msgs/msg/Odometry"](
            header=T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](
                sec=1, nanosec=0), frame_id="odom"),
            child_frame_id="base_link",
            pose=T["geometry_msgs/msg/PoseWithCovariance"](
                pose=T["geometry_msgs/msg/Pose"](
                    position=T["geometry_msgs/msg/Point"](x=x, y=y, z=0.0),
                    orientation=T["geometry_msgs/msg/Quaternion"](
                        x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))),
                covariance=np.zeros(36)),
            twist=T["geometry_msgs/msg/TwistWithCovariance"](
                twist=T["geometry_msgs/msg/Twist"](linear=zero, angular=zero),
                covariance=np.zeros(36)))
        payload = bytearray(self.store.serialize_cdr(msg, "nav_msgs/msg/Odometry",
                                                     little_endian=self.little_endian))
        if not self.little_endian:
            payload[2:4] = b"\x00\x03"
        self.seq += 1
        self.odom.put(bytes(payload), attachment=attachment(self.seq, time.time_ns(), self.gid))

    def in_scenario_frame(self, start) -> tuple[float, float]:
        ox, oy, oyaw = self.ODOM_FRAME
        dx, dy = self.pose[0] - ox, self.pose[1] - oy
        rx = math.cos(oyaw) * dx + math.sin(oyaw) * dy
        ry = -math.sin(oyaw) * dx + math.cos(oyaw) * dy
        sx, sy, syaw = start
        return (sx + math.cos(syaw) * rx - math.sin(syaw) * ry,
                sy + math.sin(syaw) * rx + math.cos(syaw) * ry)

    def close(self) -> None:
        self.stop.set()
        self.thread.join(timeout=5)
        self.sub.undeclare()
        self.odom.undeclare()
        for token in self.tokens:
            token.undeclare()
