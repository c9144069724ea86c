"""Lower bounds on each robot's arrival time under its motion model, and how far a plan is
from them (report.json `lower_bound`, docs/formats.md; the argument: docs/method.md).

The model: a robot drives forward at one constant speed v in [v_min, v_max] along a path of
curvature <= omega_max / v that keeps clearance >= rho. At speed v its path is no shorter than
the shortest Dubins path at radius v / omega_max (common.bounds.dubins), nor than any free path
(common.bounds.free_path, where obstacles may force a detour), so its travel time is at least
T(v) = max(Dubins(v / omega_max), free) / v, and its arrival (departure + travel) at least
min over v of T(v). That minimum is bounded from below on a geometric scan of speeds
v_0 = v_min < v_1 < ... < v_n = v_max with v_(i+1) / v_i <= 1 + SPEED_TOLERANCE: on
[v_i, v_(i+1)], Dubins(v / omega) >= Dubins(v_i / omega) (it never decreases with the radius)
and 1 / v >= 1 / v_(i+1), so T >= max(Dubins(v_i / omega), free) / v_(i+1) there. The bound is
the least of these, never above the true minimum and at most a factor 1 + SPEED_TOLERANCE
below it, rounded down for the arithmetic (LENGTH_SLACK, ROUNDING).

A robot that turns on the spot (diff-drive, common.world.motion) is bound by its model's
`trip_bound_s` instead: no faster than the straight line, or the free path, at its fastest
speed, nor than the heading change turned on the spot.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from common.bounds.dubins import shortest
from common.bounds.free_path import free_path_bound
from common.plans.motions import finish_time
from common.world.obstacle_field import segment_keeps
from common.world.motion import model_of

SPEED_TOLERANCE = 1e-4   # the bound is at most this fraction below the model's true minimum
ROUNDING = 1e-9          # relative: the bound is lowered by this much for floating point
LENGTH_SLACK = 1e-7      # x (radius + distance): the Dubins lengths are lowered by this much, the
#                          words' arithmetic being good to about 3e-8 of it (a square root of
#                          rounding where a straight or a turn of a word vanishes)
_CLEAR_SAMPLES = 0.25    # h: the straight-line check's sample spacing, in route grid steps


@dataclass(frozen=True)
class RobotBound:
    id: str
    bound_s: float              # the lower bound on the robot's arrival time
    dubins_s: float             # the same without obstacles (the Dubins bound alone)
    free_path_m: float | None   # the lower bound on a free path's length, where obstacles
    #                             may force a detour (None: not computed, or not boundable)


def time_bound(start, goal, omega_max: float, v_min: float, v_max: float,
               floor_m: float = 0.0) -> float:
    """A lower bound (s) on min over v in [v_min, v_max] of max(Dubins(v / omega_max), floor_m)
    / v: the fastest arrival of a robot of this model between the two poses whose path is at
    least `floor_m` long (module docstring)."""
    if not (0.0 < v_min <= v_max and omega_max > 0.0):
        raise ValueError(f"speeds [{v_min}, {v_max}] and omega_max {omega_max} do not make a model")
    n = max(1, math.ceil(math.log(v_max / v_min) / math.log1p(SPEED_TOLERANCE)))
    if v_max == v_min:
        speeds = np.array([v_min, v_min])
    else:
        speeds = v_min * (v_max / v_min) ** (np.arange(n + 1) / n)
        speeds[-1] = v_max
    start, goal = np.asarray(start, float), np.asarray(goal, float)
    radii = speeds[:-1] / omega_max
    distance = math.hypot(goal[0] - start[0], goal[1] - start[1])
    lengths = shortest(start[None], goal[None], radii) - LENGTH_SLACK * (radii + distance)
    lengths = np.maximum(lengths, floor_m)
    return float(np.min(lengths / speeds[1:])) * (1.0 - ROUNDING)


def robot_bounds(scenario, geometry=None) -> list[RobotBound]:
    """Every robot's lower bound on its arrival time. With obstacles and a `geometry`
    (ScenarioGeometry: its route grid), a robot whose straight line is not clear also gets
    the free-path bound."""
    out = []
    for robot in scenario.robots:
        model = model_of(robot)
        args = (robot.start, robot.goal, robot.omega_max, robot.v_min, robot.v_max)
        distance = math.hypot(robot.goal[0] - robot.start[0], robot.goal[1] - robot.start[1])
        turn = robot.goal[2] - robot.start[2]
        # a robot that turns on the spot is bound by its model's trip bound, not Dubins's
        dubins_s = (model.trip_bound_s(distance, turn) * (1.0 - ROUNDING)
                    if model.turns_in_place else time_bound(*args))
        free_m = None
        if geometry is not None and scenario.has_obstacles and not _straight_is_clear(
                geometry, robot):
            xs, ys, clearance = geometry.route_grid
            free_m = free_path_bound(xs, ys, clearance, robot.safety_radius,
                                     robot.start[:2], robot.goal[:2])
        if not free_m:
            bound_s = dubins_s
        elif model.turns_in_place:
            bound_s = model.trip_bound_s(max(free_m, distance), turn) * (1.0 - ROUNDING)
        else:
            bound_s = time_bound(*args, floor_m=free_m)
        out.append(RobotBound(robot.id, bound_s, dubins_s, free_m))
    return out


def _straight_is_clear(geometry, robot) -> bool:
    """Whether the straight line from start to goal keeps clearance rho (then no free path is
    shorter than it, and the Dubins bound is already at least as long): samples a quarter of a
    grid step apart."""
    return segment_keeps(lambda p: geometry.field.clearance(p[None])[0], robot.start,
                         robot.goal, robot.safety_radius, _CLEAR_SAMPLES * geometry.grid_step)


def plan_gap(plan: dict, scenario, geometry=None) -> dict:
    """report.json's `lower_bound` block: per robot its bound and the plan's arrival
    (departure + travel time), the sums and their ratio (summed arrival / summed bound)."""
    bounds = robot_bounds(scenario, geometry)
    entries = {e["id"]: e for e in plan["robots"]}
    robots = []
    for b in bounds:
        e = entries[b.id]
        arrival = finish_time(e)
        robots.append({"id": b.id, "bound_s": b.bound_s, "arrival_s": arrival,
                       "dubins_s": b.dubins_s, "free_path_m": b.free_path_m})
    sum_bound = sum(r["bound_s"] for r in robots)
    sum_arrival = sum(r["arrival_s"] for r in robots)
    return {"robots": robots, "sum_bound_s": sum_bound, "sum_arrival_s": sum_arrival,
            "ratio": sum_arrival / sum_bound if sum_bound > 0 else None,
            "speed_tolerance": SPEED_TOLERANCE}
