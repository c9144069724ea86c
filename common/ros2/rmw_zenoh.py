"""ROS 2 topics on zenoh as rmw_zenoh (ros2/rmw_zenoh, rmw_zenoh_cpp) lays them out.

Matched against rmw_zenoh_cpp's sources of 2025 (liveliness_utils.cpp, rmw_publisher_data.cpp,
attachment_helpers.cpp; zenoh 1.x, the releases for Jazzy and later):

- data key expression: ``<domain>/<topic without the leading slash>/<DDS type>/<type hash>``,
  e.g. ``0/r1/cmd_vel/geometry_msgs::msg::dds_::Twist_/RIHS01_9c45...``;
- payload: the CDR message (encapsulation header included), no zenoh encoding;
- attachment of every sample (``zenoh::ext`` serialisation): int64 sequence number (from 1),
  int64 source timestamp (ns since the epoch), the 16-byte GID as a sequence (length byte 16
  then the bytes). rmw_zenoh drops a sample without it;
- liveliness tokens ``@ros2_lv/<domain>/<zid>/<node id>/<entity id>/<NN|MP|MS>/<enclave>/
  <namespace>/<node>[/<topic>/<type>/<hash>/<qos>]`` with every "/" inside a part written "%";
  the graph (``ros2 node list``, ``ros2 topic list``/``info``) is built from them. The QoS part
  leaves every field that has rmw's default value empty: ``::,:,:,:,,`` is reliable, volatile,
  keep last 10 - what mapp's publishers are.

rmw_zenoh derives the GID from an XXH3-128 hash of the liveliness key; here it is a BLAKE2b-128
hash of the same key: it only has to be unique and stable per publisher.
"""
from __future__ import annotations

import hashlib
import itertools
import time

import zenoh
from zenoh.ext import Int64, z_serialize

from common.ros2.messages import MessageType
from common.ros2.names import check_node_name, mangle

ADMIN_SPACE = "@ros2_lv"
DEFAULT_QOS = "::,:,:,:,,"


def data_key(domain: int, topic: str, msgtype: MessageType) -> str:
    return f"{domain}/{topic.strip('/')}/{msgtype.dds_name}/{msgtype.hash}"


def attachment(sequence_number: int, timestamp_ns: int, gid: bytes) -> bytes:
    return z_serialize((Int64(sequence_number), Int64(timestamp_ns), bytes(gid))).to_bytes()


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

    def publisher(self, topic: str, msgtype: MessageType) -> "Ros2Publisher":
        pub = Ros2Publisher(self, topic, msgtype, next(self._ids))
        self.publishers.append(pub)
        return pub

    def subscription(self, topic: str, msgtype: MessageType, callback) -> "Ros2Subscription":
        sub = Ros2Subscription(self, topic, msgtype, next(self._ids), callback)
        self.publishers.append(sub)
        return sub

    def close(self) -> None:
        for entity in reversed(self.publishers):   # publishers and subscriptions
            entity.close()
        self.publishers.clear()
        if self._token_handle is not None:
            self._token_handle.undeclare()
            self._token_handle = None


class Ros2Publisher:
    def __init__(self, node: Ros2Node, topic: str, msgtype: MessageType, entity_id: int):
        self.topic = topic
        self.msgtype = msgtype
        self.key = data_key(node.domain, topic, msgtype)
        self.liveliness_key = node._token(
            "MP", entity_id, f"{mangle(topic)}/{mangle(msgtype.dds_name)}/{msgtype.hash}/"
                             f"{DEFAULT_QOS}")
        self.gid = hashlib.blake2b(self.liveliness_key.encode(), digest_size=16).digest()
        self.sequence_number = 0
        self._publisher = node.session.declare_publisher(
            self.key, congestion_control=zenoh.CongestionControl.DROP,
            reliability=zenoh.Reliability.RELIABLE)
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
    """A subscription the graph sees (MS token); `callback(payload)` runs in zenoh's thread,
    so it must only store what it got."""

    def __init__(self, node: Ros2Node, topic: str, msgtype: MessageType, entity_id: int,
                 callback):
        self.topic = topic
        self.key = data_key(node.domain, topic, msgtype)
        self.liveliness_key = node._token(
            "MS", entity_id, f"{mangle(topic)}/{mangle(msgtype.dds_name)}/{msgtype.hash}/"
                             f"{DEFAULT_QOS}")
        self._subscriber = node.session.declare_subscriber(
            self.key, lambda sample: callback(sample.payload.to_bytes()))
        self._token = node.session.liveliness().declare_token(self.liveliness_key)

    def close(self) -> None:
        if self._token is not None:
            self._token.undeclare()
            self._subscriber.undeclare()
            self._token = None
