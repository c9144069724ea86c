"""Cost and violation of complete solutions, the coordinator's side of the acceptance rule.

The coordinator judges every candidate by the complete solution it would make (Algorithm 1,
line 14). Evaluating that from scratch means every robot against every other: N^2 pair checks
per candidate, N^3 per epoch. But a candidate changes one robot, so this keeps what does not
change: each robot's own terms (cost, h0, h1) per curve, each pair's temporal term per pair
of curves, and the pair terms of the last solution as matrices. A candidate then costs one own
evaluation, N - 1 pair sums and O(N^2) array arithmetic: O(N^2) per epoch in pair checks.

The temporal term of a pair is the one `RobotProblem` charges each robot of the pair: the
excess of `constraints.separation_needed` (rho_i + rho_j + separation margin + dt (v_i + v_j) / 2)
over their distance, summed
over t_k = k dt for k < K, where K = ceil(T_max / dt) + 1 and T_max is the latest arrival of
the whole solution (departure + travel time: a robot stands at its start until it departs).
Once both robots of a pair rest, its excess is a constant, so the sum splits into a cached part
up to their own later arrival and that constant times the rest.

Any other pairwise constraint of `constraints.CONSTRAINTS` is measured as the problem measures
it, each robot of the pair against the other in a problem of the two, and added to each
robot's violation; its value must depend on the two curves alone (not on the other robots'
horizon).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from common.curves.encoding import Curve
from common.planner import constraints
from common.planner.constraints import SEPARATION, boxes_apart, separation_needed
from common.planner.problem import RobotProblem
from common.planner.scenario_geometry import ScenarioGeometry

_CACHE = 4096  # entries per table; a run touches a few per robot and epoch
_OWN_BYTES = 256 << 20   # and the own terms' positions at most this much (long time grids)


def _key(curve: Curve) -> tuple:
    return (curve.speed, curve.departure, curve.control_points.tobytes(), curve.weights.tobytes())


@dataclass(frozen=True)
class _Own:
    cost: float
    violation: float      # h0 + h1
    arrival: float        # departure + travel time
    length: float
    positions: np.ndarray  # (K_i, 2): at t_k until the first instant at rest, inclusive
    box: tuple[float, float, float, float]   # the positions' xmin, ymin, xmax, ymax


@dataclass(frozen=True)
class SolutionTerms:
    """Per-robot cost and violation (own terms plus its pairs) of one complete solution."""

    costs: list[float]
    violations: list[float]

    @property
    def cost(self) -> float:
        return float(sum(self.costs))

    @property
    def violation(self) -> float:
        return float(sum(self.violations))


class SolutionEvaluator:
    """Complete-solution evaluation with own and pair terms memoised by curve.

    It also keeps the pair terms of the last solution it evaluated as matrices: the next one
    (a candidate changes one robot) recomputes the rows of the robots whose curve changed,
    O(N) pair look-ups each, and the totals are O(N^2) array arithmetic instead of N^2 Python
    steps.
    """

    def __init__(self, geometry: ScenarioGeometry):
        self.geometry = geometry
        self.dt = geometry.config.time_step
        self._own: dict[tuple, _Own] = {}
        self._own_bytes = 0
        self._time_cap = geometry.time_cap   # s: the last instant compared (sizes.time_grid_cap)
        self._pairs: dict[tuple, tuple[float, float, int]] = {}
        self._others: dict[tuple, tuple[float, float]] = {}   # other pairwise terms: a's, b's
        self._last_keys: list[tuple] = []
        self._last_own: list[_Own] = []
        self._head = self._rest = np.zeros((0, 0))   # (N, N) symmetric, zero diagonal
        self._k_both = np.zeros((0, 0), dtype=np.int64)
        self._extra = np.zeros((0, 0))   # (N, N): row i's other pairwise terms against j
        pairwise = [c for c in constraints.CONSTRAINTS if c.pairwise]
        self._other_pairwise = [c for c in pairwise if c.field != SEPARATION]
        self._separation_on = len(self._other_pairwise) < len(pairwise)

    def evaluate(self, curves: list[Curve]) -> SolutionTerms:
        n = len(curves)
        keys = [_key(c) for c in curves]
        if len(self._last_keys) != n:
            self._last_keys, self._last_own = [None] * n, [None] * n
            self._head, self._rest = np.zeros((n, n)), np.zeros((n, n))
            self._k_both = np.zeros((n, n), dtype=np.int64)
            self._extra = np.zeros((n, n))
        others, separation = self._other_pairwise, self._separation_on
        changed = [i for i in range(n) if keys[i] != self._last_keys[i]]
        own = self._last_own
        for i in changed:
            own[i] = self._own_terms(i, keys[i], curves[i])
            self._last_keys[i] = keys[i]
        head, rest, k_both = self._head, self._rest, self._k_both
        for i in changed:
            for j in range(n):
                if j == i:
                    continue
                a, b = min(i, j), max(i, j)
                if separation:
                    head[a, b], rest[a, b], k_both[a, b] = head[b, a], rest[b, a], k_both[b, a] = \
                        self._pair(a, keys[a], own[a], b, keys[b], own[b])
                if others:
                    self._extra[a, b], self._extra[b, a] = self._other_pairs(
                        a, keys[a], b, keys[b], curves, others)
        steps = math.ceil(min(max(o.arrival for o in own), self._time_cap) / self.dt) + 1
        # each robot's pair terms summed in robot order (a cumulative sum runs in order; the
        # zero diagonal adds nothing), as the same sum over the pairs one at a time would
        pair_total = np.cumsum(head + (steps - k_both) * rest, axis=1)[:, -1] if n else []
        if others and n:
            pair_total = pair_total + self._extra.sum(axis=1)
        return SolutionTerms([o.cost for o in own],
                             [o.violation + float(p) for o, p in zip(own, pair_total)])

    def lengths(self, curves: list[Curve]) -> list[float]:
        """Each robot's path length (memoised with its own terms)."""
        return [self._own_terms(i, _key(c), c).length for i, c in enumerate(curves)]

    def _own_terms(self, index: int, key: tuple, curve: Curve) -> _Own:
        found = self._own.get((index, key))
        if found is None:
            problem = RobotProblem(self.geometry, index, curve, {})
            e = problem.evaluate(problem.encoding.encode_at_reference(curve)[None, :])
            trajectory = self.geometry.trajectory(index, curve)
            k_rest = math.ceil(min(trajectory.arrival, self._time_cap) / self.dt) + 1
            positions = trajectory.position_at(self.dt * np.arange(k_rest))
            low, high = positions.min(axis=0), positions.max(axis=0)
            found = _Own(float(e.cost[0]), float(e.violation[0]), float(e.arrival[0]),
                         float(e.length[0]), positions,
                         (float(low[0]), float(low[1]), float(high[0]), float(high[1])))
            self._own_bytes += found.positions.nbytes
            while self._own and (len(self._own) >= _CACHE or self._own_bytes > _OWN_BYTES):
                self._own_bytes -= self._own.pop(next(iter(self._own))).positions.nbytes
            self._own[index, key] = found   # oldest first out, by count and by size
        return found

    def _pair(self, i: int, key_i: tuple, own_i: _Own, j: int, key_j: tuple, own_j: _Own
              ) -> tuple[float, float, int]:
        """h2 of the pair: (sum of the excess for k < K_ij, excess once both rest, K_ij)."""
        found = self._pairs.get((i, key_i, j, key_j))
        if found is None:
            found = self._separation(i, key_i, own_i, j, key_j, own_j)
            _remember(self._pairs, (i, key_i, j, key_j), found)
        return found

    def _other_pairs(self, a: int, key_a: tuple, b: int, key_b: tuple, curves: list[Curve],
                     others: list) -> tuple[float, float]:
        """The pairwise constraints `others` of the pair: a's terms against b, b's against a."""
        found = self._others.get((a, key_a, b, key_b))
        if found is None:
            found = tuple(self._measured(i, j, curves, others) for i, j in ((a, b), (b, a)))
            _remember(self._others, (a, key_a, b, key_b), found)
        return found

    def _measured(self, i: int, j: int, curves: list[Curve], others: list) -> float:
        problem = RobotProblem(self.geometry, i, curves[i], {j: curves[j]})
        sample = problem.sample(problem.encoding.encode_at_reference(curves[i]))
        return float(sum(c.measure(sample)[0, 0] for c in others))

    def _separation(self, i: int, key_i: tuple, own_i: _Own, j: int, key_j: tuple, own_j: _Own
                    ) -> tuple[float, float, int]:
        robots = self.geometry.scenario.robots
        speed_i, speed_j = key_i[0], key_j[0]   # (a waiting robot moves slower: still safe)
        needed = separation_needed(robots[i].safety_radius, robots[j].safety_radius,
                                   speed_i, speed_j, self.geometry.config,
                                   robots[i].a_max, robots[j].a_max)
        k_both = max(len(own_i.positions), len(own_j.positions))
        if boxes_apart(own_i.box, own_j.box, needed):   # every excess exactly 0
            return 0.0, 0.0, k_both
        a, b = _extend(own_i.positions, k_both), _extend(own_j.positions, k_both)
        gap = a - b
        excess = np.maximum(0.0, needed - np.sqrt(gap[:, 0] ** 2 + gap[:, 1] ** 2))
        return float(excess.sum()), float(excess[-1]), k_both


def _extend(positions: np.ndarray, steps: int) -> np.ndarray:
    """The robot's positions for k < steps: it rests at its last one."""
    if len(positions) >= steps:
        return positions[:steps]
    return np.vstack([positions, np.repeat(positions[-1:], steps - len(positions), axis=0)])


def _remember(table: dict, key, value) -> None:
    if len(table) >= _CACHE:
        table.pop(next(iter(table)))  # oldest first
    table[key] = value
