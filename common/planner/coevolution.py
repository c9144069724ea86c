"""Algorithm 1's coordinator side (`Coevolution`: ring order, acceptance rule, history) and
its driver (`run_coevolution`), which hands requests to an `AgentPool`: a direct call in one
process (`InProcessPool`) or a zenoh round trip (coordinator/pool.py). No I/O here.

The messages are in common.planner.messages, the agent in common.planner.agent.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable, Protocol

import numpy as np

from common.blas import one_blas_thread
from common.planner.agent import AgentCore
from common.planner.definition import ProblemDefinition
from common.planner.messages import EvolveRequest, EvolveResult, SharedCurve
from common.planner.scenario_geometry import ScenarioGeometry, geometry_of
from common.planner.seeding.free_points import with_enough_free_points
from common.planner.seeding.seed_plan import initial_seed
from common.planner.solution import SolutionEvaluator, SolutionTerms
from common.plans.plan import make_plan
from common.plans.validate import run_violations
from common.world.model import Scenario

_ORDER_STREAM = 0x0DE5  # keeps the coordinator's random stream apart from the agents'


class AgentPool(Protocol):
    """Runs requests on the agents and tells them the coordinator's decisions."""

    def evolve(self, requests: list[EvolveRequest]) -> list[EvolveResult]:
        """Run the requests (possibly concurrently); results in request order."""

    def decided(self, result: EvolveResult, accepted: bool, version: int) -> None:
        """The candidate `result` was accepted as `version` of its robot's shared curve, or not."""

    def epoch_done(self, record: "EpochRecord") -> None:
        """An epoch is closed (agents re-publish their shared curves)."""


class InProcessPool:
    """The reference transport: every agent is an object in this process."""

    def __init__(self, scenario: Scenario, geometry: ScenarioGeometry | None = None):
        # the scenario as the coordinator plans it (Coevolution: the same free points)
        scenario, _ = with_enough_free_points(scenario)
        geometry = geometry or geometry_of(scenario)
        self.agents = [AgentCore(scenario, i, geometry) for i in range(len(scenario.robots))]

    def evolve(self, requests: list[EvolveRequest]) -> list[EvolveResult]:
        return [self.agents[r.robot].run(r) for r in requests]

    def decided(self, result: EvolveResult, accepted: bool, version: int) -> None:
        pass

    def epoch_done(self, record: "EpochRecord") -> None:
        pass


@dataclass
class EpochRecord:
    epoch: int
    cost: float
    violation: float
    order: list[int]
    accepted: list[int]
    wall_s: float = 0.0
    robot_costs: list[float] = field(default_factory=list)
    robot_violations: list[float] = field(default_factory=list)


class Coevolution:
    """The coordinator's side of Algorithm 1: order, acceptance, explicit-memory bookkeeping."""

    def __init__(self, scenario: Scenario, schedule: str | None = None):
        # the robots' motions, and the forward unicycles the search plans for them
        self.definition = ProblemDefinition.of(scenario)
        # the paths' free points: the scenario's, more where its route seeds need them
        scenario, self.grew_free_points = with_enough_free_points(self.definition.planning)
        self.scenario = scenario
        self.schedule = schedule or scenario.planner.schedule
        if self.schedule not in ("ring", "parallel"):
            raise ValueError(f"unknown schedule {self.schedule!r}")
        self.geometry = geometry_of(scenario)
        self.solutions = SolutionEvaluator(self.geometry)
        self.n = len(scenario.robots)
        self.shared = [SharedCurve(i, 0, enc.straight_reference())
                       for i, enc in enumerate(self.geometry.encodings)]
        self.cost = float("inf")
        self.violation = float("inf")
        self.epoch = -1            # last completed epoch
        self.history: list[EpochRecord] = []
        self.evaluations = 0
        self._dense: tuple | None = None    # (shared versions, the dense check's violations)

    # --- requests -------------------------------------------------------------------------
    def restore(self, shared: list[SharedCurve], *, epoch: int, cost: float, violation: float,
                evaluations: int, history: list["EpochRecord"]) -> None:
        """Resume from a checkpoint (common.planner.checkpoint): the accepted curves and the
        record of the epochs so far."""
        self.shared, self.epoch, self.evaluations = shared, epoch, evaluations
        self.cost, self.violation, self.history = cost, violation, history

    def request(self, robot: int, epoch: int, snapshot: list[SharedCurve]) -> EvolveRequest:
        others = tuple(s for s in snapshot if s.robot != robot)
        seed = initial_seed(self.geometry, robot) if epoch == 0 else None
        return EvolveRequest(epoch, robot, self.shared[robot], others, seed,
                             self.geometry.known_guide(robot))

    def prepare(self) -> None:
        """Compute now what epoch 0's requests need, the seed plan and with it every robot's
        route seeds (seconds in a large cluttered arena), e.g. while the agents start."""
        if self.epoch < 0:
            initial_seed(self.geometry, 0)

    def order(self, epoch: int) -> list[int]:
        rng = np.random.default_rng([self.scenario.planner.seed, _ORDER_STREAM, epoch])
        return [int(i) for i in rng.permutation(self.n)]

    # --- decisions ------------------------------------------------------------------------
    def evaluate(self, shared: list[SharedCurve]) -> SolutionTerms:
        one_blas_thread()
        return self.solutions.evaluate([s.curve for s in shared])

    def absorb_initial(self, results: list[EvolveResult]) -> EpochRecord:
        """Lines 5-7: the initial bests form the first complete solution, unconditionally."""
        for r in results:
            self.shared[r.robot] = SharedCurve(r.robot, 1, r.curve)
            self.evaluations += r.evaluations
        terms = self.evaluate(self.shared)
        self.cost, self.violation = terms.cost, terms.violation
        return self._close_epoch(0, list(range(self.n)), list(range(self.n)), terms)

    def consider(self, result: EvolveResult) -> bool:
        """Line 14: accept the candidate if the complete solution does not get worse."""
        self.evaluations += result.evaluations
        trial = list(self.shared)
        version = self.shared[result.robot].version + 1
        trial[result.robot] = SharedCurve(result.robot, version, result.curve)
        terms = self.evaluate(trial)
        cost, violation = terms.cost, terms.violation
        feasible_better = cost <= self.cost and violation == 0.0 and self.violation == 0.0
        less_violating = violation <= self.violation and self.violation > 0.0
        if feasible_better or less_violating:
            self.shared = trial
            self.cost, self.violation = cost, violation
            return True
        return False

    def acceptance_order(self, results: list[EvolveResult]) -> list[EvolveResult]:
        """Parallel schedule: the order in which line 14 considers the epoch's candidates.

        They were evolved side by side against the same snapshot, so one can undo another (two
        robots dodging the same way). Each is judged alone in the complete solution and the best
        by Deb's order (violation, then cost) goes first, so that of two conflicting candidates
        the weaker is the one turned down; ties keep the epoch's random order (docs/quality.md:
        the acceptance order of the parallel schedule).
        """
        def alone(result: EvolveResult) -> tuple[float, float]:
            trial = list(self.shared)
            trial[result.robot] = SharedCurve(result.robot, -1, result.curve)
            terms = self.evaluate(trial)
            return (terms.violation, terms.cost)

        return sorted(results, key=alone)

    def close_epoch(self, epoch: int, order: list[int], accepted: list[int]) -> EpochRecord:
        return self._close_epoch(epoch, order, accepted, self.evaluate(self.shared))

    def _close_epoch(self, epoch, order, accepted, terms: SolutionTerms) -> EpochRecord:
        record = EpochRecord(epoch, self.cost, self.violation, order, accepted,
                             robot_costs=list(terms.costs), robot_violations=list(terms.violations))
        self.history.append(record)
        self.epoch = epoch
        return record

    @property
    def feasible(self) -> bool:
        return self.violation == 0.0

    @property
    def epochs_to_feasible(self) -> int | None:
        return next((h.epoch for h in self.history if h.violation == 0.0), None)

    def plan(self) -> dict:
        """The mapp-plan/1 document of the accepted complete solution, `feasible` as the
        planner's own (sampled) check says; `dense_violations` judges it."""
        curves = [s.curve for s in self.shared]
        plan = make_plan(self.scenario, curves, self.solutions.lengths(curves),
                         seed=self.scenario.planner.seed, feasible=self.feasible,
                         cost=self.cost, violation=self.violation)
        return self.definition.lift(plan, self.scenario)

    @property
    def checked_scenario(self) -> Scenario:
        """The scenario as planned with the user's robots (their motion models): what the
        plan says and the dense check judges (`scenario` itself for unicycles)."""
        return self.definition.checked(self.scenario)

    def dense_check(self, plan: dict | None = None) -> list:
        """The violations (common.plans.validate.Violation) the dense check of `mapp validate`
        finds in the accepted complete solution (`plan`: its document, if already made);
        remembered until a candidate is accepted, so the run's verdict and its report share
        one check."""
        key = tuple(s.version for s in self.shared)
        if self._dense is None or self._dense[0] != key:
            plan = plan or self.plan()
            self._dense = (key, run_violations(plan, self.checked_scenario))
        return self._dense[1]

    def dense_violations(self, plan: dict | None = None) -> list[str]:
        """The messages of `dense_check`."""
        return [v.message for v in self.dense_check(plan)]


def run_epoch(coevo: Coevolution, pool: AgentPool, epoch: int) -> EpochRecord:
    order = coevo.order(epoch)
    accepted = []

    def decide(result: EvolveResult) -> None:
        ok = coevo.consider(result)
        pool.decided(result, ok, coevo.shared[result.robot].version)
        if ok:
            accepted.append(result.robot)

    if coevo.schedule == "ring":
        for robot in order:
            # Each agent sees what was accepted before it in this epoch.
            (result,) = pool.evolve([coevo.request(robot, epoch, coevo.shared)])
            decide(result)
    else:
        snapshot = list(coevo.shared)
        results = coevo.acceptance_order(
            pool.evolve([coevo.request(robot, epoch, snapshot) for robot in order]))
        order = [r.robot for r in results]   # the order the candidates were considered in
        for result in results:
            decide(result)
    record = coevo.close_epoch(epoch, order, accepted)
    pool.epoch_done(record)
    return record


def run_coevolution(coevo: Coevolution, pool: AgentPool,
                    on_epoch: Callable[[EpochRecord], None] | None = None) -> Coevolution:
    """Algorithm 1 from wherever `coevo` stands (a fresh one, or one resumed from a checkpoint)."""
    started = time.perf_counter()
    if coevo.epoch < 0:
        results = pool.evolve([coevo.request(i, 0, coevo.shared) for i in range(coevo.n)])
        record = coevo.absorb_initial(results)
        for result in results:
            pool.decided(result, True, coevo.shared[result.robot].version)
        pool.epoch_done(record)
        record.wall_s = time.perf_counter() - started
        if on_epoch:
            on_epoch(record)
    cfg = coevo.scenario.planner
    epoch = coevo.epoch + 1
    # `epochs` epochs, then up to `extra_epochs` more (at `extra_budget` x the evaluations)
    # while the plan fails the dense check: the budget grows only where it is needed, and a
    # run whose plan passes by then is unchanged
    while epoch <= cfg.epochs or (epoch <= cfg.epochs + cfg.extra_epochs and not coevo.feasible
                                  and coevo.dense_violations()):
        record = run_epoch(coevo, pool, epoch)
        record.wall_s = time.perf_counter() - started
        if on_epoch:
            on_epoch(record)
        epoch += 1
    return coevo
