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
Adding a constraint is adding its `Constraint` to CONSTRAINTS: its name, weight and `measure`
(a function of a population's sample). The problem, the sum, the weighting, the ranking and
the coordinator's complete solutions take it from there.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Mapping

import numpy as np

from common.world.model import PlannerConfig, Scenario
from common.plans.ramp import schedule_gap


def _unit_weight(scenario: Scenario) -> float:
    return 1.0


def _clearance_weight(scenario: Scenario) -> float:
    """With obstacles the clearance weighs `clearance_weight` (W): a robot must not buy
    separation from another by cutting into an obstacle. Without obstacles (walls only) it
    weighs 1 (W = 10 measured worse there: docs/quality.md)."""
    return scenario.planner.clearance_weight if scenario.has_obstacles else 1.0


def _clearance(sample) -> np.ndarray:
    return sample.fused["clearance"]   # measured with the samples, in kernels.own_terms


def _curvature(sample) -> np.ndarray:
    return sample.fused["curvature"]   # measured with the samples, in kernels.own_terms


def _temporal(sample) -> np.ndarray:
    return sample.problem.temporal_pairs(sample)   # (P, J), temporal_kernels


@dataclass(frozen=True)
class Constraint:
    field: str       # its term's name in `Evaluation.terms`
    symbol: str      # the paper's name
    pairwise: bool   # a term per pair of robots (both robots of the pair see it)
    what: str
    # its term for a population (problem.PopulationSample -> (P,), pairwise (P, J): against
    # each other robot of the problem, in robot order; a pairwise term depends on the two
    # robots' curves alone, so that the coordinator can measure it pair by pair); zero
    # exactly where it holds
    measure: Callable[..., np.ndarray]
    weight: Callable[[Scenario], float] = _unit_weight   # in an agent's ranking


SEPARATION = "temporal"   # h2, which the coordinator sums incrementally (solution.py)

CONSTRAINTS = (
    Constraint("clearance", "h0", False, "distance to walls and obstacles at least rho",
               _clearance, _clearance_weight),
    Constraint("curvature", "h1", False, "curvature at most omega_max / v", _curvature),
    # h2 is seen by both robots of a pair, so both keep working on it
    Constraint(SEPARATION, "h2", True, "distance to every other robot at least rho_i + rho_j",
               _temporal),
)


def violation(terms: Mapping[str, np.ndarray], pairwise: bool | None = None) -> np.ndarray:
    """The violation of eq. 7: the plain sum of the terms, in the order of CONSTRAINTS (the
    acceptance rule, the plan's `feasible` before the dense check, the report). With
    `pairwise` True (False) only the pairwise (own) terms, zeros where there are none."""
    out = None
    for c in CONSTRAINTS:
        if pairwise is None or c.pairwise == pairwise:
            out = terms[c.field] if out is None else out + terms[c.field]
    return np.zeros_like(next(iter(terms.values()))) if out is None else out


def ranking_weights(scenario: Scenario) -> dict[str, float]:
    """Each term's weight in the violation an agent ranks its candidates by."""
    return {c.field: c.weight(scenario) for c in CONSTRAINTS}


def weighted(ev, weights: dict[str, float]) -> np.ndarray:
    """The violation of an `Evaluation` with its terms weighted: the plain violation plus
    (w - 1) x each term whose weight is not 1 (so that unit weights give the plain violation
    bit for bit)."""
    out = ev.violation
    for c in CONSTRAINTS:
        w = weights[c.field]
        if w != 1.0:
            out = out + (w - 1.0) * ev.terms[c.field]
    return out


def weighted_pairwise(ev, weights: dict[str, float]) -> np.ndarray:
    """The pairwise terms' part of `weighted`: each pairwise term times its weight (the term
    itself at weight 1)."""
    scaled = {c.field: ev.terms[c.field] if weights[c.field] == 1.0
              else weights[c.field] * ev.terms[c.field] for c in CONSTRAINTS if c.pairwise}
    return violation(scaled, pairwise=True) if scaled else np.zeros_like(ev.cost)


def clearance_needed(safety_radius: float, config: PlannerConfig) -> float:
    """The clearance a sample must keep before its half gap is added: rho + separation margin."""
    return safety_radius + config.separation_margin


def boxes_apart(box_a, box_b, needed: float) -> bool:
    """Whether everything in the box (xmin, ymin, xmax, ymax) box_a stays farther than
    `needed` (with a micrometre to spare for rounding) from everything in box_b: two robots
    whose positions stay in them never come within `needed`, and every excess of `needed` over
    their distance is exactly 0."""
    gx = max(0.0, box_a[0] - box_b[2], box_b[0] - box_a[2])
    gy = max(0.0, box_a[1] - box_b[3], box_b[1] - box_a[3])
    return gx * gx + gy * gy > (needed + 1e-6) ** 2


def separation_needed(rho_a, rho_b, speed_a, speed_b, config: PlannerConfig,
                      a_max_a: float | None = None, a_max_b=None):
    """The distance two robots must keep at an instant of the temporal grid: rho_a + rho_b +
    separation margin + half of what both can cover in a time step (their relative position
    moves at most (v_a + v_b) dt between instants). Arrays broadcast.

    A robot with an acceleration limit (`a_max_*`; an array of them, NaN for none, for b) adds
    its schedule gap v^2 / (2 a_max): the planner times its candidates at constant speed, the
    plan promises the ramped schedule, and that is never farther than the gap from the other
    (common.plans.ramp). Without limits nothing is added (plans are as they were)."""
    need = rho_a + rho_b + config.separation_margin + 0.5 * config.time_step * (speed_a + speed_b)
    if a_max_a is not None:
        need = need + schedule_gap(speed_a, a_max_a)
    if a_max_b is not None:
        gap_b = schedule_gap(speed_b, a_max_b)
        need = need + (np.nan_to_num(gap_b) if isinstance(gap_b, np.ndarray) else gap_b)
    return need


def ramp_limits(a_max: list[float | None]) -> np.ndarray | None:
    """Robots' a_max as separation_needed takes them for b: None if no robot has one, else an
    array with NaN where a robot has none."""
    if all(a is None for a in a_max):
        return None
    return np.array([np.nan if a is None else a for a in a_max], dtype=float)
