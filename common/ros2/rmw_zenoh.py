"""ROS 2 topics on zenoh as rmw_zenoh (ros2/rmw_zenoh, rmw_zenoh_cpp) lays them out.

Matched against rmw_zenoh_cpp's sources of 2025 (liveliness_utils.cpp, rmw_publisher_data.cpp,
rmw_subscription_data.cpp, attachment_helpers.cpp, qos.cpp; zenoh 1.x): the layout of Jazzy
0.2.4 and later, Kilted, and Rolling since 0.6.0 (docs/ros2.md says what older ones differ in).

- data key expression: ``<domain>/<topic without the leading slash>/<DDS type>/<type hash>``,
  e.g. ``0/r1/cmd_vel/geometry_msgs::msg::dds_::Twist_/RIHS01_9c45...``;
- payload: the CDR message (encapsulation header included), no zenoh encoding;
- attachment of every sample (``zenoh::ext`` serialisation): int64 sequence number (from 1),
  int64 source timestamp (ns since the epoch), the 16-byte GID as a sequence (length byte 16
  then the bytes). rmw_zenoh drops a sample without it;
- liveliness tokens ``@ros2_lv/<domain>/<zid>/<node id>/<entity id>/<NN|MP|MS>/<enclave>/
  <namespace>/<node>[/<topic>/<type>/<hash>/<qos>]`` with every "/" inside a part written "%";
  the graph (``ros2 node list``, ``ros2 topic list``/``info``) is built from them; the QoS
  part is common.ros2.qos's;
- the GID is XXH3-128 of the entity's liveliness key, its low 64 bits then its high 64 bits,
  each little-endian (what rmw_zenoh's memcpy of the two halves gives on every platform ROS 2
  ships for);
- a transient-local publisher is zenoh-ext's advanced publisher with a cache of `depth`
  samples, publisher detection, and (reliable) sample-miss detection by a sporadic heartbeat
  every 0.5 s; a late transient-local subscriber (an advanced subscriber with history and
  late-publisher detection) fetches the cache. A volatile publisher is a plain one.
"""
from __future__ import annotations

import itertools
import time

import zenoh
from zenoh.ext import (CacheConfig, Int64, MissDetectionConfig, declare_advanced_publisher,
                       z_serialize)

from common.ros2 import qos as Q
from common.ros2.messages import MessageType
from common.ros2.names import check_node_name, mangle
from common.ros2.xxh3 import xxh3_128

ADMIN_SPACE = "@ros2_lv"
HEARTBEAT_S = 0.5   # rmw_zenoh's SAMPLE_MISS_DETECTION_HEARTBEAT_PERIOD (500 ms)


def data_key(domain: int, topic: str, msgtype: MessageType) -> str:
    return f"{domain}/{topic.strip('/')}/{msgtype.dds_name}/{msgtype.hash}"


def attachment(sequence_number: int, timestamp_ns: int, gid: bytes) -> bytes:
    return z_serialize((Int64(sequence_number), Int64(timestamp_ns), bytes(gid))).to_bytes()


def gid(liveliness_key: str) -> bytes:
    """rmw_zenoh's 16-byte GID of the entity whose liveliness key this is."""
    low, high = xxh3_128(liveliness_key.encode("utf-8"))
    return low.to_bytes(8, "little") + high.to_bytes(8, "little")


class Ros2Node:
    """A ROS 2 node as the graph sees it: its token, and publishers declared through it."""

    def __init__(self, session: zenoh.Session, name: str, *, domain: int = 0,
                 namespace: str = "/", enclave: str = "/"):
        self.session = session
        self.name = check_node_name(name)
        self.domain = int(domain)
        self.namespace = namespace
        self.enclave = enclave
        self.zid = str(session.info.zid())
        self._ids = itertools.count()
        self.node_id = next(self._ids)
        self.liveliness_key = self._token("NN", self.node_id)
        self._token_handle = session.liveliness().declare_token(self.liveliness_key)
        self.publishers: list[Ros2Publisher] = []

    def _token(self, kind: str, entity_id: int, topic_part: str = "") -> str:
        key = (f"{ADMIN_SPACE}/{self.domain}/{self.zid}/{self.node_id}/{entity_id}/{kind}/"
               f"{mangle(self.enclave)}/{mangle(self.namespace)}/{self.name}")
        return f"{key}/{topic_part}" if topic_part else key

    def _endpoint_token(self, kind: str, entity_id: int, topic: str, msgtype: MessageType,
                        qos: Q.QoS) -> str:
        return self._token(kind, entity_id, f"{mangle(topic)}/{mangle(msgtype.dds_name)}/"
                                            f"{msgtype.hash}/{qos.keyexpr()}")

    def publisher(self, topic: str, msgtype: MessageType,
                  qos: Q.QoS = Q.COMMANDS) -> "Ros2Publisher":
        pub = Ros2Publisher(self, topic, msgtype, next(self._ids), qos)
        self.publishers.append(pub)
        return pub

    def subscription(self, topic: str, msgtype: MessageType, callback,
                     qos: Q.QoS = Q.SENSOR_DATA) -> "Ros2Subscription":
        sub = Ros2Subscription(self, topic, msgtype, next(self._ids), callback, qos)
        self.publishers.append(sub)
        return sub

    def close(self) -> None:
        for entity in reversed(self.publishers):   # publishers and subscriptions
            entity.close()
        self.publishers.clear()
        if self._token_handle is not None:
            self._token_handle.undeclare()
            self._token_handle = None


def _declare_publisher(session: zenoh.Session, key: str, qos: Q.QoS):
    """A zenoh publisher with rmw_zenoh's options for `qos`."""
    reliable = qos.reliability == Q.RELIABLE
    options = dict(
        congestion_control=(zenoh.CongestionControl.BLOCK
                            if reliable and qos.history == Q.KEEP_ALL
                            else zenoh.CongestionControl.DROP),
        reliability=zenoh.Reliability.RELIABLE if reliable else zenoh.Reliability.BEST_EFFORT)
    if qos.durability != Q.TRANSIENT_LOCAL:
        return session.declare_publisher(key, **options)
    return declare_advanced_publisher(
        session, key, cache=CacheConfig(qos.depth), publisher_detection=True,
        sample_miss_detection=(MissDetectionConfig(heartbeat=None, sporadic_heartbeat=HEARTBEAT_S)
                               if reliable else None),
        **options)


class Ros2Publisher:
    def __init__(self, node: Ros2Node, topic: str, msgtype: MessageType, entity_id: int,
                 qos: Q.QoS = Q.COMMANDS):
        self.topic = topic
        self.msgtype = msgtype
        self.qos = qos
        self.key = data_key(node.domain, topic, msgtype)
        self.liveliness_key = node._endpoint_token("MP", entity_id, topic, msgtype, qos)
        self.gid = gid(self.liveliness_key)
        self.sequence_number = 0
        self._publisher = _declare_publisher(node.session, self.key, qos)
        self._token = node.session.liveliness().declare_token(self.liveliness_key)

    def put(self, payload: bytes) -> None:
        self.sequence_number += 1
        self._publisher.put(payload, attachment=attachment(self.sequence_number,
                                                           time.time_ns(), self.gid))

    def close(self) -> None:
        if self._token is not None:
            self._token.undeclare()
            self._publisher.undeclare()
            self._token = None


class Ros2Subscription:
    """A volatile subscription the graph sees (MS token); `callback(payload)` runs in zenoh's
    thread, so it must only store what it got."""

    def __init__(self, node: Ros2Node, topic: str, msgtype: MessageType, entity_id: int,
                 callback, qos: Q.QoS = Q.SENSOR_DATA):
        if qos.durability == Q.TRANSIENT_LOCAL:
            raise ValueError("transient-local subscriptions are not implemented")
        self.topic = topic
        self.key = data_key(node.domain, topic, msgtype)
        self.liveliness_key = node._endpoint_token("MS", entity_id, topic, msgtype, qos)
        self._subscriber = node.session.declare_subscriber(
            self.key, lambda sample: callback(sample.payload.to_bytes()))
        self._token = node.session.liveliness().declare_token(self.liveliness_key)

    def close(self) -> None:
        if self._token is not None:
            self._token.undeclare()
            self._subscriber.undeclare()
            self._token = None
