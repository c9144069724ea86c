"""The problem definition: the world, the robots with their motion models, and what the search
works on (OMPL's ProblemDefinition, apart from the planner's settings).

The search (Algorithm 1, LSHADE-COP, the seed plan, the certificate and its fallback) plans
forward unicycles: a curve leaves its start along a heading and reaches its goal along one. A
robot of another model (common.world.motion) is planned as such a unicycle, its *planning
robot*, and its plan says what the robot does around that curve:

* a `diff-drive` robot may turn on the spot at its start and at its goal, so its curve need
  not leave along the start's heading nor arrive along the goal's. Where the straight line from
  start to goal keeps rho, the robot faces it on the spot at both ends: the curve can then be
  that line at the robot's top speed, where a curve that keeps the poses' headings bends, and a
  constant-speed curve is as slow over its whole length as its tightest bend allows (measured
  on the diff-drive family: docs/benchmarks.md, section 11). Elsewhere, where the pose's own
  heading has room to drive off (the turning-room test of common.world.feasibility), the curve
  keeps it; where it has none, the curve leaves along the heading with room (and a free
  turning circle at v_min, where one has: the certificate's test) that points most towards
  the other pose (a turn on the spot needs no room, a turn while driving does). The goal the
  same way, backwards in time.
* with `reverse`, the curve may be driven backwards: the robot's heading is then the curve's
  tangent plus pi, its speed at most v_reverse_max. Reverse is chosen where it saves turning
  time on the spot more than the slower speed costs over the straight distance.

A turn on the spot of the start takes place while the robot stands at its start: the planning
robot's departure is at least the turn's duration (`PlannerConfig.holds`), so every separation
the search and the dense check compute is unchanged (a robot is a disk, whatever its heading).
The goal's turn follows the arrival, with the robot standing on its goal.

For a scenario of unicycles the planning scenario is the scenario itself, so its plans are bit
for bit those of the paper's model.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import cached_property

import numpy as np

from common.planner.fallback import certificate as cert
from common.world import feasibility
from common.world.obstacle_field import ObstacleField, segment_keeps
from common.world.model import Robot, Scenario
from common.world.motion import FORWARD, REVERSE, model_of, wrap

_HEADINGS = 32   # headings tried where a pose's own has no room to drive off
_LAST: dict = {}


@dataclass(frozen=True)
class RobotMotion:
    """What a robot does around its planned curve: turn on the spot by `start_turn` (rad,
    counter-clockwise positive), drive the curve in `direction`, turn by `goal_turn`."""
    robot: Robot
    direction: str = FORWARD
    start_turn: float = 0.0
    goal_turn: float = 0.0

    @property
    def model(self):
        return model_of(self.robot)

    @property
    def start_turn_s(self) -> float:
        return self.model.turn_time(self.start_turn)

    @property
    def goal_turn_s(self) -> float:
        return self.model.turn_time(self.goal_turn)

    @property
    def flip(self) -> float:
        return math.pi if self.direction == REVERSE else 0.0

    @property
    def path_headings(self) -> tuple[float, float]:
        """The curve's tangent headings at the start and at the goal."""
        return (wrap(self.robot.start[2] + self.start_turn + self.flip),
                wrap(self.robot.goal[2] - self.goal_turn + self.flip))

    @property
    def plain(self) -> bool:
        """Whether the robot moves as the paper's unicycle (no turn on the spot, forward)."""
        return self.direction == FORWARD and self.start_turn == 0.0 and self.goal_turn == 0.0

    def planning_robot(self) -> Robot:
        """The forward unicycle the search plans for this robot."""
        r = self.robot
        if r.model == "unicycle":
            return r
        hs, hg = self.path_headings
        v_lo, v_hi = self.model.speeds(self.direction)
        return replace(r, start=(r.start[0], r.start[1], hs), goal=(r.goal[0], r.goal[1], hg),
                       model="unicycle", reverse=False, v_reverse_max=None, v_min=v_lo,
                       v_max=v_hi, v_pref=min(max(r.v_pref, v_lo), v_hi))

    def motions(self, entry: dict) -> list[dict]:
        """The plan entry's `motions` (docs/formats.md) for its curve's timing."""
        departure = float(entry.get("departure") or 0.0)
        arrival = departure + float(entry["travel_time"])
        out = []
        if self.start_turn != 0.0:
            out.append({"kind": "turn", "angle": self.start_turn, "start": 0.0,
                        "duration": self.start_turn_s})
        out.append({"kind": "drive", "direction": self.direction, "start": departure,
                    "duration": float(entry["travel_time"]), "speed": float(entry["speed"])})
        if self.goal_turn != 0.0:
            out.append({"kind": "turn", "angle": self.goal_turn, "start": arrival,
                        "duration": self.goal_turn_s})
        return out


class ProblemDefinition:
    """A scenario's robots with their motions chosen, and the scenario the search plans."""

    def __init__(self, scenario: Scenario, motions: tuple[RobotMotion, ...]):
        self.scenario = scenario
        self.motions = motions

    @classmethod
    def of(cls, scenario: Scenario) -> "ProblemDefinition":
        """The definition of `scenario` (the last one is kept: a run asks for it before it
        plans, in its notes, and again as it plans)."""
        last = _LAST.get("definition")
        if last is not None and last.scenario is scenario:
            return last
        _LAST["definition"] = definition = cls._choose(scenario)
        return definition

    @classmethod
    def _choose(cls, scenario: Scenario) -> "ProblemDefinition":
        if all(r.model == "unicycle" for r in scenario.robots):
            return cls(scenario, tuple(RobotMotion(r) for r in scenario.robots))
        spaces: dict = {}
        field = ObstacleField.of(scenario)
        motions = []
        for r in scenario.robots:
            if not model_of(r).turns_in_place:
                motions.append(RobotMotion(r))
                continue
            free = feasibility.free_space(scenario, r.safety_radius, spaces)
            motions.append(choose_motion(r, free, field.clearance))
        return cls(scenario, tuple(motions))

    @property
    def moves_as_planned(self) -> bool:
        """Whether every robot drives its curve as the paper's unicycle would."""
        return all(m.robot.model == "unicycle" for m in self.motions)

    @cached_property
    def planning(self) -> Scenario:
        """The scenario the search plans: forward unicycles on the curves' headings, each
        standing at its start for its turn on the spot first."""
        if self.moves_as_planned:
            return self.scenario
        robots = tuple(m.planning_robot() for m in self.motions)
        holds = tuple(sorted((m.robot.id, m.start_turn_s) for m in self.motions
                             if m.start_turn_s > 0.0))
        return replace(self.scenario, robots=robots,
                       planner=replace(self.scenario.planner, holds=holds))

    def checked(self, planned: Scenario) -> Scenario:
        """`planned` (the planning scenario, with the planner's own choices such as free
        points) with the user's robots: what plans are checked against and written with."""
        if self.moves_as_planned:
            return planned
        return replace(planned, robots=self.scenario.robots)

    def lift(self, plan: dict, planned: Scenario) -> dict:
        """A plan of the planning scenario as a plan of the scenario: its robots' motions and
        the scenario as given (with the planner's choices)."""
        if self.moves_as_planned:
            return plan
        plan = dict(plan, scenario=self.checked(planned).to_dict())
        plan["robots"] = self.lift_entries(plan["robots"])
        return plan

    def lift_entries(self, entries: list[dict]) -> list[dict]:
        if self.moves_as_planned:
            return entries
        by_id = {m.robot.id: m for m in self.motions}
        out = []
        for e in entries:
            m = by_id.get(e.get("id"))
            if m is not None and m.robot.model != "unicycle":   # (again: a departure moved)
                e = dict(e, model=m.robot.model, motions=m.motions(e))
            out.append(e)
        return out


def _has_room(robot: Robot, pose, heading: float, free, other) -> bool:
    return feasibility._blocked_within(robot, pose, heading, free, other) is None


def _ray_room(robot: Robot, pose, heading: float, free) -> float:
    """How far (m, up to 2 turning radii at v_min) the robot can drive straight along
    `heading` keeping rho: a fallback where no heading has room to turn."""
    R = robot.v_min / robot.omega_max
    reach = 2.0 * R + 2.0 * robot.radius
    u = np.linspace(0.0, reach, 41)[1:]
    pts = np.stack([pose[0] + u * math.cos(heading), pose[1] + u * math.sin(heading)], 1)
    field = getattr(free, "field", None)
    if field is not None:
        ok = field.clearance(pts) >= robot.safety_radius
    else:
        from shapely.geometry import Point
        ok = np.array([free.region.covers(Point(*p)) for p in pts])
    bad = np.flatnonzero(~ok)
    return float(reach if bad.size == 0 else u[bad[0]])


def _circle_free(robot: Robot, pose, heading: float, clearance) -> bool:
    """Whether a turning circle at v_min tangent to the heading, on either side, keeps clear
    (the solvability certificate's test: common.planner.fallback.certificate)."""
    radius = cert.TURN_FACTOR * cert.turning_radius(robot)
    need = radius + robot.safety_radius + cert.CLEARANCE_MARGIN + cert.SLACK
    centres = cert.circle_centres((pose[0], pose[1], heading), radius)
    return bool(np.any(clearance(np.array(list(centres.values()))) >= need))


def _straight_is_free(robot: Robot, clearance) -> bool:
    """Whether the straight line from start to goal keeps rho plus 5 mm (samples a quarter of
    rho apart)."""
    return segment_keeps(clearance, robot.start, robot.goal, robot.safety_radius + 0.005,
                         0.25 * robot.safety_radius)


def _end_heading(robot: Robot, pose, outward: float, free, other, toward: float, clearance,
                 face: bool = False):
    """The tangent heading (pointing away from the pose: the start's way out, the goal's way
    in reversed) a curve uses at one end, as (heading, turn on the spot from `outward`):
    `toward` itself if `face` (the straight line is free) and it has room, else the
    pose's `outward` heading where it has room to drive off, else the heading with room (and
    a free turning circle, where one has) that points most towards `toward` (the other
    pose's bearing), reached by the shorter turn."""
    if face and _has_room(robot, pose, toward, free, other):
        return toward, wrap(toward - outward)
    if _has_room(robot, pose, outward, free, other):
        return outward, 0.0
    model = model_of(robot)
    best = None
    for k in range(_HEADINGS):
        h = wrap(outward + 2.0 * math.pi * k / _HEADINGS)
        if not _has_room(robot, pose, h, free, other):
            continue
        turn = wrap(h - outward)
        # every heading between the pose's and the other pose's bearing costs the same time
        # (turning on the spot or while driving), but a turn on the spot needs no room: turn
        # as far towards the bearing as has room, then by the shorter turn; a heading whose
        # turning circle is free first (a curve can bend off it, and it can be certified)
        score = (not _circle_free(robot, pose, h, clearance), abs(wrap(toward - h)),
                 model.turn_time(turn))
        if best is None or score < best[0]:
            best = (score, h, turn)
    if best is None:   # no heading has room: the one with the longest straight run
        runs = [(_ray_room(robot, pose, wrap(outward + 2.0 * math.pi * k / _HEADINGS), free), k)
                for k in range(_HEADINGS)]
        k = max(runs)[1]
        h = wrap(outward + 2.0 * math.pi * k / _HEADINGS)
        return h, wrap(h - outward)
    return best[1], best[2]


def choose_motion(robot: Robot, free, clearance) -> RobotMotion:
    """A turning robot's direction and turns on the spot (module docstring); `clearance`:
    the scenario's distance to walls and obstacles (ObstacleField.clearance)."""
    model = model_of(robot)
    sx, sy, sh = robot.start
    gx, gy, gh = robot.goal
    bearing = math.atan2(gy - sy, gx - sx)
    distance = math.hypot(gx - sx, gy - sy)
    options = []
    # where the straight line to the goal is free, the fastest path is that line: the robot
    # faces it on the spot (a constant-speed curve that bends away and back would be slower
    # over its whole length, at the lower speed its bends allow)
    face = _straight_is_free(robot, clearance)
    for direction in model.directions:
        flip = math.pi if direction == REVERSE else 0.0
        # the curve's tangent at the start points away from it; at the goal, read backwards
        # in time, the way out of the goal is the tangent reversed
        hs, ts = _end_heading(robot, robot.start, wrap(sh + flip), free, robot.goal, bearing,
                              clearance, face)
        hg_out, tg = _end_heading(robot, robot.goal, wrap(gh + flip + math.pi), free,
                                  robot.start, wrap(bearing + math.pi), clearance, face)
        start_turn = ts
        goal_turn = -tg   # the robot arrives on heading hg_out - pi - flip, then turns to gh
        cost = (model.turn_time(start_turn) + model.turn_time(goal_turn)
                + distance / model.speeds(direction)[1])
        options.append((cost, direction, start_turn, goal_turn))
    cost, direction, start_turn, goal_turn = min(options, key=lambda o: o[0])
    return RobotMotion(robot, direction, float(start_turn), float(goal_turn))
