"""Algorithm 1 (co-evolutionary LSHADE-COP) as two plain objects that exchange plain messages.

`AgentCore` is one robot's subpopulation: given a request it rebuilds its population by
explicit memory around the accepted best, runs LSHADE-COP against the named shared curves and
returns its best individual. `Coevolution` is the coordinator: ring order, acceptance rule,
history. Neither does any I/O; `run_coevolution` drives them through an `AgentPool`, which is
a direct call in one process (`InProcessPool`) or a zenoh round trip (coordinator/).

Versions: every robot's shared curve carries a version. Version 0 is the straight reference
(known to everyone from the scenario), version 1 the best of the initial population, and every
accepted candidate increments it. A request names the exact versions an agent must use.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable, Protocol

import numpy as np

from .blas import one_blas_thread
from .encoding import Curve
from .lshade import LshadeCop
from .model import PlannerConfig, Scenario
from .problem import Evaluation, RobotProblem, ScenarioGeometry, geometry_of
from .seed_plan import seed_plan
from .solution import SolutionEvaluator, SolutionTerms

_ORDER_STREAM = 0x0DE5  # keeps the coordinator's random stream apart from the agents'
# Violation added per second of cost over the epsilon epochs' cap: half a second over outranks
# any conflict (a robot's violation is at most a few tens), and a smaller excess ranks better.
_CAP_PENALTY = 100.0


@dataclass(frozen=True)
class SharedCurve:
    robot: int
    version: int
    curve: Curve


@dataclass(frozen=True)
class InitialSeed:
    """Epoch 0's part of the seed plan for one robot: its planned curve, and the other robots'
    planned curves it is evaluated against (the pairs the plan resolved)."""

    planned: Curve | None
    others: tuple[tuple[int, Curve], ...]


@dataclass(frozen=True)
class EvolveRequest:
    """Run the subpopulation of `robot` in `epoch` (epoch 0 = initialise and evaluate only)."""

    epoch: int
    robot: int
    reference: SharedCurve          # the accepted best of this robot (version 0 at epoch 0)
    others: tuple[SharedCurve, ...]  # the shared curves to evaluate against
    # Epoch 0: the coordinator's seed plan, computed once for the team (every agent computing
    # it needs every robot's route seeds: N x N route searches). None: the agent computes it.
    seed: InitialSeed | None = None


def initial_seed(geometry: ScenarioGeometry, robot: int) -> InitialSeed:
    """`robot`'s part of the scenario's seed plan (nothing where the planner uses none)."""
    plan = seed_plan(geometry) if geometry.config.seed_plan else None
    others = plan.resolved_others(robot) if plan else {}
    planned = plan.curves[robot] if others else None
    return InitialSeed(planned, tuple(sorted(others.items())))


@dataclass(frozen=True)
class EvolveResult:
    epoch: int
    robot: int
    curve: Curve
    cost: float         # this robot's own cost
    violation: float    # this robot's own violation against the requested others
    evaluations: int
    cpu_s: float
    trace: tuple[tuple[float, float], ...] = ()  # best (cost, violation) per generation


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

    def _lateral(self) -> np.ndarray:
        """Unit normal of the robot's straight chord (between its inner orientation points)."""
        enc = self.encoding
        chord = enc.fixed_points[enc.inner_goal] - enc.fixed_points[enc.inner_start]
        chord = chord / max(float(np.hypot(*chord)), 1e-12)
        return np.array([-chord[1], chord[0]])

    def explicit_memory(self, reference: Curve, rng: np.random.Generator, size: int,
                        epoch: int = 1, planned: Curve | None = None) -> np.ndarray:
        """A population around and including the accepted best (Algorithm 1, line 20).

        Row 0 is the accepted best itself (zero displacement). The rest is split in two:

        * local rows: the best perturbed at a per-row scale drawn log-uniformly over two decades.
          With ~15 generations per run the population has to already hold fine steps (a few mm,
          to shave a detour) and coarse ones (tens of cm, to change how a robot dodges); one
          fixed sigma gave either. Weights are perturbed in log space (they act by ratios) and
          the speed only slightly around the best: the optimum sits at v_max nearly always, and
          uniform speeds wasted half the population on slow, costly candidates.
        * detour rows (fraction `reinit_uniform`): smooth lateral bends of all free points
          together (two sine modes across the free points plus a little noise). Getting around
          an obstacle or another robot needs neighbouring points to move the same way; i.i.d.
          uniform displacements are mostly wiggles that hit the curvature bound.

        At epoch 0 (evaluation only) the bends reach `initial_spread` times the displacement
        bound, so that the straight line - which crosses obstacles in scenario 3 - is not the only
        route the first shared curves can take. `planned` (epoch 0, this robot's curve in the
        `common.seed_plan.SeedPlan`) replaces the last row. A departure time, where the
        encoding has one, is appended by `_departure_column`.
        """
        cfg = self.scenario.planner
        enc = self.encoding
        n, lo, hi = enc.n_free, enc.lower, enc.upper
        bound = enc.displacement_bound * (cfg.initial_spread if epoch == 0 else 1.0)
        best = enc.encode_at_reference(reference)[: enc.speed_index + 1]
        rows = size - 1
        n_detour = int(round(cfg.reinit_uniform * rows))
        n_local = rows - n_detour
        w_best, v_best = best[2 * n: 3 * n], best[-1]
        v_lo, v_hi = lo[-1], hi[-1]

        # local rows
        scale = np.exp(rng.uniform(np.log(0.01), 0.0, size=(n_local, 1)))
        disp = rng.normal(size=(n_local, 2 * n)) * (cfg.reinit_sigma * 2.0 * bound) * scale
        logw = np.log(w_best) + rng.normal(size=(n_local, n)) * 0.7 * scale
        speed = v_best + rng.normal(size=(n_local, 1)) * (v_hi - v_lo) * 0.3 * scale
        local = np.hstack([disp, np.exp(logw), speed])

        # detour rows: lateral profile a1 sin(pi t) + a2 sin(2 pi t) at the free points
        t = np.arange(1, n + 1) / (n + 1)
        a = rng.uniform(-1.0, 1.0, size=(n_detour, 2)) * bound * np.array([1.0, 0.5])
        profile = a[:, :1] * np.sin(np.pi * t) + a[:, 1:] * np.sin(2 * np.pi * t)  # (R, n)
        offset = profile[..., None] * self._lateral()                               # (R, n, 2)
        offset = offset + rng.normal(size=offset.shape) * 0.05 * bound
        logw = np.log(w_best) + rng.normal(size=(n_detour, n)) * 0.3
        speed = np.where(rng.random((n_detour, 1)) < 0.25,
                         rng.uniform(v_lo, v_hi, size=(n_detour, 1)), v_best)
        detour = np.hstack([offset.reshape(n_detour, 2 * n), np.exp(logw), speed])

        if epoch > 0 and cfg.reinit_restart > 0:
            # Restart rows: a fraction of the detour rows bend around the robot's base route (the
            # straight line, or a free-space route seed with obstacles) instead of around the best.
            # A detour taken in the first epochs against shared curves that have since moved is
            # otherwise kept for good: in scenario1-4 seed 4, r4 kept a 333 cm S-bend while a
            # 307 cm path was feasible against the final shared curves (found by a long LSHADE run
            # from the straight line), too far from the S-bend for the local rows.
            bases = [(f, w) for f, w in (self.geometry.guide(self.robot) or [])] or [
                (enc.straight_reference().control_points[enc.free_slice], np.ones(n))]
            free0 = reference.control_points[enc.free_slice]
            n_restart = int(round(cfg.reinit_restart * n_detour))
            for r in range(n_restart):
                free, weights = bases[r % len(bases)]
                row = detour[r]
                row[: 2 * n] += (free - free0).ravel()
                row[2 * n: 3 * n] = weights * np.exp(rng.normal(size=n) * 0.1)
        pop = np.vstack([best[None, :], local, detour])
        seeds = self.geometry.guide(self.robot) if epoch == 0 else None
        if seeds:
            # Half of the initial population is built around free-space route seeds (see
            # ScenarioGeometry.guide, one per route): each seed itself plus local
            # perturbations around it.
            m = rows // (2 * len(seeds))
            free0 = reference.control_points[enc.free_slice]
            speeds = self.geometry.seed_speeds(self.robot)
            for j, (free, weights) in enumerate(seeds):
                guided = best.copy()
                guided[: 2 * n] = (free - free0).ravel()
                guided[2 * n: 3 * n] = weights
                # at most the speed whose turning radius the seed's tightest turn needs
                guided[-1] = min(guided[-1], speeds[j])
                a = 1 + j * m
                pop[a: a + m] = guided + (pop[a: a + m] - best) * 0.5
                pop[a] = guided
        if planned is not None:
            pop[-1, : 2 * n] = (planned.control_points[enc.free_slice]
                                - reference.control_points[enc.free_slice]).ravel()
            pop[-1, 2 * n: 3 * n] = planned.weights[enc.free_slice]
            pop[-1, -1] = planned.speed
        if enc.departs:
            pop = np.hstack([pop, self._departure_column(reference, rng, size, n_local, planned)])
        lo_b, hi_b = self._bounds(epoch)
        return np.clip(pop, lo_b, hi_b)

    def _departure_column(self, reference: Curve, rng: np.random.Generator, size: int,
                          n_local: int, planned: Curve | None) -> np.ndarray:
        """The departure times of an explicit-memory population (size, 1): the best's in row 0
        and in most rows, a small change of it in the local rows, and a uniform draw over the
        whole range in a quarter of the rest (waiting long enough to let another robot by is
        not a small step from leaving at once)."""
        dmax = self.encoding.departure_max
        column = np.full(size, min(reference.departure, dmax))
        scale = np.exp(rng.uniform(np.log(0.01), 0.0, size=n_local))
        column[1: 1 + n_local] += rng.normal(size=n_local) * 0.1 * dmax * scale
        far = 1 + n_local + np.flatnonzero(rng.random(size - 1 - n_local) < 0.25)
        column[far] = rng.uniform(0.0, dmax, size=len(far))
        if planned is not None:
            column[-1] = planned.departure
        return column[:, None]

    def epsilon_fraction(self, epoch: int) -> float:
        """The epsilon level of `epoch`, as a fraction of the accepted curve's violation.

        Under Deb's rules alone, the first robot of epoch 1 removes its whole conflict with
        every robot it meets, and the others never move for it: in a head-on pair one robot
        takes the whole dodge (or slows down for good) while the other goes straight. With an
        epsilon level (Takahama and Sakai's epsilon-constrained method) a candidate whose
        violation is within epsilon ranks as feasible, so the subpopulation keeps the cheapest
        move that removes only part of the conflict, and the rest is left to the other robot
        of the pair. The level falls linearly from `epsilon_level` at epoch 1 to 0 after
        `epsilon_epochs`, which is cut to fewer than half of the run's epochs so that a short
        run still ends with more epochs of Deb's rules, which make the plan feasible. The
        acceptance rule (line 14) is unchanged: a move within epsilon still lowers the total
        violation.

        Within epsilon is judged per conflict (`epsilon_pairwise`, see `EpsilonLevel.rank`):
        a candidate must keep at most the fraction of its conflict with each other robot, so
        no conflict is left whole to the other robot of the pair. In sum, scenario1-4 often
        ended with one robot of a head-on pair straight and the other on a long detour.

        In the same epochs a step may add at most `epsilon_cost_cap` seconds to the robot's
        cost: a dearer candidate gets _CAP_PENALTY per second over added to its violation.
        Without the cap the first candidates within epsilon that a run meets are mostly wide detours
        that clear every conflict at once, and since they outrank everything else the run
        converges on them: in scenario1-8 (seed 4, epoch 2) robot 1 took a +14 s detour in
        1000 evaluations where 5000-20000 found one of +0.5 s within the same epsilon, and such
        detours were never undone. With the cap the robot takes the cheapest step that
        reduces its conflict and leaves the rest to the others and to the epochs of Deb's
        rules, which carry no cap.
        """
        cfg = self.scenario.planner
        last = min(cfg.epsilon_epochs, (cfg.epochs - 1) // 2)
        if not 1 <= epoch <= last:
            return 0.0
        return cfg.epsilon_level * (1.0 - (epoch - 1) / last)

    def _bounds(self, epoch: int) -> tuple[np.ndarray, np.ndarray]:
        """Decision bounds of a run; the displacements' are widened at epoch 0 (see above)."""
        lo, hi = self.encoding.lower.copy(), self.encoding.upper.copy()
        cfg = self.scenario.planner
        spread = cfg.initial_spread if epoch == 0 else cfg.restart_spread
        d = 2 * self.encoding.n_free
        lo[:d] *= spread
        hi[:d] *= spread
        return lo, hi

    def run(self, request: EvolveRequest) -> EvolveResult:
        started = time.process_time()
        one_blas_thread()
        cfg = self.scenario.planner
        rng = agent_rng(cfg.seed, self.robot, request.epoch)
        reference = request.reference.curve
        planned = None
        if request.epoch == 0:
            # Nothing is shared before the first epoch: initialisation (lines 3-5) evaluates
            # each robot on its own, so the first shared curves are short, not random detours -
            # except against the others' curves in the seed plan that it resolved (see
            # common.seed_plan), a function of the scenario alone, sent by the coordinator.
            seed = request.seed or initial_seed(self.geometry, self.robot)
            others, planned = dict(seed.others), seed.planned
        else:
            others = {o.robot: o.curve for o in request.others if o.robot != self.robot}
        problem = RobotProblem(self.geometry, self.robot, reference, others)
        size = cfg.population
        population = self.explicit_memory(reference, rng, size, request.epoch, planned)
        # Initialisation only evaluates its population; every epoch then runs the full budget.
        budget = size if request.epoch == 0 else max(cfg.evaluations, size)
        lower, upper = self._bounds(request.epoch)
        solver = LshadeCop(lower, upper, max_nfe=budget, rng=rng,
                           pop_init=size, initial_population=population)
        # With obstacles, candidates are ranked by W h0 + h1 + h2 (W = clearance_weight): a
        # robot must not buy separation from another by cutting into an obstacle. h2 is seen
        # by both robots of a pair, so both keep working on it; h0 only by the one that took
        # it. Scenario 3 ended with r3 squeezed against a polygon (h0 0.001-0.03, everyone else
        # feasible) or r4 in the blocked gap between polygons 7 and 8. Without obstacles
        # (walls only) W = 1: measured worse there (scenario1-8 mean +13 cm at W = 10).
        weight = cfg.clearance_weight if self.scenario.obstacles else 1.0
        fraction = self.epsilon_fraction(request.epoch)
        level = None
        trace = []
        while not solver.done:
            x = solver.ask()
            ev = problem.evaluate(x)
            ranked = ev.violation if weight == 1.0 else ev.violation + (weight - 1.0) * ev.clearance
            if fraction > 0.0:
                if level is None:   # row 0 of the first batch is the accepted curve itself
                    level = EpsilonLevel.of_accepted(fraction, ev, ranked, cfg)
                ranked = level.rank(ev, ranked)
            solver.tell(ev.cost, ranked)
            trace.append((float(solver.best_cost), float(solver.best_violation)))  # ranked
        curve = self.encoding.curve(solver.best_x, reference)
        cost, violation = float(solver.best_cost), float(solver.best_violation)
        if weight != 1.0 or fraction > 0.0:   # report the plain violation h0 + h1 + h2 of the best
            best = problem.evaluate(np.asarray(solver.best_x)[None, :])
            cost, violation = float(best.cost[0]), float(best.violation[0])
        return EvolveResult(request.epoch, self.robot, curve, cost, violation, int(solver.nfe),
                            time.process_time() - started, tuple(trace))


@dataclass(frozen=True)
class EpsilonLevel:
    """How an agent ranks its candidates in an epoch with an epsilon level (see
    `AgentCore.epsilon_fraction`): fractions of the accepted curve's terms, and a cost cap."""

    total: float         # fraction x the accepted curve's ranked violation
    own: float           # fraction x its own terms (W h0 + h1)
    pairs: np.ndarray    # fraction x its h2 against each other robot
    cap: float           # the accepted curve's cost + epsilon_cost_cap
    pairwise: bool

    @classmethod
    def of_accepted(cls, fraction: float, ev: Evaluation, ranked: np.ndarray,
                    cfg: PlannerConfig) -> "EpsilonLevel":
        """From the first batch, whose row 0 is the accepted curve."""
        return cls(fraction * float(ranked[0]), fraction * float(ranked[0] - ev.temporal[0]),
                   fraction * ev.pairs[0], float(ev.cost[0]) + cfg.epsilon_cost_cap,
                   cfg.epsilon_pairwise)

    def rank(self, ev: Evaluation, ranked: np.ndarray) -> np.ndarray:
        """The violations to rank by: a candidate over the cap gets _CAP_PENALTY per second
        over added to its violation, and one within epsilon ranks as feasible.

        The epsilon test sees violation plus penalty, so the cap is soft by a hair: a
        candidate (epsilon - violation) / _CAP_PENALTY seconds or less over it (a few
        hundredths of a second at most) can still be within epsilon. The measurements in
        docs/quality.md, section of commit 5c3f0f5 (2026-12-16), are of this rule.

        Pairwise, a candidate is within epsilon only if it keeps at most the fraction of the
        accepted curve's conflict with *each* other robot (and of its own terms), so that every
        conflict is shared out; in sum, one conflict can be traded for another.
        """
        penalised = ranked + _CAP_PENALTY * np.maximum(0.0, ev.cost - self.cap)
        if self.total <= 0.0:
            return penalised
        within = penalised <= self.total
        if self.pairwise:
            # (a hair of slack: a term's fraction and a candidate's term are rounded apart)
            within &= ((ranked - ev.temporal <= self.own + 1e-12)
                       & np.all(ev.pairs <= self.pairs + 1e-12, axis=1))
        return np.where(within, 0.0, penalised)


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

    # --- requests -------------------------------------------------------------------------
    def request(self, robot: int, epoch: int, snapshot: list[SharedCurve]) -> EvolveRequest:
        others = tuple(s for s in snapshot if s.robot != robot)
        seed = initial_seed(self.geometry, robot) if epoch == 0 else None
        return EvolveRequest(epoch, robot, self.shared[robot], others, seed)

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
        the weaker is the one turned down; ties keep the epoch's random order. Measured on
        scenario1-8, seeds 1-10: mean cost 212.4 against 223.9 in the random order (better on
        10 of 10 seeds) and 215.8 for the ring.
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
    # `epochs` epochs, then up to `extra_epochs` more while the plan is infeasible: the budget
    # grows with the problem only where it is needed (a run feasible in time is unchanged)
    while epoch <= cfg.epochs or (epoch <= cfg.epochs + cfg.extra_epochs and not coevo.feasible):
        record = run_epoch(coevo, pool, epoch)
        record.wall_s = time.perf_counter() - started
        if on_epoch:
            on_epoch(record)
        epoch += 1
    return coevo
