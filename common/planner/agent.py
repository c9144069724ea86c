"""One robot's subpopulation (`AgentCore`): given a request, it rebuilds its population by
explicit memory around the accepted best, runs LSHADE-COP against the named shared curves with
the epoch's ranking, and returns its best individual. No I/O and no state between requests
besides the scenario: `mapp-agent` and `InProcessPool` both call `run`."""
from __future__ import annotations

import time

import numpy as np

from common.blas import one_blas_thread
from common.curves.encoding import Curve
from common.planner.seeding import explicit_memory
from common.planner.search.lshade import LshadeCop
from common.planner.messages import EvolveRequest, EvolveResult, SharedCurve
from common.planner.problem import RobotProblem
from common.planner.search.ranking import ranking_for
from common.planner.scenario_geometry import ScenarioGeometry, geometry_of
from common.planner.seeding.seed_plan import initial_seed
from common.world.model import PlannerConfig, Scenario


def epoch_evaluations(config: PlannerConfig, epoch: int) -> int:
    """Evaluations per robot in `epoch` (>= 1): `evaluations`, and `extra_budget` times as
    many in the extra epochs that run while the plan fails the dense check."""
    if epoch <= config.epochs:
        return config.evaluations
    return int(round(config.evaluations * config.extra_budget))


def agent_rng(seed: int, robot: int, epoch: int) -> np.random.Generator:
    return np.random.default_rng([seed, robot, epoch])


class AgentCore:
    """One robot's subpopulation. Holds no state between requests besides the scenario."""

    def __init__(self, scenario: Scenario, robot: int, geometry: ScenarioGeometry | None = None):
        self.scenario = scenario
        self.robot = robot
        self.geometry = geometry or geometry_of(scenario)
        self.encoding = self.geometry.encodings[robot]

    def initial_reference(self) -> SharedCurve:
        return SharedCurve(self.robot, 0, self.encoding.straight_reference())

    def explicit_memory(self, reference: Curve, rng: np.random.Generator, size: int,
                        epoch: int = 1, planned: Curve | None = None) -> np.ndarray:
        """A population around and including the accepted best (common.planner.seeding.explicit_memory)."""
        return explicit_memory.population(self.geometry, self.robot, reference, rng, size, epoch,
                                          planned, self._bounds(epoch, reference, planned))

    def _bounds(self, epoch: int, reference: Curve | None = None, planned: Curve | None = None
                ) -> tuple[np.ndarray, np.ndarray]:
        """Decision bounds of a run: the displacements' are widened by `initial_spread` at
        epoch 0, by `restart_spread` after, and as far as it takes to reach the robot's route
        seeds (and its curve in the seed plan) from the reference: on a map a route through
        the doors runs metres from the straight line, and a seed cut back into the box would
        run through the walls."""
        lo, hi = self.encoding.lower.copy(), self.encoding.upper.copy()
        cfg = self.scenario.planner
        spread = cfg.initial_spread if epoch == 0 else cfg.restart_spread
        enc = self.encoding
        d = 2 * enc.n_free
        lo[:d] *= spread
        hi[:d] *= spread
        if reference is None:
            return lo, hi
        free0 = reference.control_points[enc.free_slice]
        targets = [free for free, _ in (self.geometry.guide(self.robot) or [])]
        if planned is not None:
            targets.append(planned.control_points[enc.free_slice])
        for free in targets:
            disp = (np.asarray(free) - free0).ravel()
            lo[:d] = np.minimum(lo[:d], disp - 0.1 * np.abs(disp))
            hi[:d] = np.maximum(hi[:d], disp + 0.1 * np.abs(disp))
        return lo, hi

    def run(self, request: EvolveRequest) -> EvolveResult:
        started = time.process_time()
        one_blas_thread()
        cfg = self.scenario.planner
        rng = agent_rng(cfg.seed, self.robot, request.epoch)
        reference = request.reference.curve
        if request.routes is not None:
            self.geometry.adopt_guide(self.robot, request.routes)
        planned = None
        if request.epoch == 0:
            # Nothing is shared before the first epoch: initialisation (lines 3-5) evaluates
            # each robot on its own, except against the others' curves in the seed plan that
            # it resolved (common.planner.seeding.seed_plan), sent by the coordinator.
            seed = request.seed or initial_seed(self.geometry, self.robot)
            others, planned = dict(seed.others), seed.planned
        else:
            others = {o.robot: o.curve for o in request.others if o.robot != self.robot}
        problem = RobotProblem(self.geometry, self.robot, reference, others)
        # a path with more free points than the scenario's gets a population and a budget
        # as many times larger as its decision vector (as many generations per run)
        size = cfg.population_for(self.encoding.robot.id)
        population = self.explicit_memory(reference, rng, size, request.epoch, planned)
        # Initialisation only evaluates its population; every epoch then runs the full budget.
        scaled = epoch_evaluations(cfg, request.epoch) * size // cfg.population
        budget = size if request.epoch == 0 else max(scaled, size)
        lower, upper = self._bounds(request.epoch, reference, planned)
        solver = LshadeCop(lower, upper, max_nfe=budget, rng=rng,
                           pop_init=size, initial_population=population)
        ranking = ranking_for(self.scenario, request.epoch)
        trace = []
        while not solver.done:
            x = solver.ask()
            ev = problem.evaluate(x)
            solver.tell(ev.cost, ranking(ev))
            trace.append((float(solver.best_cost), float(solver.best_violation)))  # ranked
        curve = self.encoding.curve(solver.best_x, reference)
        cost, violation = float(solver.best_cost), float(solver.best_violation)
        if not ranking.plain:   # report the plain violation h0 + h1 + h2 of the best
            best = problem.evaluate(np.asarray(solver.best_x)[None, :])
            cost, violation = float(best.cost[0]), float(best.violation[0])
        return EvolveResult(request.epoch, self.robot, curve, cost, violation, int(solver.nfe),
                            time.process_time() - started, tuple(trace))
