"""What a run of a scenario will allocate, estimated from the scenario alone and checked
against common.world.limits before anything starts (`check_run`), and the cap the planner's
time grid keeps to whatever its candidates do (`time_grid_cap`).

The planner's largest tables grow with its time grid: every robot's position at every instant
t_k = k time_step until the last robot arrives. That horizon is estimated as the latest
departure a robot may choose (ScenarioGeometry.departure_max) plus the slowest trip: twice
the start-goal distance plus half the workspace's perimeter, at v_min. Plans of the paper's
scenarios arrive well within it (tests/test_limits.py).
"""
from __future__ import annotations

import math

from common.world import limits
from common.world.document import ScenarioError
from common.world.model import Scenario

# ScenarioGeometry.departure_max: a robot waits at most as long as the slowest other takes to
# drive 1.5 x its start-goal distance at v_min (common.planner.scenario_geometry)
_DEPARTURE_TRIPS = 1.5
_CAP_FACTOR = 2   # the time grid's cap, in estimated horizons (`time_grid_cap`)


def distance(robot) -> float:
    return math.hypot(robot.goal[0] - robot.start[0], robot.goal[1] - robot.start[1])


def latest_departure(scenario: Scenario) -> float:
    """The latest departure any robot may choose (0 without departure variables)."""
    cfg = scenario.planner
    if len(scenario.robots) < 2 or not cfg.departures:
        return 0.0
    return (max(_DEPARTURE_TRIPS * distance(r) / r.v_min for r in scenario.robots)
            + cfg.time_step + max((t for _, t in cfg.holds), default=0.0))


def slowest_trip(scenario: Scenario) -> tuple[float, int]:
    """The estimated longest travel time (s) and the robot it belongs to."""
    ws = scenario.workspace
    detour = ws.width + ws.height
    times = [(2.0 * distance(r) + detour) / r.v_min for r in scenario.robots]
    k = max(range(len(times)), key=times.__getitem__)
    return times[k], k


def horizon(scenario: Scenario) -> float:
    """The estimated longest time a plan of `scenario` spans (s)."""
    return latest_departure(scenario) + slowest_trip(scenario)[0]


def time_samples(scenario: Scenario) -> int:
    """Instants of the planner's time grid over the estimated horizon."""
    return int(min(math.ceil(horizon(scenario) / scenario.planner.time_step), 1e18)) + 1


def time_grid_cap(scenario: Scenario) -> float:
    """The latest instant (s) the planner's temporal check looks at: `_CAP_FACTOR` estimated
    horizons. Candidates arriving later (a path drifted far out of the workspace) are compared
    up to it only; no plan of the paper's scenarios comes near it."""
    return _CAP_FACTOR * horizon(scenario)


def _blame(scenario: Scenario) -> tuple[str, str]:
    """The field most responsible for a long time grid, and the words for it."""
    cfg = scenario.planner
    _, k = slowest_trip(scenario)
    robot = scenario.robots[k]
    step = f"time_step {cfg.time_step:g} s"
    if cfg.time_step < 0.1:   # below the default: the step is the cause
        return "planner.time_step", f"{step} (with v_min {robot.v_min:g} m/s)"
    return f"robots[{k}].v_min", f"v_min {robot.v_min:g} m/s (robot {robot.id!r}) with {step}"


def check_run(scenario: Scenario, file: str) -> None:
    """Refuse (ScenarioError) a scenario whose run would allocate more than the limits allow:
    the planner's time grid, its positions of all robots, the dense check's clearance work.
    Robots alone have no time grid."""
    n = len(scenario.robots)
    field, cause = _blame(scenario)
    if n >= 2:
        k = time_samples(scenario)
        reason = (limits.exceeded("time_samples", k, cause)
                  or limits.exceeded("robot_instants", n * k, f"{n} robots x {limits.size_text(k)}"
                                                          f" instants ({cause})", "make"))
        if reason:
            raise ScenarioError(file, field, reason + "; a larger time_step or v_min shortens "
                                                      "it")
    from common.plans.validate import clearance_work
    reason = clearance_work(scenario)
    if reason:
        raise ScenarioError(file, "obstacles", reason)
