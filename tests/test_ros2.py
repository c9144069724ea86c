"""ROS 2 output over rmw_zenoh: messages, type hashes, key expressions, and tracked runs seen
by ROS 2 subscribers and driving a ROS 2 robot (tests/rmw_zenoh_reference.py)."""
from __future__ import annotations

import collections
import json
import math
import os
import signal
import time

import pytest
import zenoh
from zenoh.ext import Int64, UInt8, z_deserialize

from common.ros2 import messages
from common.ros2.names import RosNameError, check_namespace
from common.ros2.rmw_zenoh import Ros2Node, attachment, data_key
from common.world.scenario import ScenarioError, load_scenario
from common.wire.session import make_config, open_listening, open_session
from helpers import mapp, processes_with, read_json, start_mapp, stop_processes, wait_for
from rmw_zenoh_reference import (ODOMETRY_HASH, Entity, Ros2Robot, read_attachment,
                                 transient_local_subscriber)

rosbags = pytest.importorskip("rosbags.typesys", reason="rosbags decodes the messages in tests")
STORE = rosbags.get_typestore(rosbags.Stores.ROS2_JAZZY)

# RIHS01 hashes of ROS 2 Jazzy, as `ros2 topic info -v` prints them (and rmw_zenoh's keys show).
PUBLISHED = {
    "geometry_msgs/msg/Twist":
        "RIHS01_9c45bf16fe0983d80e3cfe750d6835843d265a9a6c46bd2e609fcddde6fb8d2a",
    "geometry_msgs/msg/TwistStamped":
        "RIHS01_5f0fcd4f81d5d06ad9b4c4c63e3ea51b82d6ae4d0558f1d475229b1121db6f64",
    "nav_msgs/msg/Path":
        "RIHS01_1957a5bb3cee5da65c4e52e52b65a93df227efce4c20f8458b36e73066ca334b",
}


@pytest.mark.parametrize("msgtype", [messages.TWIST, messages.TWIST_STAMPED, messages.PATH])
def test_type_hashes_are_the_published_ones(msgtype):
    assert msgtype.hash == PUBLISHED[msgtype.name] == STORE.hash_rihs01(msgtype.name)


def test_payloads_are_the_cdr_rosbags_writes_and_reads():
    payload = messages.twist(0.25, -0.5)
    assert payload[:4] == b"\x00\x01\x00\x00" and len(payload) == 4 + 6 * 8
    msg = STORE.deserialize_cdr(payload, "geometry_msgs/msg/Twist")
    assert (msg.linear.x, msg.linear.y, msg.angular.z) == (0.25, 0.0, -0.5)
    assert bytes(STORE.serialize_cdr(msg, "geometry_msgs/msg/Twist")) == payload
    # a diff-drive robot's reversed drive goes out as a negative linear speed, as sent
    back = STORE.deserialize_cdr(messages.twist(-0.08, 0.0), "geometry_msgs/msg/Twist")
    assert (back.linear.x, back.angular.z) == (-0.08, 0.0)

    payload = messages.twist_stamped(0.1, 0.2, 1700000000.25, "base_link")
    msg = STORE.deserialize_cdr(payload, "geometry_msgs/msg/TwistStamped")
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (1700000000, 250000000)
    assert msg.header.frame_id == "base_link" and msg.twist.angular.z == 0.2
    assert bytes(STORE.serialize_cdr(msg, "geometry_msgs/msg/TwistStamped")) == payload

    payload = messages.path([(0.0, 1.0, 0.0), (2.0, 3.0, math.pi / 2)], 12.5)
    msg = STORE.deserialize_cdr(payload, "nav_msgs/msg/Path")
    assert msg.header.frame_id == "map" and len(msg.poses) == 2
    q = msg.poses[1].pose.orientation
    assert (msg.poses[1].pose.position.x, q.z, q.w) == pytest.approx(
        (2.0, math.sin(math.pi / 4), math.cos(math.pi / 4)))
    assert bytes(STORE.serialize_cdr(msg, "nav_msgs/msg/Path")) == payload


def test_key_expression_and_attachment_layout():
    assert data_key(0, "/r1/cmd_vel", messages.TWIST) == (
        "0/r1/cmd_vel/geometry_msgs::msg::dds_::Twist_/"
        "RIHS01_9c45bf16fe0983d80e3cfe750d6835843d265a9a6c46bd2e609fcddde6fb8d2a")
    assert data_key(7, "/fleet/tb3/cmd_vel", messages.TWIST_STAMPED).startswith(
        "7/fleet/tb3/cmd_vel/geometry_msgs::msg::dds_::TwistStamped_/RIHS01_5f0fcd4f")
    gid = bytes(range(16))
    raw = attachment(3, -5, gid)
    assert raw == (3).to_bytes(8, "little") + (-5).to_bytes(8, "little", signed=True) \
        + b"\x10" + gid
    seq, ts, back = z_deserialize(tuple[Int64, Int64, list[UInt8]], zenoh.ZBytes(raw))
    assert (seq, ts, bytes(back)) == (3, -5, gid)


def test_namespaces():
    assert check_namespace("fleet/tb3") == "/fleet/tb3"
    for bad in ("/", "/1robot", "/a-b", "/a//b"):
        with pytest.raises(RosNameError):
            check_namespace(bad)


def test_ros_namespace_is_an_optional_robot_field(tmp_path):
    src = tmp_path / "s.toml"
    src.write_text(LANES)
    s = load_scenario(src)
    assert s.robots[0].ros_namespace is None and s.robots[1].ros_namespace == "/fleet/tb3"
    assert "ros_namespace" not in s.to_dict()["robots"][0]
    src.write_text(LANES.replace('"/fleet/tb3"', '"/fleet/3tb"'))
    with pytest.raises(ScenarioError, match=r"robots\[1\]\.ros_namespace"):
        load_scenario(src)


def test_node_and_publisher_tokens_follow_rmw_zenoh():
    seen = []
    with open_listening() as (router, endpoint):
        sub = router.liveliness().declare_subscriber(
            "@ros2_lv/**", lambda s: seen.append((str(s.key_expr), s.kind)))
        with open_session(make_config("client", connect=[endpoint])) as client:
            node = Ros2Node(client, "mapp_test", domain=3)
            node.publisher("/r1/cmd_vel", messages.TWIST)
            zid = str(client.info.zid())
            wait_until(lambda: len(seen) >= 2)
            node.close()
            wait_until(lambda: len(seen) >= 4)
        sub.undeclare()
    puts = [k for k, kind in seen if kind == zenoh.SampleKind.PUT]
    assert puts[0] == f"@ros2_lv/3/{zid}/0/0/NN/%/%/mapp_test"
    assert puts[1] == (f"@ros2_lv/3/{zid}/0/1/MP/%/%/mapp_test/%r1%cmd_vel/"
                       f"geometry_msgs::msg::dds_::Twist_/{PUBLISHED['geometry_msgs/msg/Twist']}"
                       "/::,10:,:,:,,")   # reliable, volatile, keep last 10
    assert sorted(k for k, kind in seen if kind == zenoh.SampleKind.DELETE) == sorted(puts)


def wait_until(predicate, timeout: float = 5.0) -> None:
    assert wait_for(predicate, timeout), "timed out"


LANES = """\
name = "lanes"
[workspace]
xmin = 0.0
ymin = 0.0
xmax = 2.5
ymax = 1.6
[robot_defaults]
radius = 0.1
safety_radius = 0.2
omega_max = 1.0
v_pref = 0.5
v_min = 0.1
v_max = 0.5
[[robots]]
id = "r1"
start = [0.4, 0.4, 0.0]
goal = [2.0, 0.4, 0.0]
[[robots]]
id = "tb3"
ros_namespace = "/fleet/tb3"
start = [0.4, 1.2, 0.0]
goal = [2.0, 1.2, 0.0]
"""


@pytest.mark.parametrize("stamped", [False, True])
def test_tracked_run_publishes_every_robots_commands_to_a_ros2_subscriber(tmp_path, stamped):
    """A router of the test's own (as rmw_zenohd would be), `mapp run --connect` to it, and
    subscribers on rmw_zenoh's key expressions: everything published decoded by rosbags and
    read by rmw_zenoh's rules (rmw_zenoh_reference): commands, plans, attachments and their
    GIDs, tokens and their QoS, a final zero; and viewers joining mid-drive get the plan."""
    src = tmp_path / "lanes.toml"
    src.write_text(LANES)
    msgtype = messages.TWIST_STAMPED if stamped else messages.TWIST
    rec = _run_and_record_ros2(src, tmp_path / "out", stamped)
    assert rec.returncode == 0, rec.output
    scenario = load_scenario(src)
    publishers = _publisher_entities(rec.tokens)
    speeds = {r["id"]: r["speed"] for r in read_json(tmp_path / "out" / "plan.json")["robots"]}
    for robot, ns in zip(scenario.robots, ("r1", "fleet/tb3")):
        cmd_key = f"0/{ns}/cmd_vel/{msgtype.dds_name}/{msgtype.hash}"
        plan_key = f"0/{ns}/plan/{messages.PATH.dds_name}/{messages.PATH.hash}"
        _check_commands(rec.samples[cmd_key], robot, speeds[robot.id], msgtype, stamped,
                        publishers[(f"/{ns}/cmd_vel", msgtype.dds_name)], rec.window)
        _check_plans(rec.samples[plan_key], robot,
                     publishers[(f"/{ns}/plan", messages.PATH.dds_name)], rec.window)
        _check_plans(rec.late_latched[plan_key], robot)   # from the cache, or republished
        _check_plans(rec.late_volatile[plan_key], robot)  # republished while driving
    nodes = [k for k, kind in rec.tokens if kind == zenoh.SampleKind.PUT and "/NN/" in k]
    assert len(nodes) == 2 and all(Entity.parse(k).node.startswith("mapp_tracker_")
                                   for k in nodes)
    gone = {k for k, kind in rec.tokens if kind == zenoh.SampleKind.DELETE}
    assert set(nodes) <= gone   # the trackers' nodes left the graph when they exited


class Ros2Recording:
    def __init__(self):
        self.samples = collections.defaultdict(list)        # key -> [(payload, attachment)]
        self.late_latched = collections.defaultdict(list)   # the same, of a late viewer
        self.late_volatile = collections.defaultdict(list)
        self.tokens: list[tuple[str, zenoh.SampleKind]] = []
        self.returncode, self.output = None, ""
        self.window = (0.0, 0.0)   # the run's wall-clock window: every stamp is on this host's clock

    @staticmethod
    def recorder(into):
        return lambda s: into[str(s.key_expr)].append(
            (s.payload.to_bytes(), s.attachment.to_bytes() if s.attachment else None))


def _run_and_record_ros2(src, out, stamped: bool) -> Ros2Recording:
    """`mapp run SRC --ros2` connected to a router of the test's own, recorded from the start;
    once both robots drive, a viewer joins with a transient-local subscription to the plans
    (as RViz set to transient local, or `ros2 topic echo --qos-durability transient_local`) and
    a volatile one (RViz's default)."""
    rec = Ros2Recording()
    with open_listening() as (router, endpoint):
        subs = [router.declare_subscriber("0/**", rec.recorder(rec.samples)),
                router.liveliness().declare_subscriber(
                    "@ros2_lv/0/**", lambda s: rec.tokens.append((str(s.key_expr), s.kind)),
                    history=True)]
        began = time.time()
        run = start_mapp("run", str(src), "--epochs", "2", "--evaluations", "200",
                         "--no-figures", "--out", str(out), "--connect", endpoint, "--ros2",
                         "--time-scale", "5", *(["--ros2-stamped"] if stamped else []))
        try:
            driving = lambda: sum(len(v) >= 10 for k, v in list(rec.samples.items())   # noqa
                                  if "/cmd_vel/" in k) == 2
            assert wait_for(driving, 180), "the robots never drove"
            plans = f"0/**/plan/{messages.PATH.dds_name}/{messages.PATH.hash}"
            with open_session(make_config("client", connect=[endpoint])) as viewer:
                late = [transient_local_subscriber(viewer, plans,
                                                   rec.recorder(rec.late_latched), depth=5),
                        viewer.declare_subscriber(plans, rec.recorder(rec.late_volatile))]
                rec.output = run.communicate(timeout=180)[0]
                for sub in late:
                    sub.undeclare()
        finally:
            stop_processes([run])
        rec.returncode, rec.window = run.returncode, (began, time.time())
        for sub in subs:
            sub.undeclare()
    return rec


def _publisher_entities(tokens) -> dict:
    """(topic, DDS type) -> the publisher as rmw_zenoh's graph reads its token."""
    found = {}
    for key, kind in tokens:
        if kind == zenoh.SampleKind.PUT and "/MP/" in key:
            entity = Entity.parse(key)
            assert entity.key() == key   # canonical: the graph derives the same GID
            assert (entity.topic, entity.type_name) not in found
            found[(entity.topic, entity.type_name)] = entity
    return found


def _check_attachments(received, publisher, window) -> None:
    """rmw_zenoh's attachment on every sample: rising sequence numbers, the wall clock, and
    the GID rmw_zenoh derives from the publisher's token (what `ros2 topic info -v` shows)."""
    seqs = []
    for _payload, att in received:
        seq, stamp_ns, gid = read_attachment(att)
        seqs.append(seq)
        assert gid == publisher.gid()
        assert window[0] - 1e-3 <= stamp_ns / 1e9 <= window[1] + 1e-3
    # rising sequence numbers from 1; under load the publisher may drop a sample, as
    # rmw_zenoh's own (congestion control DROP) does
    assert seqs[0] >= 1 and all(b > a for a, b in zip(seqs, seqs[1:]))
    assert len(seqs) >= 0.95 * seqs[-1]


def _check_commands(received, robot, speed: float, msgtype, stamped: bool, publisher,
                    window) -> None:
    """One robot's cmd_vel: announced reliable, volatile, keep last 10; attachments stamped
    during the run; speeds within the plan's (the tracker commands the plan's speed projected
    on its heading, or 0) and turn rates within the robot's limit; a zero command last."""
    assert len(received) > 100   # ~13 s of motion at 20 Hz
    assert publisher.qos[:4] == (1, 2, 1, 10)
    _check_attachments(received, publisher, window)
    decoded = [STORE.deserialize_cdr(p, msgtype.name) for p, _ in received]
    twists = [d.twist if stamped else d for d in decoded]
    speeds = [t.linear.x for t in twists]
    assert speed <= robot.v_max and max(speeds) > 0.9 * speed
    assert all(abs(v) <= speed * (1 + 1e-12) for v in speeds)
    assert all(abs(t.angular.z) <= robot.omega_max for t in twists)
    assert (twists[-1].linear.x, twists[-1].angular.z) == (0.0, 0.0)   # stopped at the end
    if stamped:
        for d in decoded:
            stamp = d.header.stamp.sec + 1e-9 * d.header.stamp.nanosec
            assert window[0] - 1e-3 <= stamp <= window[1] + 1e-3


def _check_plans(received, robot, publisher=None, window=None) -> None:
    """A robot's plan topic: nav_msgs/Path in the map frame from its start to its goal; the
    publisher announced transient local, keep last 1, and published it every second of the
    drive (~13 s)."""
    assert received, "no plan"
    if publisher is not None:
        assert publisher.qos[:4] == (1, 1, 1, 1)
        _check_attachments(received, publisher, window)
        assert len(received) >= 10
    for payload, _ in received:
        path = STORE.deserialize_cdr(payload, messages.PATH.name)
        assert path.header.frame_id == "map" and len(path.poses) > 10
        first, last = path.poses[0].pose.position, path.poses[-1].pose.position
        assert (first.x, first.y) == pytest.approx(robot.start[:2], abs=1e-6)
        assert (last.x, last.y) == pytest.approx(robot.goal[:2], abs=1e-6)


def test_a_tracker_that_is_stopped_mid_drive_sends_a_zero_command(tmp_path):
    src = tmp_path / "lanes.toml"
    src.write_text(LANES)
    last = {}
    counts = collections.Counter()

    def on_sample(s):
        key = str(s.key_expr)
        if "/cmd_vel/" in key:
            last[key] = STORE.deserialize_cdr(s.payload.to_bytes(), messages.TWIST.name)
            counts[key] += 1

    with open_listening() as (router, endpoint):
        sub = router.declare_subscriber("0/**", on_sample)
        run = start_mapp("run", str(src), "--epochs", "2", "--evaluations", "200",
                         "--no-figures", "--out", str(tmp_path / "out"), "--connect", endpoint,
                         "--ros2")   # real time: 13 s of motion
        try:
            # both under way (a robot the shared clock holds for a lagging one, on a loaded
            # machine, stands a moment with a zero command)
            assert wait_for(lambda: len(counts) == 2 and min(counts.values()) >= 10
                            and all(t.linear.x > 0 for t in list(last.values())), 120)
            trackers = [pid for pid in processes_with("agent_worker.tracker_service")
                        if endpoint in open(f"/proc/{pid}/cmdline").read().replace("\0", " ")]
            assert len(trackers) == 2
            for pid in trackers:
                os.kill(pid, signal.SIGTERM)
            assert run.wait(timeout=60) == 4   # the execution failed: its trackers were lost
        finally:
            stop_processes([run])
        # the trackers' last commands may still be on their way
        stopped = wait_for(lambda: len(last) == 2 and all(
            (t.linear.x, t.angular.z) == (0.0, 0.0) for t in last.values()), 10)
        sub.undeclare()
    assert stopped, last


@pytest.mark.parametrize("flags, scenario_edit, words", [
    (["--ros2", "--no-track"], None, "--ros2: publishes the trackers' commands"),
    (["--ros2", "--transport", "inprocess"], None, "needs --transport zenoh"),
    (["--ros2-stamped"], None, "--ros2-stamped: needs --ros2"),
    (["--ros2-odom"], None, "--ros2-odom: needs --ros2"),
    (["--ros2", "--ros2-domain", "300"], None, "--ros2-domain: must be in [0, 232]"),
    (["--ros2"], ('id = "r1"', 'id = "1-a"'), "robots[0].ros_namespace: robot id '1-a'"),
])
def test_ros2_flag_refusals(tmp_path, capsys, flags, scenario_edit, words):
    from coordinator.cli import main
    src = tmp_path / "lanes.toml"
    src.write_text(LANES.replace(*scenario_edit) if scenario_edit else LANES)
    assert main(["run", str(src), "--out", str(tmp_path / "out"), *flags]) == 2
    assert words in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("odom", [True, False])
def test_odometry_closes_the_loop_through_a_ros2_robot(tmp_path, odom):
    """--ros2-odom: the tracker drives a slipping ROS 2 robot (a test double publishing as
    rmw_zenoh does, in big-endian CDR, its odometry in a frame of its own) to the goal from the
    robot's odometry; without it the commands of the simulated unicycle leave the robot off
    its goal. Either way every command reached the robot with rmw_zenoh's attachment."""
    assert messages.ODOMETRY.hash == STORE.hash_rihs01("nav_msgs/msg/Odometry") == ODOMETRY_HASH
    src = tmp_path / "one.toml"
    src.write_text(LANES.split("[[robots]]")[0] + "[[robots]]" + LANES.split("[[robots]]")[1])
    scenario = load_scenario(src)
    with open_listening() as (router, endpoint):
        robot = Ros2Robot(router, "r1", 1 / 20, STORE, little_endian=not odom)
        try:
            run = mapp("run", str(src), "--epochs", "2", "--evaluations", "200", "--no-figures",
                       "--out", str(tmp_path / "out"), "--connect", endpoint, "--ros2",
                       *(["--ros2-odom"] if odom else []), "--time-scale", "2",
                       "--disturbance", "0")
        finally:
            robot.close()
    assert run.returncode == 0, run.stderr
    assert len(robot.command_attachments) > 100
    assert all(read_attachment(a) for a in robot.command_attachments)
    x, y = robot.in_scenario_frame(scenario.robots[0].start)
    goal = scenario.robots[0].goal
    miss = math.hypot(x - goal[0], y - goal[1])
    if not odom:
        assert miss > 0.3, (x, y)   # open loop: the slip is never corrected
        return
    assert miss < 0.1, (x, y)
    report = json.loads((tmp_path / "out" / "report.json").read_text())
    record = report["execution"]["robots"][0]
    assert record["arrival_time_s"] is not None
    assert record["max_tube_deviation_m"] < 0.05
