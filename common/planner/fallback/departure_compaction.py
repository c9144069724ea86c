"""Earlier departures for a one-robot-at-a-time plan (common.planner.fallback.sequential_plan).

Its robots wait for each other although most of their moves are far apart. Robot by robot, in
the order they leave, each is given the earliest departure (on a grid of COMPACT_STEP seconds,
never later than the one it had) at which it keeps rho_i + rho_j + a margin from every other
robot at every instant: while it waits at its start, while it drives, and once it stands at
its goal, the others moving as they now do. Each robot is checked against all the others'
current motions, and robots decided earlier do not move again, so every pair with a robot
that moves is checked once with both motions final (pairs of robots that keep their times
stay as the input plan had them). Paths do not change; robots that wait on a parking circle
keep their times (their whole turns were counted for them). The result is still judged by the
dense check before it is used.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from common.plans.validate import dense_curve
from common.world import limits
from common.world.model import Scenario

COMPACT_STEP = 0.5      # s between the departures tried
TIME_STEP = 0.1         # s between the instants checked here (the dense check is finer)
MARGIN = 0.005          # m kept beyond rho_i + rho_j, besides the motion between instants


def compact_departures(scenario: Scenario, entries: list[dict], fixed: set[int]) -> list[dict]:
    """The plan's robot entries with earlier departures where they stay clear (module
    docstring); the robots in `fixed` keep theirs."""
    robots = scenario.robots
    curves = [dense_curve(r, e) for r, e in zip(robots, entries)]
    horizon = max(c.arrival for c in curves)
    steps = np.ceil((horizon + 2 * TIME_STEP) / TIME_STEP)
    if limits.exceeded("robot_instants", len(curves) * steps):
        return entries   # one robot after another, many of them: too long to compact
    t = np.arange(0.0, horizon + 2 * TIME_STEP, TIME_STEP)
    pos = [c.position_at(t) for c in curves]
    order = sorted((i for i in range(len(robots)) if i not in fixed),
                   key=lambda i: curves[i].departure)
    for k in order:
        best = _earliest(k, curves, pos, t, robots, scenario.planner.hold_for(robots[k].id))
        if best < curves[k].departure:
            curves[k] = dataclasses.replace(curves[k], departure=best)
            pos[k] = curves[k].position_at(t)
    out = []
    for e, c in zip(entries, curves):
        e = {key: v for key, v in e.items() if key != "departure"}
        if c.departure > 0.0:
            e["departure"] = float(c.departure)
        out.append(e)
    return out


def _earliest(k: int, curves, pos, t: np.ndarray, robots, hold: float = 0.0) -> float:
    """Robot k's earliest departure on the grid at which it keeps clear of every other robot's
    current motion; its present departure if none earlier is."""
    ck = curves[k]
    n_move = int(np.ceil(ck.length / ck.speed / TIME_STEP)) + 1
    own = dataclasses.replace(ck, departure=0.0).position_at(np.arange(n_move) * TIME_STEP)
    start, goal = own[0], own[-1]
    others = [j for j in range(len(curves)) if j != k]
    vk = ck.speed
    # the latest instant before which the others keep clear of k's start, and the earliest
    # after which they keep clear of its goal
    start_ok_until, goal_ok_from = len(t), 0
    need = {}
    for j in others:
        need[j] = (robots[k].safety_radius + robots[j].safety_radius + MARGIN
                   + 0.5 * (vk + curves[j].speed) * TIME_STEP)
        bad = np.flatnonzero(np.hypot(*(pos[j] - start).T) < need[j])
        if bad.size:
            start_ok_until = min(start_ok_until, int(bad[0]))
        bad = np.flatnonzero(np.hypot(*(pos[j] - goal).T) < need[j])
        if bad.size:
            goal_ok_from = max(goal_ok_from, int(bad[-1]) + 1)
    stride = max(1, int(round(COMPACT_STEP / TIME_STEP)))
    latest = int(round(ck.departure / TIME_STEP))
    first = int(np.ceil(hold / TIME_STEP - 1e-9))   # not before its turn on the spot ends
    for i0 in range(first, latest, stride):
        if i0 > start_ok_until or i0 + n_move - 1 < goal_ok_from:
            continue
        window = slice(i0, i0 + n_move)
        if all(np.all(np.hypot(*(pos[j][window] - own).T) >= need[j]) for j in others):
            return i0 * TIME_STEP
    return ck.departure
