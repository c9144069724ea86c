"""Initialisation's joint route-and-speed plan (epoch 0), computed from the scenario alone."""
from __future__ import annotations

import math
import weakref
from dataclasses import dataclass

import numpy as np

from common.curves.encoding import Curve
from common.planner.constraints import boxes_apart, separation_needed
from common.compiled import njit
from common.planner.problem import RobotProblem
from common.planner.messages import InitialSeed
from common.planner import sizes as run_sizes
from common.planner.scenario_geometry import ScenarioGeometry
from common.world import limits
from common.world.model import Scenario

_PLAN_SPEEDS = 6           # speeds per route seed, v_max down to v_min
_PLAN_WAITS = (0.0, 0.5, 1.0)  # departures, in units of the team's typical travel time
_BENDS = (0.5, 1.0)        # obstacle-free bends to the right, in units of rho_i + rho_max
_PLAN_EXHAUSTIVE = 1 << 18  # most combinations searched exhaustively (else greedy + descent)


@dataclass(frozen=True)
class SeedPlan:
    """A route, a speed and a departure per robot, chosen jointly, for initialisation (epoch 0).

    Judged alone, every robot's initial population takes its best route at full speed, and
    two robots meeting head-on in a single-file passage then stay stuck: no single robot's
    move lowers the total violation (scenario 3's r2 and r4: docs/quality.md, 2026-12-13).

    The plan picks, for every robot, one of its route seeds (ScenarioGeometry.guide; in a room
    without obstacles the straight line and bends to the robot's right, `_right_bends`), one
    of `_PLAN_SPEEDS` constant speeds and, where robots may wait, one of `_PLAN_WAITS`
    departures (robots crossing one after another), minimising first the number of
    conflicting robot pairs plus statically infeasible robots, then the total cost. It is
    judged on the robots' positions every time_step, like h2. A pair the plan resolves (both
    statically feasible, no conflict) is what epoch 0 evaluates each of the two against; pairs
    it cannot resolve by route and speed alone (r1/r3, who must pass each other side by side)
    are left to the epochs. Deterministic, from the scenario alone: the coordinator computes
    it once and sends each robot its part (`initial_seed`); an agent asked without one
    computes the same plan.
    """

    curves: tuple[Curve, ...]
    resolved: np.ndarray  # (N, N) bool: pair conflict-free in the plan, both statically feasible

    def resolved_others(self, robot: int) -> dict[int, Curve]:
        return {j: c for j, c in enumerate(self.curves) if j != robot and self.resolved[robot, j]}


_SEED_PLANS: "weakref.WeakKeyDictionary[ScenarioGeometry, SeedPlan | None]" = \
    weakref.WeakKeyDictionary()


def seed_plan(geometry: ScenarioGeometry) -> SeedPlan | None:
    """The scenario's SeedPlan (cached per geometry); None without route seeds or robot pairs."""
    if geometry not in _SEED_PLANS:
        _SEED_PLANS[geometry] = _make_seed_plan(geometry)
    return _SEED_PLANS[geometry]


def _right_bends(geometry: ScenarioGeometry, i: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """Routes of robot `i` in an obstacle-free room: the straight line and bends to the robot's
    right (one convention for every robot, so that two robots meeting head-on bend apart and a
    circle of robots turns into a roundabout)."""
    enc, robots = geometry.encodings[i], geometry.scenario.robots
    chord = enc.fixed_points[enc.inner_goal] - enc.fixed_points[enc.inner_start]
    chord = chord / max(float(np.hypot(*chord)), 1e-12)
    right = np.array([chord[1], -chord[0]])
    free0 = enc.straight_reference().control_points[enc.free_slice]
    t = np.arange(1, enc.n_free + 1) / (enc.n_free + 1)
    size = robots[i].safety_radius + max(r.safety_radius for r in robots)
    return [(free0 + a * size * np.sin(np.pi * t)[:, None] * right, np.ones(enc.n_free))
            for a in (0.0, *_BENDS)]


def _waits(geometry: ScenarioGeometry) -> np.ndarray:
    """Departures the plan may give a robot: 0, and fractions of the team's median straight
    travel time at v_max (only where the encodings carry a departure)."""
    enc0, robots = geometry.encodings[0], geometry.scenario.robots
    if not enc0.departs:
        return np.zeros(1)
    typical = float(np.median([np.hypot(r.goal[0] - r.start[0], r.goal[1] - r.start[1]) / r.v_max
                               for r in robots]))
    return np.array(_PLAN_WAITS) * typical


_WINDOW = 16   # instants per window of the conflict table's boxes


def window_boxes(x: np.ndarray, y: np.ndarray, window: int = _WINDOW) -> np.ndarray:
    """(O, W, 4): each option's box (xmin, ymin, xmax, ymax) over each window of `window`
    instants (the last window padded with the last instant)."""
    o, k = x.shape
    pad = -k % window
    x = np.concatenate([x, np.repeat(x[:, -1:], pad, axis=1)], axis=1).reshape(o, -1, window)
    y = np.concatenate([y, np.repeat(y[:, -1:], pad, axis=1)], axis=1).reshape(o, -1, window)
    return np.ascontiguousarray(
        np.stack([x.min(axis=2), y.min(axis=2), x.max(axis=2), y.max(axis=2)], axis=2))


@njit(cache=True, nogil=True)
def pair_conflicts(xi, yi, xj, yj, need, boxes_i, boxes_j, width):
    """(Oi, Oj) bool: option a of robot i and option b of robot j come closer than need[a, b]
    at some common instant (positions (O, K) per robot, one row per option; boxes_i, boxes_j
    their `window_boxes` over windows of `width` instants). In a window where their boxes are farther apart than need[a, b]
    (with a micrometre to spare for rounding) they cannot, and it is not compared instant by
    instant."""
    oi, oj, k = xi.shape[0], xj.shape[0], xi.shape[1]
    windows = boxes_i.shape[1]
    out = np.zeros((oi, oj), dtype=np.bool_)
    for a in range(oi):
        for b in range(oj):
            limit = need[a, b]
            room = (limit + 1e-6) * (limit + 1e-6)
            for w in range(windows):
                gx = max(0.0, max(boxes_i[a, w, 0] - boxes_j[b, w, 2],
                                  boxes_j[b, w, 0] - boxes_i[a, w, 2]))
                gy = max(0.0, max(boxes_i[a, w, 1] - boxes_j[b, w, 3],
                                  boxes_j[b, w, 1] - boxes_i[a, w, 3]))
                if gx * gx + gy * gy > room:
                    continue
                for t in range(w * width, min(k, (w + 1) * width)):
                    gx = xi[a, t] - xj[b, t]
                    gy = yi[a, t] - yj[b, t]
                    if math.sqrt(gx * gx + gy * gy) < limit:
                        out[a, b] = True
                        break
                if out[a, b]:
                    break
    return out


def _make_seed_plan(geometry: ScenarioGeometry) -> SeedPlan | None:
    scenario = geometry.scenario
    n = len(scenario.robots)
    if n < 2:
        return None
    if scenario.has_obstacles:
        routes = [geometry.guide(i) for i in range(n)]
    else:
        routes = [_right_bends(geometry, i) for i in range(n)]
    if not all(routes):
        return None
    options, costs, bad = _options(geometry, routes)
    conflict = _conflicts(geometry, options)
    if conflict is None:
        return None
    sizes = [len(o) for o in options]
    if int(np.prod(sizes, dtype=float)) <= _PLAN_EXHAUSTIVE:
        choice = _choose_exhaustively(sizes, costs, bad, conflict)
    else:
        choice = _choose_greedily(sizes, costs, bad, conflict)
    resolved = np.zeros((n, n), bool)
    for (i, j), c in conflict.items():
        resolved[i, j] = resolved[j, i] = not (c[choice[i], choice[j]] or bad[i][choice[i]]
                                               or bad[j][choice[j]])
    return SeedPlan(tuple(options[i][k] for i, k in enumerate(choice)), resolved)


def _options(geometry: ScenarioGeometry, routes):
    """Every robot's options (each route at _PLAN_SPEEDS speeds and each wait), their costs
    and whether each breaks an own constraint (h0 + h1 > 0)."""
    waits = _waits(geometry)
    options, costs, bad = [], [], []
    for i, seeds in enumerate(routes):
        enc, robot = geometry.encodings[i], geometry.scenario.robots[i]
        ref, m = enc.straight_reference(), 2 * enc.n_free
        speeds = np.linspace(robot.v_max, robot.v_min, _PLAN_SPEEDS)
        per_route = len(speeds) * len(waits)
        x = np.repeat(enc.encode_at_reference(ref)[None, :], len(seeds) * per_route, axis=0)
        for s, (free, weights) in enumerate(seeds):
            rows = slice(s * per_route, (s + 1) * per_route)
            x[rows, :m] = (free - ref.control_points[enc.free_slice]).ravel()
            x[rows, m: m + enc.n_free] = weights
            x[rows, enc.speed_index] = np.repeat(speeds, len(waits))
            if enc.departs:
                x[rows, -1] = np.tile(enc.hold + np.minimum(waits, enc.departure_max),
                                      len(speeds))
        ev = RobotProblem(geometry, i, ref, {}).evaluate(x)
        options.append([enc.curve(row, ref) for row in x])
        costs.append(ev.cost)
        bad.append(ev.own > 0.0)
    return options, costs, bad


def _conflicts(geometry: ScenarioGeometry, options) -> dict | None:
    """(i, j) -> (O_i, O_j) booleans: whether option k of i and option l of j come closer
    than their separation at some instant; None if the table is beyond its limit."""
    robots, cfg = geometry.scenario.robots, geometry.config
    trajectories = [[geometry.trajectory(i, c) for c in opts] for i, opts in enumerate(options)]
    dt = cfg.time_step
    horizon = max(t.arrival for ts in trajectories for t in ts)
    steps = int(np.ceil(horizon / dt)) + 1
    if limits.exceeded("seed_plan_positions", sum(map(len, options)) * steps):
        return None   # the table's real size, before it is allocated: no seed plan
    times = dt * np.arange(steps)
    where = [np.stack([t.position_at(times) for t in ts]) for ts in trajectories]  # (O, K, 2)
    wx = [np.ascontiguousarray(w[..., 0]) for w in where]                          # (O, K)
    wy = [np.ascontiguousarray(w[..., 1]) for w in where]
    speed = [np.array([c.speed for c in opts]) for opts in options]
    option_boxes = [window_boxes(x, y) for x, y in zip(wx, wy)]
    robot_boxes = [np.array([b[..., 0].min(), b[..., 1].min(), b[..., 2].max(), b[..., 3].max()])
                   for b in option_boxes]
    conflict = {}
    for i in range(len(options)):
        for j in range(i + 1, len(options)):
            need = separation_needed(robots[i].safety_radius, robots[j].safety_radius,
                                     speed[i][:, None], speed[j][None, :], cfg,
                                     robots[i].a_max, robots[j].a_max)
            if boxes_apart(robot_boxes[i], robot_boxes[j], need.max()):
                conflict[i, j] = np.zeros(need.shape, bool)   # far apart whatever they choose
                continue
            conflict[i, j] = pair_conflicts(wx[i], wy[i], wx[j], wy[j], need,
                                            option_boxes[i], option_boxes[j], _WINDOW)
    return conflict


def _choose_exhaustively(sizes, costs, bad, conflict) -> list[int]:
    """The combination with the fewest clashes, then the least cost, over all of them."""
    n = len(sizes)
    count, total = np.zeros(sizes), np.zeros(sizes)
    for i in range(n):
        shape = [1] * n
        shape[i] = sizes[i]
        count = count + bad[i].reshape(shape)
        total = total + costs[i].reshape(shape)
    for (i, j), c in conflict.items():
        shape = [1] * n
        shape[i], shape[j] = sizes[i], sizes[j]
        count = count + c.reshape(shape)
    flat = np.where(count.ravel() == count.min(), total.ravel(), np.inf)
    return [int(k) for k in np.unravel_index(int(np.argmin(flat)), sizes)]


def _choose_greedily(sizes, costs, bad, conflict) -> list[int]:
    """Too many combinations: greedy placement in each rotation of the robot order, then
    coordinate descent; the best (clashes, cost) of the rotations."""
    n = len(sizes)
    # the robots that can clash with each (a table of no conflicts adds nothing)
    near = [[j for j in range(n) if j != i
             and conflict[min(i, j), max(i, j)].any()] for i in range(n)]

    def clashes(i: int, choice: list[int | None]) -> np.ndarray:
        count = bad[i].astype(float)
        for j in near[i]:
            k = choice[j]
            if k is not None:
                count = count + (conflict[i, j][:, k] if i < j else conflict[j, i][k, :])
        return count

    def pick(i: int, choice: list[int | None]) -> int:
        count = clashes(i, choice)
        return int(np.argmin(np.where(count == count.min(), costs[i], np.inf)))

    found = None
    for first in range(n):
        choice: list[int | None] = [None] * n
        for i in [(first + r) % n for r in range(n)]:
            choice[i] = pick(i, choice)
        for _ in range(20):
            changed = False
            for i in range(n):
                k = pick(i, choice)
                changed |= k != choice[i]
                choice[i] = k
            if not changed:
                break
        key = (sum(clashes(i, choice)[choice[i]] for i in range(n)),
               sum(costs[i][choice[i]] for i in range(n)))
        if found is None or key < found[0]:
            found = (key, list(choice))
    return found[1]


def initial_seed(geometry: ScenarioGeometry, robot: int) -> InitialSeed:
    """`robot`'s part of the scenario's seed plan (nothing where the planner uses none)."""
    plan = seed_plan(geometry) if geometry.config.seed_plan else None
    others = plan.resolved_others(robot) if plan else {}
    planned = plan.curves[robot] if others else None
    return InitialSeed(planned, tuple(sorted(others.items())))


def seed_plan_positions(scenario: Scenario) -> float:
    """Positions the seed plan's conflict table would hold: every robot's options (route seeds
    x speeds x departures) at every instant of their slowest trip (0 without a seed plan)."""
    from common.planner.seeding import route_seed
    n = len(scenario.robots)
    if n < 2 or not scenario.planner.seed_plan:
        return 0.0
    routes = route_seed._ROUTES if scenario.has_obstacles else 1 + len(_BENDS)
    waits = len(_PLAN_WAITS) if scenario.planner.departures else 1
    typical = sorted(run_sizes.distance(r) / r.v_max for r in scenario.robots)[n // 2]
    wait = max(_PLAN_WAITS) * typical if scenario.planner.departures else 0.0
    instants = (wait + run_sizes.slowest_trip(scenario)[0]) / scenario.planner.time_step + 1
    return float(n * routes * _PLAN_SPEEDS * waits * instants)


def seed_plan_skipped(scenario: Scenario) -> str | None:
    """Why the seed plan may be left out of this scenario's run, or None: by the estimate
    `seed_plan_positions` (an upper bound) its conflict table would be beyond the limit. It is
    left out (the run then starts as with seed_plan = false) if its real size, known once
    the routes are, is beyond it too (`_conflicts`); the 64 robots of the scaling benchmark
    are estimated at 2.5e7 and hold 8.6e6."""
    reason = limits.exceeded("seed_plan_positions", seed_plan_positions(scenario),
                             f"by an upper estimate, the options of {len(scenario.robots)} "
                             "robots", "make")
    return reason and (f"the seed plan (planner setting seed_plan) may be left out: {reason}; "
                       "it is if its real size is beyond the limit too")
