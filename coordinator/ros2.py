"""`mapp run --ros2`: the trackers publish the robots' commands as ROS 2 topics (rmw_zenoh)."""
from __future__ import annotations

from agent_worker.ros2_output import (Ros2Settings, add_ros2_arguments, robot_namespace,
                                      ros2_settings)
from common.world.model import Scenario
from common.ros2.names import RosNameError
from common.world.scenario import ScenarioError


def add_run_arguments(p) -> None:
    add_ros2_arguments(p)
    p.add_argument("--connect", metavar="ENDPOINT",
                   help="join this zenoh router (e.g. rmw_zenohd's tcp/localhost:7447) "
                        "instead of embedding one on a free loopback port")


def run_settings(args, scenario: Scenario) -> Ros2Settings | None:
    """The --ros2 settings, checked against the run; real time unless --time-scale says else."""
    try:
        settings = ros2_settings(args)
    except ValueError as exc:
        flag, _, reason = str(exc).partition(": ")
        raise ScenarioError("<command line>", flag, reason) from None
    if settings is None:
        return None
    if args.no_track:
        raise ScenarioError("<command line>", "--ros2", "publishes the trackers' commands: "
                                                       "drop --no-track")
    if args.transport != "zenoh":
        raise ScenarioError("<command line>", "--ros2", "needs --transport zenoh (the trackers "
                                                       "are the publishers)")
    for i, robot in enumerate(scenario.robots):
        try:
            robot_namespace(robot)
        except RosNameError as exc:
            raise ScenarioError(scenario.name, f"robots[{i}].ros_namespace", str(exc)) from None
    if args.time_scale == 0:   # lockstep would send a whole drive's commands in a burst
        args.time_scale = 1.0
    return settings
