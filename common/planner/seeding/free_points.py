"""How many free points a scenario's paths get: the paper's four, more only where they must.

Four free points (N_pfree, the paper's) bend a path enough in an arena a few metres across.
A route through a building, with doors, aisles and shelves to pass, turns more often than a
cubic NURBS with four free points can follow: its best route seed then still cuts a corner
(h0 > 0), and the search would have to find, far from every seed, the detour the seed could
not express. So `with_enough_free_points` fits the route seeds (common.planner.seeding.
route_seed) with the scenario's `free_points` and, while a robot has route seeds but none of
them clears the walls and obstacles and keeps the curvature bound at v_min, fits that robot's
seeds again with the next count of
FREE_POINTS (its grid routes stay), up to the `free_points_max` setting; the counts that grew
are the planner setting `free_points_of`. A robot whose seeds fit keeps the scenario's count
(every robot of the paper's scenarios does). Deterministic: it depends on the scenario alone.
"""
from __future__ import annotations

import numpy as np

from common.world.model import Scenario

FREE_POINTS = (4, 6, 8, 12, 16, 24, 32, 48, 64)


def with_enough_free_points(scenario: Scenario) -> tuple[Scenario, list[str]]:
    """The scenario with as many free points on each robot's path as its route seeds need
    (planner setting `free_points_of`), and the ids of the robots that got more."""
    from common.planner.scenario_geometry import geometry_of

    cfg = scenario.planner
    grew: list[str] = []
    if not scenario.has_obstacles:
        return scenario, grew
    geometry = geometry_of(scenario)
    counts = dict(cfg.free_points_of)
    while True:
        more = {}
        for i, robot in enumerate(scenario.robots):
            n = cfg.free_points_for(robot.id) if robot.id not in counts else counts[robot.id]
            larger = [k for k in FREE_POINTS if n < k <= cfg.free_points_max]
            if larger and _no_seed_clears(geometry, i):
                more[robot.id] = larger[0]
        if not more:
            return scenario, grew
        counts.update(more)
        grew += [rid for rid in more if rid not in grew]
        scenario = scenario.with_planner(free_points_of=tuple(sorted(counts.items())))
        # the robots whose count stays keep their route seeds; the others' grid routes too
        geometry = geometry_of(scenario, like=geometry)


def _no_seed_clears(geometry, index: int) -> bool:
    """Whether robot `index` has route seeds and every one of them comes closer than rho
    (plus the planner's margins) to a wall or obstacle, or bends more than the robot can
    even at v_min (a cusp)."""
    from common.curves.encoding import Curve
    from common.planner.problem import RobotProblem

    seeds = geometry.guide(index)
    if not seeds:
        return False
    enc = geometry.encodings[index]
    v_min = geometry.scenario.robots[index].v_min
    for free, weights in seeds:
        points = enc.fixed_points.copy()
        points[enc.free_slice] = free
        w = np.ones(enc.n_control)
        w[enc.free_slice] = weights
        curve = Curve(points, w, v_min, 0.0)
        problem = RobotProblem(geometry, index, curve, {})
        ev = problem.evaluate(enc.encode_at_reference(curve)[None])
        if ev.clearance[0] == 0.0 and ev.curvature[0] == 0.0:
            return False
    return True
