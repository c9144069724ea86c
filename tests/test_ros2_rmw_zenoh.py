"""What ROS 2 tools read from mapp's rmw_zenoh output, checked against rmw_zenoh's rules as the
tests restate them (rmw_zenoh_reference): GIDs, QoS in tokens, CDR of either byte order, and
the plan's cache for late subscribers."""
from __future__ import annotations

import math
import threading
import time
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from common.ros2 import messages, qos as Q
from common.ros2.cdr import CdrError
from common.ros2.rmw_zenoh import Ros2Node, data_key, gid
from common.ros2.xxh3 import xxh3_128
from common.wire.session import make_config, open_listening, open_session
from rmw_zenoh_reference import Entity, read_attachment, read_qos, transient_local_subscriber

rosbags = pytest.importorskip("rosbags.typesys", reason="rosbags decodes the messages in tests")
STORE = rosbags.get_typestore(rosbags.Stores.ROS2_JAZZY)

# xxHash's sanity check (cli/xsum_sanity_check.c, XSUM_XXH128_testdata, seed 0): XXH3_128bits of
# the first `len` bytes of its generated buffer, as (low64, high64); one length per code path
SANITY_VECTORS = {
    0: (0x6001C324468D497F, 0x99AA06D3014798D8), 1: (0xC44BDFF4074EECDB, 0xA6CD5E9392000F6A),
    6: (0x3E7039BDDA43CFC6, 0x082AFE0B8162D12A), 12: (0x061A192713F69AD9, 0x6E3EFD8FC7802B18),
    24: (0x1E7044D28B1B901D, 0x0CE966E4678D3761), 48: (0xF942219AED80F67B, 0xA002AC4E5478227E),
    81: (0x5E8BAFB9F95FB803, 0x4952F58181AB0042), 222: (0xF1AEBD597CEC6B3A, 0x337E09641B948717),
    403: (0xCDEB804D65C6DEA4, 0x1B6DE21E332DD73D), 512: (0x617E49599013CB6B, 0x18D2D110DCC9BCA1),
    2048: (0xDD59E2C3A5F038E0, 0xF736557FD47073A5), 2240: (0x6E73A90539CF2948, 0xCCB134FBFA7CE49D),
    2367: (0xCB37AEB9E5D361ED, 0xE89C0F6FF369B427),
}


def sanity_buffer(n: int) -> bytes:
    """xxHash's XSUM_fillTestBuffer: the top byte of successive PRIME32 * PRIME64^i."""
    out, gen = bytearray(), 2654435761
    for _ in range(n):
        out.append(gen >> 56)
        gen = (gen * 11400714785074694797) & (2 ** 64 - 1)
    return bytes(out)


@pytest.mark.parametrize("length", sorted(SANITY_VECTORS))
def test_xxh3_128_matches_the_reference_implementations_vectors(length):
    assert xxh3_128(sanity_buffer(length)) == SANITY_VECTORS[length]


# XXH3-128 of two tokens of rmw_zenoh's form, computed with the reference library (python
# xxhash 3.x / libxxhash 0.8), as the GID rmw_zenoh stores: low64 then high64, little-endian
TOKEN_GIDS = {
    "@ros2_lv/0/1f2e3d4c5b6a79880123456789abcdef/0/1/MP/%/%/mapp_tracker_4242/%tb3_0%cmd_vel/"
    "geometry_msgs::msg::dds_::Twist_/RIHS01_9c45bf16fe0983d80e3cfe750d6835843d265a9a6c46bd2e"
    "609fcddde6fb8d2a/::,10:,:,:,,": "2759a1425f9ce0bb13c4645ee4c5bdf9",
    "@ros2_lv/0/1f2e3d4c5b6a79880123456789abcdef/0/0/NN/%/%/mapp_tracker_4242":
        "f7e4e206d39faf609b55fd22c1e9896c",
}


@pytest.mark.parametrize("token", sorted(TOKEN_GIDS))
def test_gid_is_xxh3_128_of_the_liveliness_key(token):
    assert gid(token).hex() == TOKEN_GIDS[token] == Entity.parse(token).gid().hex()


@pytest.mark.parametrize("qos, token_part, meant", [
    (Q.COMMANDS, "::,10:,:,:,,", {"reliability": 1, "durability": 2, "history": 1, "depth": 10}),
    (Q.LATCHED, ":1:,1:,:,:,,", {"reliability": 1, "durability": 1, "history": 1, "depth": 1}),
    (Q.SENSOR_DATA, "2::,5:,:,:,,", {"reliability": 2, "durability": 2, "history": 1,
                                      "depth": 5}),
])
def test_qos_tokens_say_what_is_meant(qos, token_part, meant):
    """What rmw_zenoh's graph reads from each QoS mapp states (docs/ros2.md lists them):
    deadline, lifespan and lease infinite, liveliness automatic."""
    assert qos.keyexpr() == token_part
    r, d, h, depth, *times, liveliness, lease_s, lease_ns = read_qos(token_part)
    assert {"reliability": r, "durability": d, "history": h, "depth": depth} == meant
    assert liveliness == 1 and times == [9223372036, 854775807] * 2
    assert (lease_s, lease_ns) == (9223372036, 854775807)


duration = st.one_of(st.just(Q.INFINITE), st.tuples(st.integers(0, 10 ** 6),
                                                    st.integers(0, 999_999_999)))


@settings(max_examples=200, deadline=None)
@given(st.builds(Q.QoS, reliability=st.sampled_from([1, 2]), durability=st.sampled_from([1, 2]),
                 history=st.sampled_from([1, 2]), depth=st.integers(0, 1000),
                 deadline=duration, lifespan=duration, liveliness=st.sampled_from([1, 3]),
                 lease=duration))
def test_qos_encoding_is_canonical(qos):
    """rmw_zenoh re-encodes the QoS it reads before hashing the GID: mapp's text must be what
    it writes itself, or `ros2 topic info -v` shows another GID than the samples carry."""
    text = qos.keyexpr()
    values = read_qos(text)
    assert values == (qos.reliability, qos.durability, qos.history, qos.depth, *qos.deadline,
                      *qos.lifespan, qos.liveliness, *qos.lease)
    assert Q.QoS.from_keyexpr(text) == qos


def odometry(x, y, yaw, stamp, frame, child):
    T = STORE.types
    zero = T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)
    sec = math.floor(stamp)
    return T["nav_msgs/msg/Odometry"](
        header=T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](
            sec=sec, nanosec=min(int((stamp - sec) * 1e9), 999_999_999)), frame_id=frame),
        child_frame_id=child,
        pose=T["geometry_msgs/msg/PoseWithCovariance"](
            pose=T["geometry_msgs/msg/Pose"](
                position=T["geometry_msgs/msg/Point"](x=x, y=y, z=0.3),
                orientation=T["geometry_msgs/msg/Quaternion"](
                    x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))),
            covariance=np.arange(36, dtype=float)),
        twist=T["geometry_msgs/msg/TwistWithCovariance"](
            twist=T["geometry_msgs/msg/Twist"](linear=zero, angular=zero),
            covariance=np.zeros(36)))


finite = st.floats(-1e6, 1e6, allow_nan=False)


@settings(max_examples=100, deadline=None)
@given(x=finite, y=finite, yaw=st.floats(-3.1, 3.1), stamp=st.floats(0, 2e9),
       frame=st.text(max_size=12), child=st.text(max_size=12), little_endian=st.booleans(),
       options=st.binary(min_size=2, max_size=2))
def test_odometry_reader_takes_both_byte_orders_and_ignores_the_options(
        x, y, yaw, stamp, frame, child, little_endian, options):
    payload = bytearray(STORE.serialize_cdr(odometry(x, y, yaw, stamp, frame, child),
                                            "nav_msgs/msg/Odometry", little_endian=little_endian))
    assert payload[:2] == (b"\x00\x01" if little_endian else b"\x00\x00")
    payload[2:4] = options
    gx, gy, gyaw, gstamp = messages.odometry_pose(bytes(payload))
    assert (gx, gy) == (x, y)
    assert math.isclose(gyaw, yaw, abs_tol=1e-9)
    assert abs(gstamp - stamp) < 2e-9 * max(1.0, stamp)


@pytest.mark.parametrize("header", ["0002", "0003", "0006", "0007", "000a", "0101", "00"])
def test_odometry_reader_refuses_other_encapsulations(header):
    """Parameter lists and XCDR2 lay members out differently: refused, not misread."""
    body = bytes(STORE.serialize_cdr(odometry(1.0, 2.0, 0.5, 3.0, "odom", "base"),
                                     "nav_msgs/msg/Odometry"))[4:]
    with pytest.raises(CdrError, match="encapsulation"):
        messages.odometry_pose(bytes.fromhex(header) + (b"\x00\x00" + body
                                                          if len(header) == 4 else b""))


def test_a_late_ros2_subscriber_gets_the_plan_from_the_publishers_cache():
    """The tracker's plan publisher (Ros2Output, as in a run) publishes once; a ROS 2 node that
    joins afterwards with a transient-local subscription (rmw_zenoh's advanced subscriber)
    receives that very sample, attachment and all, from the publisher's cache."""
    from agent_worker.ros2_output import Ros2Output, Ros2Settings, plan_poses
    points = np.column_stack([np.linspace(0.4, 2.0, 50), np.full(50, 0.4)])
    robot = SimpleNamespace(id="r1", ros_namespace=None, start=(0.4, 0.4, 0.0))
    got, arrived = [], threading.Event()

    def on_sample(sample):
        got.append((sample.payload.to_bytes(), sample.attachment.to_bytes()))
        arrived.set()

    with open_listening() as (_router, endpoint), \
            open_session(make_config("client", connect=[endpoint])) as tracker_side:
        output = Ros2Output(tracker_side, Ros2Settings(), "mapp_tracker_test")
        try:
            output.attach(robot, SimpleNamespace(path=SimpleNamespace(points=points)),
                          SimpleNamespace(dt=0.05, time_scale=1.0))
            plan_pub = output.robots["r1"].plan
            time.sleep(0.5)   # the plan is gone from the wire when the viewer joins
            with open_session(make_config("client", connect=[endpoint])) as viewer:
                sub = transient_local_subscriber(
                    viewer, data_key(0, "/r1/plan", messages.PATH), on_sample, depth=5)
                assert arrived.wait(10), "no plan for the late subscriber"
                time.sleep(0.3)
                sub.undeclare()
        finally:
            output.close()
    assert len(got) == 1   # the one sample the tracker published, not a republication
    payload, att = got[0]
    seq, stamp_ns, sample_gid = read_attachment(att)
    assert seq == 1 and abs(stamp_ns / 1e9 - time.time()) < 60
    assert sample_gid == Entity.parse(plan_pub.liveliness_key).gid() == plan_pub.gid
    path = STORE.deserialize_cdr(payload, messages.PATH.name)
    assert path.header.frame_id == "map"
    assert [(p.pose.position.x, p.pose.position.y) for p in path.poses] == \
        [(x, y) for x, y, _ in plan_poses(points)]


def test_tokens_rebuild_to_themselves_as_rmw_zenohs_graph_reads_them():
    """Every token mapp declares reads back (Entity::make) to the same key, so the GID the
    graph derives is the GID in the samples."""
    with open_listening() as (router, endpoint):
        node = Ros2Node(router, "mapp_tracker_7", domain=5)
        try:
            entities = [node.publisher("/fleet/tb3/cmd_vel", messages.TWIST_STAMPED),
                        node.publisher("/fleet/tb3/plan", messages.PATH, Q.LATCHED),
                        node.subscription("/fleet/tb3/odom", messages.ODOMETRY, lambda p: None)]
            keys = [node.liveliness_key] + [e.liveliness_key for e in entities]
            for key in keys:
                assert Entity.parse(key).key() == key
            for pub in entities[:2]:
                assert Entity.parse(pub.liveliness_key).gid() == pub.gid
            parsed = Entity.parse(entities[1].liveliness_key)
            assert (parsed.domain, parsed.namespace, parsed.node, parsed.topic) == (
                5, "/", "mapp_tracker_7", "/fleet/tb3/plan")
            assert parsed.type_hash == messages.PATH.hash
        finally:
            node.close()
