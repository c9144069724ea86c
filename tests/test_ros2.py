"""ROS 2 output over rmw_zenoh: messages, type hashes, key expressions, and a tracked run."""
from __future__ import annotations

import collections
import json
import math
import os
import queue
import threading
import signal
import time

import numpy as np
import pytest
import zenoh
from zenoh.ext import Int64, UInt8, z_deserialize

from common.ros2 import messages
from common.ros2.names import RosNameError, check_namespace
from common.ros2.rmw_zenoh import Ros2Node, attachment, data_key
from common.world.scenario import ScenarioError, load_scenario
from common.wire.session import make_config, open_listening, open_session
from helpers import mapp, processes_with, read_json, start_mapp, stop_processes, wait_for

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
                       "/::,:,:,:,,")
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
    """A router of the test's own (as rmw_zenohd would be), `mapp run --connect` to it, and a
    subscriber on rmw_zenoh's key expressions: commands, plans, attachments, tokens, final zero."""
    src = tmp_path / "lanes.toml"
    src.write_text(LANES)
    msgtype = messages.TWIST_STAMPED if stamped else messages.TWIST
    run, samples, tokens, window = _run_and_record_ros2(src, tmp_path / "out", stamped)
    assert run.returncode == 0, run.stderr
    scenario = load_scenario(src)
    speeds = {r["id"]: r["speed"] for r in read_json(tmp_path / "out" / "plan.json")["robots"]}
    for robot, ns in zip(scenario.robots, ("r1", "fleet/tb3")):
        cmd_key = f"0/{ns}/cmd_vel/{msgtype.dds_name}/{msgtype.hash}"
        _check_commands(samples, cmd_key, robot, speeds[robot.id], msgtype, stamped, window)
        _check_plan(samples, ns, robot)
        _check_command_token(tokens, ns, msgtype)
    nodes = [k for k, kind in tokens if kind == zenoh.SampleKind.PUT and "/NN/" in k]
    assert len(nodes) == 2
    gone = {k for k, kind in tokens if kind == zenoh.SampleKind.DELETE}
    assert set(nodes) <= gone   # the trackers' nodes left the graph when they exited


def _run_and_record_ros2(src, out, stamped: bool):
    """`mapp run SRC --ros2` connected to a router of the test's own: the finished run, every
    sample under 0/** (key -> [(payload, attachment)]), every liveliness token event, and the
    wall-clock window of the run."""
    samples = collections.defaultdict(list)
    tokens = []
    with open_listening() as (router, endpoint):
        subs = [
            router.declare_subscriber("0/**", lambda s: samples[str(s.key_expr)].append(
                (s.payload.to_bytes(), s.attachment.to_bytes() if s.attachment else None))),
            router.liveliness().declare_subscriber(
                "@ros2_lv/0/**", lambda s: tokens.append((str(s.key_expr), s.kind)),
                history=True),
        ]
        began = time.time()
        run = mapp("run", str(src), "--epochs", "2", "--evaluations", "200", "--no-figures",
                   "--out", str(out), "--connect", endpoint, "--ros2",
                   "--time-scale", "5", *(["--ros2-stamped"] if stamped else []))
        window = (began, time.time())     # every command is stamped on this host's clock
        for sub in subs:
            sub.undeclare()
    return run, samples, tokens, window


def _check_commands(samples, cmd_key: str, robot, speed: float, msgtype, stamped: bool,
                    window: tuple[float, float]) -> None:
    """One robot's cmd_vel: rmw_zenoh's attachments stamped during the run, rising sequence
    numbers, speeds within the plan's (the tracker commands the plan's speed projected on its
    heading, or 0) and turn rates within the robot's limit, a zero command last."""
    received = samples[cmd_key]
    assert len(received) > 100, sorted(samples)   # ~13 s of motion at 20 Hz
    seqs, gids = [], set()
    for payload, att in received:
        seq, stamp_ns, gid = z_deserialize(tuple[Int64, Int64, list[UInt8]], zenoh.ZBytes(att))
        seqs.append(seq)
        gids.add(bytes(gid))
        assert window[0] - 1e-3 <= stamp_ns / 1e9 <= window[1] + 1e-3
    # rising sequence numbers from 1; under load the publisher may drop a sample, as
    # rmw_zenoh's own (congestion control DROP) does
    assert seqs[0] >= 1 and all(b > a for a, b in zip(seqs, seqs[1:]))
    assert len(seqs) >= 0.95 * seqs[-1] and len(gids) == 1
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


def _check_plan(samples, ns: str, robot) -> None:
    """The robot's plan topic: a nav_msgs/Path in the map frame from its start to its goal."""
    plan_key = f"0/{ns}/plan/{messages.PATH.dds_name}/{messages.PATH.hash}"
    path = STORE.deserialize_cdr(samples[plan_key][0][0], messages.PATH.name)
    assert path.header.frame_id == "map" and len(path.poses) > 10
    first, last = path.poses[0].pose.position, path.poses[-1].pose.position
    assert (first.x, first.y) == pytest.approx(robot.start[:2], abs=1e-6)
    assert (last.x, last.y) == pytest.approx(robot.goal[:2], abs=1e-6)


def _check_command_token(tokens, ns: str, msgtype) -> None:
    """One liveliness token of the robot's tracker announcing its cmd_vel publisher."""
    mangled = "%" + ns.replace("/", "%")
    lv_cmd = [k for k, kind in tokens if kind == zenoh.SampleKind.PUT
              and "/MP/%/%/mapp_tracker_" in k and f"/{mangled}%cmd_vel/" in k]
    assert len(lv_cmd) == 1 and lv_cmd[0].endswith(f"/{msgtype.dds_name}/{msgtype.hash}"
                                                   "/::,:,:,:,,")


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
            assert wait_for(lambda: len(counts) == 2 and min(counts.values()) >= 10, 120)
            assert all(t.linear.x > 0 for t in last.values())   # moving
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


class FakeRobot:
    """A ROS 2 unicycle as a test double: integrates every cmd_vel it gets over one command
    period, turning YAW_BIAS faster than told (a wheel slips), and reports its pose on odom
    (serialised by rosbags) in an odometry frame of its own, rotated and shifted against the
    scenario's."""

    ODOM_FRAME = (5.0, -3.0, 1.2)   # where the odometry frame puts the robot's start pose
    YAW_BIAS = 0.15                 # rad/s

    def __init__(self, session, namespace: str, period: float):
        from common.ros2.rmw_zenoh import Ros2Node
        self.period = period
        self.pose = list(self.ODOM_FRAME)
        self.commands = queue.Queue()
        self.node = Ros2Node(session, "fake_robot")
        self.odom = self.node.publisher(f"{namespace}/odom", messages.ODOMETRY)
        self.sub = session.declare_subscriber(
            data_key(0, f"{namespace}/cmd_vel", messages.TWIST),
            lambda s: self.commands.put(s.payload.to_bytes()))
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run)
        self.thread.start()

    def _run(self) -> None:
        while not self.stop.is_set():
            try:
                payload = self.commands.get(timeout=0.02)
            except queue.Empty:
                self._publish()   # idle: odometry at about 50 Hz
                continue
            t = STORE.deserialize_cdr(payload, messages.TWIST.name)
            x, y, yaw = self.pose
            v, w = t.linear.x, t.angular.z + (self.YAW_BIAS if t.linear.x else 0.0)
            self.pose = [x + v * math.cos(yaw) * self.period, y + v * math.sin(yaw) * self.period,
                         yaw + w * self.period]
            self._publish()

    def _publish(self) -> None:
        T = STORE.types
        x, y, yaw = self.pose
        zero = T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)
        msg = T["nav_msgs/msg/Odometry"](
            header=T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=1, nanosec=0),
                                            frame_id="odom"),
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
        self.odom.put(bytes(STORE.serialize_cdr(msg, messages.ODOMETRY.name)))

    def in_scenario_frame(self, start) -> tuple[float, float]:
        ox, oy, oyaw = self.ODOM_FRAME
        dx, dy = self.pose[0] - ox, self.pose[1] - oy
        rx, ry = math.cos(oyaw) * dx + math.sin(oyaw) * dy, -math.sin(oyaw) * dx + math.cos(oyaw) * dy
        sx, sy, syaw = start
        return (sx + math.cos(syaw) * rx - math.sin(syaw) * ry,
                sy + math.sin(syaw) * rx + math.cos(syaw) * ry)

    def close(self) -> None:
        self.stop.set()
        self.thread.join(timeout=5)
        self.sub.undeclare()
        self.node.close()


@pytest.mark.parametrize("odom", [True, False])
def test_odometry_closes_the_loop_through_a_ros2_robot(tmp_path, odom):
    """--ros2-odom: the tracker drives a slipping ROS 2 robot (a test double integrating
    cmd_vel, its odometry in a frame of its own) to the goal from the robot's odometry; without
    it the commands of the simulated unicycle leave the robot off its goal."""
    assert messages.ODOMETRY.hash == STORE.hash_rihs01("nav_msgs/msg/Odometry") == (
        "RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0")
    src = tmp_path / "one.toml"
    src.write_text(LANES.split("[[robots]]")[0] + "[[robots]]" + LANES.split("[[robots]]")[1])
    scenario = load_scenario(src)
    with open_listening() as (router, endpoint):
        robot = FakeRobot(router, "r1", period=1 / 20)
        try:
            run = mapp("run", str(src), "--epochs", "2", "--evaluations", "200", "--no-figures",
                       "--out", str(tmp_path / "out"), "--connect", endpoint, "--ros2",
                       *(["--ros2-odom"] if odom else []), "--time-scale", "2",
                       "--disturbance", "0")
        finally:
            robot.close()
    assert run.returncode == 0, run.stderr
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
