"""One robot's constrained subproblem (paper eq. 7), evaluated for a whole population at once.

cost      = alpha1 * T + alpha2 * (v - v_pref)^2
violation = h0 (clearance) + h1 (curvature) + h2 (temporal separation): the terms of
            constraints.CONSTRAINTS, each measured on the population's `PopulationSample`

Sampling is made safe for the continuous curve: every distance check carries a margin of half
the gap between neighbouring samples (distances are 1-Lipschitz in position), so a plan that
passes at the samples also passes the dense check of `common.plans.validate`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from common.curves.encoding import Curve
from common.curves.nurbs import _STATIONARY_FRACTION
from common.planner import constraints, kernels, temporal_kernels, threads
from common.planner.constraints import clearance_needed, separation_needed, violation
from common.planner.scenario_geometry import REFINE as _REFINE
from common.planner.scenario_geometry import ScenarioGeometry
from common.world.model import Robot

_COARSE = 8  # fine instants per coarse instant in the temporal check
_TOP = 4     # coarse windows per top window in the temporal check


_REFINE_FROM = 0.8   # refine around local curvature maxima above this fraction of the bound


@dataclass(frozen=True)
class Evaluation:
    cost: np.ndarray       # (P,)
    violation: np.ndarray  # (P,) constraints.violation of the terms
    terms: dict[str, np.ndarray]   # (P,) per constraint, by Constraint.field
    length: np.ndarray     # (P,)
    travel_time: np.ndarray  # (P,) length / speed
    pairs: np.ndarray        # (P, J) the pairwise terms against each other robot (robot order)
    arrival: np.ndarray | None = None  # (P,) departure + travel time

    @classmethod
    def of(cls, cost, terms: dict[str, np.ndarray], length, travel_time, pairs,
           arrival=None) -> "Evaluation":
        return cls(cost, violation(terms), terms, length, travel_time, pairs, arrival)

    @property
    def clearance(self) -> np.ndarray:   # h0
        return self.terms["clearance"]

    @property
    def curvature(self) -> np.ndarray:   # h1
        return self.terms["curvature"]

    @property
    def temporal(self) -> np.ndarray:    # h2
        return self.terms["temporal"]

    @property
    def own(self) -> np.ndarray:
        """The sum of the robot's own terms (every constraint that is not pairwise)."""
        return violation(self.terms, pairwise=False)

    @property
    def pairwise(self) -> np.ndarray:
        """The sum of the pairwise terms (each row of `pairs`, summed)."""
        return violation(self.terms, pairwise=True)


@dataclass(frozen=True)
class PopulationSample:
    """A population as its constraints see it (`Constraint.measure`'s argument)."""

    problem: "RobotProblem"   # the robot, the scenario's geometry, the other robots
    points: np.ndarray        # (P, n, 2) control points
    weights: np.ndarray       # (P, n)
    speed: np.ndarray         # (P,)
    departure: np.ndarray     # (P,)
    xs: np.ndarray            # (P, S) sample positions along the path
    ys: np.ndarray
    arc: np.ndarray           # (P, S) arc length at the samples
    length: np.ndarray        # (P,)
    travel_time: np.ndarray   # (P,) length / speed
    arrival: np.ndarray       # (P,) departure + travel time
    cost: np.ndarray          # (P,)
    fused: dict[str, np.ndarray]   # terms measured with the samples in kernels.own_terms


class RobotProblem:
    """Subproblem of robot `index`: its decision vectors against the others' shared curves."""

    def __init__(self, geometry: ScenarioGeometry, index: int, reference: Curve,
                 others: dict[int, Curve]):
        self.geometry = geometry
        self.index = index
        self.robot: Robot = geometry.scenario.robots[index]
        self.encoding = geometry.encodings[index]
        self.reference = reference
        self.others_index = [j for j in sorted(others) if j != index]   # a pairwise term's columns
        self.others = [geometry.trajectory(j, others[j]) for j in self.others_index]
        self.lower, self.upper = self.encoding.lower, self.encoding.upper
        self.others_horizon = max((o.arrival for o in self.others), default=0.0)
        self.others_radius = np.array([o.safety_radius for o in self.others])
        self.others_speed = np.array([o.speed for o in self.others])
        self.others_a_max = constraints.ramp_limits(
            [geometry.scenario.robots[j].a_max for j in self.others_index])
        # Top speed of each other's interpolated position (speed x largest chord/arc ratio).
        self.others_reach = np.array([o.reach for o in self.others])
        self.others_x = self.others_y = np.zeros((len(self.others), 0))

    def evaluate(self, x: np.ndarray) -> Evaluation:
        """Cost and constraints of the decision vectors x (P, D): the population sampled by
        the compiled kernels (common.planner.kernels), then each constraint of
        `constraints.CONSTRAINTS` measured on it. Equal to the numpy evaluator it replaced
        (benchmarks/numpy_evaluator.py, the oracle of tests/test_compiled.py) to rounding."""
        sample = self.sample(x)
        terms, pairs = {}, None
        for c in constraints.CONSTRAINTS:
            value = c.measure(sample)
            if c.pairwise:   # (P, J): against each other robot
                pairs = value if pairs is None else pairs + value
                value = value.sum(axis=1)
            terms[c.field] = value
        if pairs is None:
            pairs = np.zeros((len(sample.speed), len(self.others)))
        return Evaluation.of(sample.cost, terms, sample.length, sample.travel_time, pairs,
                             sample.arrival)

    def sample(self, x: np.ndarray) -> "PopulationSample":
        """The decision vectors x (P, D) decoded, sampled, timed and costed; the terms the
        fused kernel measures in the same pass (h0, h1) come with it."""
        cfg = self.geometry.config
        robot = self.robot
        geo = self.geometry
        enc = self.encoding
        x = np.ascontiguousarray(np.atleast_2d(x), dtype=float)   # the kernels' types
        points, weights, speed, departure = kernels.decode(
            x, self.reference.control_points, enc.free_slice.start, enc.n_free, enc.departs)
        kappa_max = (1.0 - cfg.curvature_margin) * robot.omega_max / speed
        pb = geo.path_basis(self.index)
        args = (points, weights, *pb.band, pb.basis.params, *pb.fine_band, _REFINE,
                _REFINE_FROM, _STATIONARY_FRACTION, kappa_max,
                clearance_needed(robot.safety_radius, cfg), *geo.compiled_field)
        shares = threads.shares(len(x))
        xs, ys, arc, h0, h1 = (kernels.own_terms_threaded(*args, shares) if shares > 1
                               else kernels.own_terms(*args))
        length, travel_time, arrival, cost = kernels.timing_and_cost(
            arc, speed, departure, cfg.alpha1, cfg.alpha2, robot.v_pref)
        return PopulationSample(self, points, weights, speed, departure, xs, ys, arc, length,
                                travel_time, arrival, cost, {"clearance": h0, "curvature": h1})

    def temporal_pairs(self, s: "PopulationSample") -> np.ndarray:
        """h2 of the population `s` against each other robot (P, J), by the compiled
        coarse-to-fine kernel (common.planner.temporal_kernels)."""
        cfg = self.geometry.config
        if not self.others:
            return np.zeros((len(s.speed), 0))
        dt = cfg.time_step
        # a candidate that arrives after the cap (common.planner.sizes) is compared up to it
        cap = self.geometry.time_cap
        arrival = np.minimum(s.arrival, cap)
        horizon = min(self.others_horizon, cap)
        steps = math.ceil(max(float(arrival.max()), horizon) / dt) + 1
        self.extend_others(steps)
        needed = separation_needed(self.others_radius, self.robot.safety_radius,
                                   s.speed[:, None], self.others_speed, cfg,       # (P, J)
                                   self.robot.a_max, self.others_a_max)
        args = (s.xs, s.ys, s.arc, s.speed, s.departure, arrival, self.others_x, self.others_y,
                needed, self.others_reach, dt, horizon, _COARSE, _COARSE * _TOP)
        shares = threads.shares(len(s.speed))
        if shares > 1:
            return temporal_kernels.temporal_pairs_threaded(*args, shares)
        return temporal_kernels.temporal_pairs(*args)

    def extend_others(self, steps: int) -> None:
        """self.others_x / others_y (J, >= steps): the other robots' positions at
        t_k = k * dt (they rest at their goals); computed once per run, extended on demand."""
        if self.others_x.shape[1] < steps:
            grids = [self.geometry.grid_positions(o, steps) for o in self.others]
            k = min(x.shape[0] for x, _ in grids)   # >= steps: what every series holds
            self.others_x = np.stack([x[:k] for x, _ in grids])                    # (J, K)
            self.others_y = np.stack([y[:k] for _, y in grids])


def evaluate_solution(geometry: ScenarioGeometry, curves: list[Curve]) -> list[Evaluation]:
    """Every robot's own evaluation within the complete solution `curves` (one per robot)."""
    out = []
    for i, curve in enumerate(curves):
        others = {j: c for j, c in enumerate(curves) if j != i}
        problem = RobotProblem(geometry, i, curve, others)
        out.append(problem.evaluate(problem.encoding.encode_at_reference(curve)[None, :]))
    return out
