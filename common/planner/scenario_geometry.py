"""What every subproblem of a scenario shares (`ScenarioGeometry`): the spline bases, the
obstacle field, each robot's encoding and orientation points, route seeds and timed paths;
`geometry_of` shares one per scenario within a process."""
from __future__ import annotations

from functools import cached_property, lru_cache

import numpy as np

from common.blas import one_blas_thread
from common.curves.encoding import Curve, PathEncoding
from common.curves.nurbs import CurveSamples, NurbsBasis
from common.planner import kernels
from common.planner.seeding import route_seed
from common.planner.seeding.pose_ends import Ends, orientation_points
from common.planner.trajectory import Trajectory
from common.world.model import Robot, Scenario
from common.world.obstacle_field import ObstacleField

_TRAJECTORY_CACHE = 512
REFINE = 8           # curvature refinement: sub-samples per sample interval
_GRID = 0.02         # route seeds: finest grid step (m)
_GRID_CELLS = 18000  # route seeds: the step grows so that the grid has at most about this many
#                      cells (the paper's arena at 0.02 m); never beyond a quarter of the smallest rho
_GRID_MOST_CELLS = 2_000_000    # route seeds: however small rho, at most about this many cells,
_GRID_MOST_WORK = 2_000_000_000  # and cells x obstacle edges (their exact clearance)


class ScenarioGeometry:
    """What every subproblem of a scenario shares: basis matrices, obstacle field, encodings."""

    def __init__(self, scenario: Scenario):
        one_blas_thread()
        cfg = scenario.planner
        self.scenario = scenario
        self.config = cfg
        self.field = ObstacleField(scenario.workspace, scenario.obstacles)
        # each robot's orientation points (`Ends`: also the poses with no room for a turn)
        self.ends = [self._orientation_points(r) for r in scenario.robots]
        self.encodings = [PathEncoding(r, cfg, departure_max=self.departure_max(i),
                                       orientation=ends)
                          for i, (r, ends) in enumerate(zip(scenario.robots, self.ends))]
        self.basis = NurbsBasis.over_moving_domain(
            self.encodings[0].n_control, cfg.degree, cfg.samples, clamped=cfg.clamped_knots
        )
        # The same parameters refined REFINE times: sample j of `basis` is row j * REFINE
        # here. Used only around curvature peaks (see kernels._curvature_term).
        lo, hi = self.basis.params[0], self.basis.params[-1]
        fine = np.linspace(lo, hi, (cfg.samples - 1) * REFINE + 1)
        self.fine = NurbsBasis(self.encodings[0].n_control, cfg.degree, fine,
                               knots=self.basis.knots)
        self.basis_band = kernels.compact_basis(self.basis.stacked)
        self.fine_band = kernels.compact_basis(self.fine.stacked)

    @cached_property
    def compiled_field(self) -> tuple:
        """The obstacle field as the arguments of kernels.own_terms (built on first use: the
        clearance grid takes a moment)."""
        f = self.field
        ws = self.scenario.workspace
        bounds = np.array([ws.xmin, ws.ymin, ws.xmax, ws.ymax], dtype=float)
        if not f.n_polygons:
            none = np.zeros((0, 2))
            return (bounds, np.zeros((1, 1)), float(f.grid_step), float(f.grid_error), none,
                    none, none, np.zeros(0), np.zeros(0), np.zeros(1, dtype=np.int64),
                    np.zeros((0, 4)))
        offsets = np.append(f.edge_offsets, len(f.a)).astype(np.int64)
        boxes = np.array([[p[:, 0].min(), p[:, 1].min(), p[:, 0].max(), p[:, 1].max()]
                          for p in (np.asarray(poly, float) for poly in self.scenario.obstacles)])
        edges = (np.ascontiguousarray(f.a), np.ascontiguousarray(f.b), np.ascontiguousarray(f.ab),
                 np.ascontiguousarray(f.inv_ab2), np.ascontiguousarray(f.abx_per_dy), offsets,
                 boxes)
        if not f.has_grid():
            f.adopt_grid(kernels.clearance_grid(*f.grid_coordinates(), bounds, *edges))
        return (bounds, np.ascontiguousarray(f._grid()), float(f.grid_step), float(f.grid_error),
                *edges)

    def departure_max(self, index: int) -> float:
        """The latest departure robot `index` may choose (0: no departure variable).

        Waiting at the start lets a robot give way where no route and constant speed can (a
        robot parked in an alcove of a corridor another one drives along), and lets robots
        cross one after the other instead of dodging (docs/quality.md, 2026-12-17). A robot
        alone never waits; with `departures = false` none does (the paper's model). A robot
        waits at most about as long as the slowest of the others takes to go 1.5 x its
        start-goal distance at v_min.
        """
        cfg, scenario = self.config, self.scenario
        if len(scenario.robots) < 2 or not cfg.departures:
            return 0.0
        return max(1.5 * float(np.hypot(r.goal[0] - r.start[0], r.goal[1] - r.start[1])) / r.v_min
                   for j, r in enumerate(scenario.robots) if j != index) + cfg.time_step

    def _orientation_points(self, robot: Robot) -> Ends:
        """The orientation points of both ends (eq. 4 where there is room; common.planner.seeding.pose_ends)."""
        return orientation_points(robot, self.config, self.field.clearance)

    @cached_property
    def grid_step(self) -> float:
        """Step of the route seeds' grid: 0.02 m, coarser in large arenas (Dijkstra on a
        10 x 10 m arena at 0.02 m took seconds per robot), never coarser than rho / 4."""
        ws = self.scenario.workspace
        rho = min(r.safety_radius for r in self.scenario.robots)
        step = min(max(_GRID, np.sqrt(ws.width * ws.height / _GRID_CELLS)), max(_GRID, 0.25 * rho))
        # a large arena with small robots: coarser, so that the grid stays within memory and
        # its clearance within minutes (a coarse seed is a worse start, never an unsafe plan)
        edges = max(1, sum(len(p) for p in self.scenario.obstacles))
        area = ws.width * ws.height
        return float(max(step, np.sqrt(area / _GRID_MOST_CELLS),
                         np.sqrt(area * edges / _GRID_MOST_WORK)))

    @cached_property
    def time_cap(self) -> float:
        """The latest instant (s) the temporal checks compare (common.planner.sizes)."""
        from common.planner.sizes import time_grid_cap
        return time_grid_cap(self.scenario)

    def guide(self, index: int) -> list[tuple[np.ndarray, np.ndarray]] | None:
        """Seed curves of robot `index` through free space: a list of (free points (n, 2),
        free weights (n,)) in absolute coordinates, or None without obstacles.

        Used to seed the initial population (Algorithm 1, line 3) and as the base of the
        restart rows of the explicit memory (AgentCore.explicit_memory): in a cluttered scenario
        the straight line crosses obstacles and local search from it stays stuck on the wrong
        side of them (or in a passage narrower than 2 rho, whose summed violation is small but
        never zero). Up to `_ROUTES` grid routes (each next one pays `_AVOID` times more within
        0.3 m of the earlier ones: a variant, not always another homotopy class), each turned
        into control points by `fit_route`, so that the *curve* clears the obstacles, not just
        its control polygon. Deterministic (no randomness, no fitness evaluations); cached per
        robot, or taken from the coordinator's (`adopt_guide`).
        """
        if not self.scenario.obstacles:
            return None
        cache = self.__dict__.setdefault("_guides", {})
        if index not in cache:
            cache[index] = self._route_seeds(index) or None
        return cache[index]

    def known_guide(self, index: int) -> tuple | None:
        """Robot `index`'s route seeds if this geometry has computed them (() where there are
        none), else None: what a request hands an agent (`adopt_guide`)."""
        cache = self.__dict__.get("_guides", {})
        if not self.scenario.obstacles or index not in cache:
            return None
        return tuple(cache[index] or ())

    def adopt_guide(self, index: int, routes) -> None:
        """Take robot `index`'s route seeds from another process's geometry of the same
        scenario (route seeds are deterministic, so `guide` would compute the same)."""
        if self.scenario.obstacles:
            cache = self.__dict__.setdefault("_guides", {})
            cache.setdefault(index, [(np.asarray(f, float), np.asarray(w, float))
                                     for f, w in routes] or None)

    def seed_speeds(self, index: int) -> list[float]:
        """The fastest speed within [v_min, v_max] at which each route seed of robot `index`
        keeps the curvature bound (v_min where none does); cached."""
        cache = self.__dict__.setdefault("_seed_speeds", {})
        if index not in cache:
            cache[index] = route_seed.seed_speeds(self, index)
        return cache[index]

    def _route_seeds(self, index: int) -> list[tuple[np.ndarray, np.ndarray]]:
        return route_seed.route_seeds(self, index)

    def _grid_route(self, index: int, clearance: np.ndarray, gx: np.ndarray, gy: np.ndarray,
                    avoid: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        return route_seed.grid_route(self, index, clearance, gx, gy, avoid)

    def sample(self, curve: Curve) -> CurveSamples:
        return self.basis.evaluate(curve.control_points[None], curve.weights[None])

    def trajectory(self, index: int, curve: Curve) -> Trajectory:
        """The timed path of robot `index` along `curve` (memoised: the coordinator evaluates
        the same shared curves again for every candidate it considers)."""
        key = (index, curve.speed, curve.departure, curve.control_points.tobytes(),
               curve.weights.tobytes())
        cache = self.__dict__.setdefault("_trajectories", {})
        found = cache.get(key)
        if found is None:
            cs = self.sample(curve)
            found = Trajectory(cs.points[0], cs.arc_length()[0], curve.speed,
                               self.scenario.robots[index].safety_radius, curve.departure)
            if len(cache) >= _TRAJECTORY_CACHE:
                cache.pop(next(iter(cache)))  # oldest first
            cache[key] = found
        return found


@lru_cache(maxsize=4)
def geometry_of(scenario: Scenario) -> ScenarioGeometry:
    """The scenario's ScenarioGeometry, shared by everything in this process that plans it
    (the coordinator, an in-process pool's agents, a service's next run of the same scenario):
    its route seeds and clearance grid are computed once. A geometry depends on the scenario
    alone (the seed is part of it), so sharing changes no plan."""
    return ScenarioGeometry(scenario)
