"""A tracker's commands as ROS 2 topics over rmw_zenoh (common.ros2), and the flags for it.

Every robot gets ``<ns>/cmd_vel`` (geometry_msgs/Twist, or TwistStamped with --ros2-stamped:
linear.x = v, angular.z = omega) and ``<ns>/plan`` (nav_msgs/Path in frame ``map``), where
``<ns>`` is the robot's ``ros_namespace`` or ``/<id>``. Commands go out at a fixed rate of the
tracker's clock (real time at --time-scale 1), and a zero command ends every drive: at the
goal, on a failure, and when the tracker exits. The plan is transient local (a late subscriber
asking for it gets it from the publisher's cache) and is sent again every PLAN_PERIOD_S of the
drive for volatile subscribers (RViz's default). With --ros2-odom the tracker's pose is the
robot's ``<ns>/odom`` (closed loop) instead of its own simulation.
"""
from __future__ import annotations

import argparse
import math
import os
import sys
import threading
import time
from dataclasses import dataclass

import numpy as np

from common.world.model import Robot
from common.ros2 import messages
from common.ros2 import qos as Q
from common.ros2.cdr import CdrError
from common.ros2.names import RosNameError, check_namespace

DEFAULT_RATE_HZ = 20.0


ODOM_WAIT_S = 10.0   # how long a tracker waits for a robot's first odometry


@dataclass(frozen=True)
class Ros2Settings:
    domain: int = 0
    stamped: bool = False
    rate_hz: float = DEFAULT_RATE_HZ
    odom: bool = False

    def worker_args(self) -> list[str]:
        """The same settings as mapp-tracker flags."""
        return (["--ros2", "--ros2-domain", str(self.domain), "--ros2-rate", repr(self.rate_hz)]
                + (["--ros2-stamped"] if self.stamped else [])
                + (["--ros2-odom"] if self.odom else []))


def add_ros2_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--ros2", action="store_true",
                   help="publish every robot's velocity commands (and plan) as ROS 2 topics "
                        "over rmw_zenoh: <ns>/cmd_vel, <ns>/plan")
    p.add_argument("--ros2-stamped", action="store_true",
                   help="geometry_msgs/TwistStamped instead of Twist (Jazzy's "
                        "diff_drive_controller and Nav2 expect it)")
    p.add_argument("--ros2-domain", type=int, default=int(os.environ.get("ROS_DOMAIN_ID", "0")),
                   metavar="N", help="ROS domain id (default: $ROS_DOMAIN_ID or 0)")
    p.add_argument("--ros2-rate", type=float, default=DEFAULT_RATE_HZ, metavar="HZ",
                   help=f"commands per second of the robot's clock (default {DEFAULT_RATE_HZ:g})")
    p.add_argument("--ros2-odom", action="store_true",
                   help="track the robot's pose from <ns>/odom (nav_msgs/Odometry) instead of "
                        "simulating it: the first odometry pose is taken as the start pose")


def ros2_settings(args) -> Ros2Settings | None:
    """The settings of the flags, or None without --ros2; ValueError names a bad flag."""
    if not (0 <= args.ros2_domain <= 232):
        raise ValueError(f"--ros2-domain: must be in [0, 232], got {args.ros2_domain}")
    if not args.ros2_rate > 0:
        raise ValueError(f"--ros2-rate: must be > 0, got {args.ros2_rate}")
    if not args.ros2:
        for flag in ("stamped", "odom"):
            if getattr(args, f"ros2_{flag}"):
                raise ValueError(f"--ros2-{flag}: needs --ros2")
        return None
    return Ros2Settings(args.ros2_domain, args.ros2_stamped, float(args.ros2_rate),
                        args.ros2_odom)


def robot_namespace(robot: Robot) -> str:
    """The robot's ROS namespace; RosNameError when its id is not a ROS name and none is given."""
    if robot.ros_namespace:
        return robot.ros_namespace
    try:
        return check_namespace(robot.id)
    except RosNameError:
        raise RosNameError(f"robot id {robot.id!r} is not a ROS name: give the robot a "
                           "ros_namespace") from None


class OdometryModel:
    """A real robot as the tracker's RobotModel: its pose is the latest ``<ns>/odom``, moved
    into the scenario's frame so that the pose when the drive starts is the robot's start pose
    (the odometry frame's origin may be anywhere). `apply` does nothing: the commands reach
    the robot as cmd_vel, and its own disturbances replace the simulated one."""

    def __init__(self, node, namespace: str, start: tuple[float, float, float]):
        self.start = start
        self.topic = f"{namespace}/odom"
        self.received = 0
        self.malformed = 0
        self._latest: tuple[float, float, float] | None = None
        self._first = threading.Event()
        self._origin: tuple[float, float, float] | None = None
        self.subscription = node.subscription(self.topic, messages.ODOMETRY, self._on_odometry)

    def _on_odometry(self, payload: bytes) -> None:   # zenoh's thread: store, nothing more
        try:
            x, y, yaw, _stamp = messages.odometry_pose(payload)
        except CdrError:
            self.malformed += 1
            return
        self._latest = (x, y, yaw)   # one reference assignment: atomic for the reader
        self.received += 1
        self._first.set()

    def wait(self, timeout: float) -> bool:
        return self._first.wait(timeout)

    @property
    def pose(self) -> tuple[float, float, float]:
        odom = self._latest
        if odom is None:
            raise RuntimeError(f"no odometry on {self.topic}")
        if self._origin is None:
            self._origin = odom
        ox, oy, oyaw = self._origin
        # the pose relative to the origin pose, then composed with the start pose
        c, s = math.cos(oyaw), math.sin(oyaw)
        dx, dy = odom[0] - ox, odom[1] - oy
        rx, ry, ryaw = c * dx + s * dy, -s * dx + c * dy, odom[2] - oyaw
        sx, sy, syaw = self.start
        c, s = math.cos(syaw), math.sin(syaw)
        yaw = math.atan2(math.sin(syaw + ryaw), math.cos(syaw + ryaw))
        return (sx + c * rx - s * ry, sy + s * rx + c * ry, yaw)

    def apply(self, v_cmd, w_cmd, dt, disturbance) -> None:
        pass

    def close(self) -> None:
        self.subscription.close()


PLAN_POSES = 200   # poses of a published plan, evenly spaced along the tracker's path
PLAN_PERIOD_S = 1.0   # the plan again every this many seconds of the drive (tracker's clock)


class RobotTopics:
    """A robot's ROS 2 publishers and its plan."""

    def __init__(self, node, namespace: str, stamped: bool, plan, stride: int, plan_stride: int):
        self.stamped = stamped
        self.plan_poses = plan
        self.stride = stride              # steps per command
        self.plan_stride = plan_stride    # steps per plan
        self.cmd_vel = node.publisher(f"{namespace}/cmd_vel",
                                      messages.TWIST_STAMPED if stamped else messages.TWIST,
                                      Q.COMMANDS)
        self.plan = node.publisher(f"{namespace}/plan", messages.PATH, Q.LATCHED)


def plan_poses(points: np.ndarray, count: int = PLAN_POSES) -> list[tuple[float, float, float]]:
    """(x, y, heading) at `count` points of a dense path, headings along the path."""
    points = np.asarray(points, dtype=float)
    idx = np.unique(np.linspace(0, len(points) - 1, min(count, len(points))).round().astype(int))
    ahead = np.minimum(idx + 1, len(points) - 1)
    behind = np.maximum(ahead - 1, 0)
    d = points[ahead] - points[behind]
    heading = np.arctan2(d[:, 1], d[:, 0])
    return [(float(points[i, 0]), float(points[i, 1]), float(h)) for i, h in zip(idx, heading)]


class Ros2Output:
    """One ROS 2 node (per tracker process) publishing the commands of the robots it drives."""

    def __init__(self, session, settings: Ros2Settings, node_name: str):
        from common.ros2.rmw_zenoh import Ros2Node   # zenoh-dependent: only with --ros2
        self.settings = settings
        self.node = Ros2Node(session, node_name, domain=settings.domain)
        self.robots: dict[str, RobotTopics] = {}
        self.odometry: dict[str, OdometryModel] = {}

    def odometry_model(self, robot: Robot, wait: float = ODOM_WAIT_S) -> OdometryModel:
        """The robot's pose from its odometry; ValueError if none arrives within `wait` s."""
        old = self.odometry.pop(robot.id, None)
        if old is not None:
            old.close()
        model = OdometryModel(self.node, robot_namespace(robot), tuple(robot.start))
        self.odometry[robot.id] = model
        if not model.wait(wait):
            raise ValueError(f"no odometry on {model.topic} within {wait:g} s")
        return model

    def attach(self, robot: Robot, tracker, options) -> None:
        """Topics for `robot`'s commands (its tracker driven with TrackOptions `options`), and
        its plan published."""
        namespace = robot_namespace(robot)
        if options.time_scale <= 0:
            print(f"mapp-tracker: --ros2 with a lockstep execution (time scale 0): {robot.id}'s "
                  "commands go out as fast as the simulation runs; give the coordinator "
                  "--time-scale 1", file=sys.stderr, flush=True)
        dt = options.dt
        stride = max(1, int(round(1.0 / (self.settings.rate_hz * dt))))
        plan_stride = max(1, int(round(PLAN_PERIOD_S / dt)))
        poses = plan_poses(tracker.path.points)
        if getattr(tracker, "sign", 1.0) < 0:   # a reversed drive: the robot faces backwards
            poses = [(x, y, math.atan2(-math.sin(h), -math.cos(h))) for x, y, h in poses]
        old = self.robots.get(robot.id)
        if old is not None and old.cmd_vel.topic == f"{namespace}/cmd_vel":
            old.plan_poses, old.stride, old.plan_stride = poses, stride, plan_stride
        else:
            self.robots[robot.id] = RobotTopics(self.node, namespace, self.settings.stamped,
                                                poses, stride, plan_stride)
        self.publish_plan(robot.id)

    def on_command(self, robot_id: str, k: int, v: float, omega: float) -> None:
        """The tracker's command of step k (TrackerService.command_out): published every
        `stride` steps."""
        topics = self.robots[robot_id]
        if k % topics.plan_stride == 0:   # at the start and periodically: volatile viewers
            self.publish_plan(robot_id)
        if k % topics.stride == 0:
            self.publish_cmd(robot_id, v, omega)

    def publish_cmd(self, robot_id: str, v: float, omega: float) -> None:
        topics = self.robots[robot_id]
        payload = (messages.twist_stamped(v, omega, time.time()) if topics.stamped
                   else messages.twist(v, omega))
        topics.cmd_vel.put(payload)

    def publish_plan(self, robot_id: str) -> None:
        topics = self.robots[robot_id]
        topics.plan.put(messages.path(topics.plan_poses, time.time()))

    def stop_all(self) -> None:
        """A zero command on every robot."""
        for robot_id in self.robots:
            self.publish_cmd(robot_id, 0.0, 0.0)

    def close(self) -> None:
        try:
            self.stop_all()
        finally:
            self.robots.clear()
            self.node.close()
