"""What `mapp run` (and a service job) says of a scenario before it plans: poses with less
room to turn than the planner's curves need, and a seed plan left out for its size. Notes,
not refusals: such scenarios are planned."""
from __future__ import annotations

import numpy as np

from common.planner.definition import ProblemDefinition
from common.planner.scenario_geometry import geometry_of
from common.planner.seeding.seed_plan import seed_plan_skipped
from common.world.model import Scenario


def notes(scenario: Scenario) -> list[str]:
    """Every note, one line each."""
    skipped = seed_plan_skipped(scenario)
    return [*tight_poses(scenario), *([skipped] if skipped else [])]


def tight_poses(scenario: Scenario) -> list[str]:
    """One line per pose that needs a turning end but has room for none: `mapp run` says so
    before planning. Not an error (such a pose is solvable, the certificate of the generality
    benchmark says as much), but every one measured belonged to a run that found no plan
    (docs/quality.md, 2026-12-17). The points come from the scenario's shared geometry, so the
    planner that follows does not compute them again."""
    if not scenario.planner.turning_ends:
        return []
    lines = []
    planning = ProblemDefinition.of(scenario).planning   # the curves' poses, as planned
    for robot, ends in zip(planning.robots, geometry_of(planning).ends):
        for name in ends.tight:
            x, y, h = robot.start if name == "start" else robot.goal
            lines.append(f"{robot.id}'s {name} ({x:.3f}, {y:.3f}, heading "
                         f"{np.degrees(h):.1f} deg) has less room to turn than the planner's "
                         f"curves need at v_min = {robot.v_min:g} m/s; plans there may fail")
    return lines
