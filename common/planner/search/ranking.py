"""How an agent ranks its candidates: a strategy handed to its LSHADE-COP run, which sees only
(cost, ranked violation) pairs, the way pymoo wraps constraint handling around an algorithm.

* `DebRules`: Deb's rules (LSHADE-COP's own order) on the violation with each constraint
  weighted (`constraints.ranking_weights`).
* `EpsilonLevels`: in the first epochs, a candidate within an epsilon level of the accepted
  curve's violation ranks as feasible, and a step may add at most a capped cost.

`ranking_for(scenario, epoch)` picks the one an epoch uses. Why the epsilon epochs and the cap
exist, and what they were measured to do: docs/method.md and docs/quality.md (2026-12-16).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from common.compiled import njit
from common.planner.constraints import ranking_weights, weighted, weighted_pairwise
from common.planner.problem import Evaluation
from common.world.model import PlannerConfig, Scenario

# Violation added per second of cost over the epsilon epochs' cap: half a second over outranks
# any conflict (a robot's violation is at most a few tens), and a smaller excess ranks better.
_CAP_PENALTY = 100.0


class Ranking(Protocol):
    plain: bool   # ranks by the plain violation h0 + h1 + h2 (else the agent re-evaluates its best)

    def __call__(self, ev: Evaluation) -> np.ndarray:
        """The violations to rank a batch of candidates by (row 0 of the first batch is the
        accepted curve itself)."""


@dataclass(frozen=True)
class DebRules:
    weights: dict[str, float]

    @property
    def plain(self) -> bool:
        return all(w == 1.0 for w in self.weights.values())

    def __call__(self, ev: Evaluation) -> np.ndarray:
        return weighted(ev, self.weights)


def epsilon_fraction(config: PlannerConfig, epoch: int) -> float:
    """The epsilon level of `epoch`, as a fraction of the accepted curve's violation.

    Under Deb's rules alone the first robot of epoch 1 removes its whole conflict with every
    robot it meets, and in a head-on pair one robot takes the whole dodge. With an epsilon
    level (Takahama and Sakai's epsilon-constrained method) the subpopulation keeps the
    cheapest move that removes part of the conflict and leaves the rest to the other robot.
    The level falls linearly from `epsilon_level` at epoch 1 to 0 after `epsilon_epochs`, cut
    to fewer than half of the run's epochs so that a run ends with epochs of Deb's rules."""
    last = min(config.epsilon_epochs, (config.epochs - 1) // 2)
    if not 1 <= epoch <= last:
        return 0.0
    return config.epsilon_level * (1.0 - (epoch - 1) / last)


class EpsilonLevels:
    """`inner`'s ranking with an epsilon level set from the first batch (`EpsilonLevel`)."""

    plain = False

    def __init__(self, inner: DebRules, fraction: float, config: PlannerConfig):
        self.inner, self.fraction, self.config = inner, fraction, config
        self.level: EpsilonLevel | None = None

    def __call__(self, ev: Evaluation) -> np.ndarray:
        ranked = self.inner(ev)
        paired = weighted_pairwise(ev, self.inner.weights)
        if self.level is None:   # row 0 of the first batch is the accepted curve itself
            self.level = EpsilonLevel.of_accepted(self.fraction, ev, ranked, self.config, paired)
        return self.level.rank(ev, ranked, paired)


def ranking_for(scenario: Scenario, epoch: int) -> Ranking:
    """The ranking of an agent's run in `epoch` (a new object per run: an epsilon level is set
    by the run's first batch)."""
    deb = DebRules(ranking_weights(scenario))
    fraction = epsilon_fraction(scenario.planner, epoch)
    return EpsilonLevels(deb, fraction, scenario.planner) if fraction > 0.0 else deb


@dataclass(frozen=True)
class EpsilonLevel:
    """An epoch's epsilon level: fractions of the accepted curve's terms, and a cost cap."""

    total: float         # fraction x the accepted curve's ranked violation
    own: float           # fraction x its own terms, weighted (W h0 + h1)
    pairs: np.ndarray    # fraction x its pairwise terms (h2) against each other robot
    cap: float           # the accepted curve's cost + epsilon_cost_cap
    pairwise: bool

    @classmethod
    def of_accepted(cls, fraction: float, ev: Evaluation, ranked: np.ndarray,
                    cfg: PlannerConfig, paired: np.ndarray) -> "EpsilonLevel":
        """From the first batch, whose row 0 is the accepted curve (`paired`: the pairwise
        part of `ranked`, `constraints.weighted_pairwise`)."""
        return cls(fraction * float(ranked[0]), fraction * float(ranked[0] - paired[0]),
                   fraction * ev.pairs[0], float(ev.cost[0]) + cfg.epsilon_cost_cap,
                   cfg.epsilon_pairwise)

    def rank(self, ev: Evaluation, ranked: np.ndarray, paired: np.ndarray) -> np.ndarray:
        """The violations to rank by: a candidate over the cap gets _CAP_PENALTY per second
        over added to its violation, and one within epsilon ranks as feasible.

        The epsilon test sees violation plus penalty, so the cap is soft by a hair (a few
        hundredths of a second at most). Pairwise, a candidate is within epsilon only if it
        keeps at most the fraction of the accepted curve's conflict with *each* other robot
        (and of its own terms), so that every conflict is shared out; in sum, one conflict
        could be traded for another.
        """
        return epsilon_rank(ranked, ev.cost, paired, ev.pairs, self.total, self.own,
                            self.pairs, self.cap, self.pairwise, _CAP_PENALTY)


@njit(cache=True, nogil=True)
def epsilon_rank(ranked, cost, paired, pairs, total, own, pair_levels, cap, pairwise,
                 penalty):
    """EpsilonLevel.rank over a batch, compiled (one pass instead of a dozen small numpy
    ones per generation; the same operations in the same order, so the same bits). `paired`
    (P,) is each candidate's pairwise terms summed, `pairs` (P, J) them per other robot."""
    out = np.empty(ranked.shape[0])
    for p in range(ranked.shape[0]):
        over = cost[p] - cap
        penalised = ranked[p] + penalty * (over if over > 0.0 or over != over else 0.0)
        within = total > 0.0 and penalised <= total
        if within and pairwise:
            within = ranked[p] - paired[p] <= own + 1e-12
            for j in range(pairs.shape[1]):
                within = within and pairs[p, j] <= pair_levels[j] + 1e-12
        out[p] = 0.0 if within else penalised
    return out
