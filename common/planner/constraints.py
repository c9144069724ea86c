"""The planner's constraints as data: what each one measures, its weight in an agent's ranking,
the one sum that makes a violation, and the distances each one requires.

Every term is a shortfall summed over samples (or instants), zero exactly when the constraint
holds at every one of them:

* h0, clearance: rho + separation margin + half the gap to the neighbouring samples, from
  walls and obstacles (`clearance_needed`);
* h1, curvature: kappa <= (1 - curvature margin) omega_max / v, with refinement between samples;
* h2, temporal separation: rho_i + rho_j + separation margin + dt (v_i + v_j) / 2 between two
  robots at every instant t_k = k dt until both rest (`separation_needed`), per pair.

`RobotProblem` (its compiled and numpy paths), the coordinator's `SolutionEvaluator` and the
report read these; `mapp validate` (common.plans.validate) checks plans on its own on purpose.
Adding a constraint: a `Constraint` here, its term in `RobotProblem.evaluate` (the kernel or
numpy code that measures it) and in `violation`.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from common.world.model import PlannerConfig, Scenario


@dataclass(frozen=True)
class Constraint:
    field: str       # its term's name on `Evaluation`
    symbol: str      # the paper's name
    pairwise: bool   # a term per pair of robots (both robots of the pair see it)
    what: str


CONSTRAINTS = (
    Constraint("clearance", "h0", False, "distance to walls and obstacles at least rho"),
    Constraint("curvature", "h1", False, "curvature at most omega_max / v"),
    Constraint("temporal", "h2", True, "distance to every other robot at least rho_i + rho_j"),
)


def violation(h0, h1, h2):
    """The violation of eq. 7: the plain sum of the terms (the acceptance rule, the plan's
    `feasible` before the dense check, the report)."""
    return h0 + h1 + h2


def ranking_weights(scenario: Scenario) -> dict[str, float]:
    """Each term's weight in the violation an agent ranks its candidates by.

    With obstacles the clearance weighs `clearance_weight` (W): a robot must not buy separation
    from another by cutting into an obstacle. h2 is seen by both robots of a pair, so both keep
    working on it; h0 only by the robot that took it. Without obstacles (walls only) every
    weight is 1 (W = 10 measured worse there: docs/quality.md)."""
    w = scenario.planner.clearance_weight if scenario.obstacles else 1.0
    return {"clearance": w, "curvature": 1.0, "temporal": 1.0}


def weighted(ev, weights: dict[str, float]) -> np.ndarray:
    """The violation of an `Evaluation` with its terms weighted: the plain violation plus
    (w - 1) x each term whose weight is not 1 (so that unit weights give the plain violation
    bit for bit)."""
    out = ev.violation
    for c in CONSTRAINTS:
        w = weights[c.field]
        if w != 1.0:
            out = out + (w - 1.0) * getattr(ev, c.field)
    return out


def clearance_needed(safety_radius: float, config: PlannerConfig) -> float:
    """The clearance a sample must keep before its half gap is added: rho + separation margin."""
    return safety_radius + config.separation_margin


def separation_needed(rho_a, rho_b, speed_a, speed_b, config: PlannerConfig):
    """The distance two robots must keep at an instant of the temporal grid: rho_a + rho_b +
    separation margin + half of what both can cover in a time step (their relative position
    moves at most (v_a + v_b) dt between instants). Arrays broadcast."""
    return rho_a + rho_b + config.separation_margin + 0.5 * config.time_step * (speed_a + speed_b)
