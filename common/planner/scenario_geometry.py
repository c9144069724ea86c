"""What every subproblem of a scenario shares (`ScenarioGeometry`): the spline bases, the
obstacle field, each robot's encoding and orientation points, route seeds and timed paths;
`geometry_of` shares one per scenario within a process."""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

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
#                      cells (the paper's arena at 0.02 m); never beyond a quarter of the smallest rho,
_GRID_CELLS_MAX = 200_000  # unless that makes more cells than this (maps tens of metres across)


@dataclass(frozen=True)
class PathBasis:
    """The spline basis of paths of `n_control` control points at the planner's samples
    (`basis`), the same refined REFINE times (`fine`: sample j of `basis` is row j * REFINE
    there, used only around curvature peaks, see kernels._curvature_term), and both as the
    compiled kernels take them (`band`, `fine_band`: kernels.compact_basis)."""
    basis: NurbsBasis
    fine: NurbsBasis
    band: tuple
    fine_band: tuple

    @classmethod
    def of(cls, n_control: int, cfg) -> "PathBasis":
        """A path of more free points than the scenario's gets as many more samples (as
        many per free point, so that the samples' gaps, and the clearance margin they cost,
        stay those of the scenario's paths)."""
        samples = cfg.samples * (n_control - cfg.n_control + cfg.free_points) // cfg.free_points
        basis = NurbsBasis.over_moving_domain(n_control, cfg.degree, samples,
                                              clamped=cfg.clamped_knots)
        lo, hi = basis.params[0], basis.params[-1]
        fine = NurbsBasis(n_control, cfg.degree,
                          np.linspace(lo, hi, (samples - 1) * REFINE + 1), knots=basis.knots)
        return cls(basis, fine, kernels.compact_basis(basis.stacked),
                   kernels.compact_basis(fine.stacked))


class ScenarioGeometry:
    """What every subproblem of a scenario shares: basis matrices, obstacle field, encodings.

    `like`: a geometry of the same scenario with other free-point counts, whose obstacle
    field, route grid, and grid routes (and the route seeds of the robots whose count is the
    same) this one takes over instead of computing them again."""

    def __init__(self, scenario: Scenario, like: "ScenarioGeometry | None" = None):
        one_blas_thread()
        cfg = scenario.planner
        self.scenario = scenario
        self.config = cfg
        self.field = like.field if like is not None else ObstacleField.of(scenario)
        # each robot's orientation points (`Ends`: also the poses with no room for a turn);
        # they do not depend on the robot's free points
        self.ends = (like.ends if like is not None
                     else [self._orientation_points(r) for r in scenario.robots])
        self.encodings = [PathEncoding(r, cfg, departure_max=self.departure_max(i),
                                       orientation=ends)
                          for i, (r, ends) in enumerate(zip(scenario.robots, self.ends))]
        self._bases: dict[int, PathBasis] = {}
        if like is not None:
            self._take_over(like)

    def _take_over(self, like: "ScenarioGeometry") -> None:
        for key in ("route_grid", "grid_step", "compiled_field"):
            if key in like.__dict__:
                self.__dict__[key] = like.__dict__[key]
        self._routes = like.__dict__.setdefault("_routes", {})   # shared: N-independent
        for i, enc in enumerate(self.encodings):
            if enc.n_control == like.encodings[i].n_control:
                for key in ("_guides", "_seed_speeds"):
                    if i in like.__dict__.get(key, {}):
                        self.__dict__.setdefault(key, {})[i] = like.__dict__[key][i]

    def path_basis(self, index: int) -> PathBasis:
        """Robot `index`'s path basis (shared by the robots with as many control points)."""
        return self.basis_for(self.encodings[index].n_control)

    def basis_for(self, n_control: int) -> PathBasis:
        found = self._bases.get(n_control)
        if found is None:
            found = self._bases[n_control] = PathBasis.of(n_control, self.config)
        return found

    @property
    def basis(self) -> NurbsBasis:
        """The basis of the scenario's own free-point count (`free_points`)."""
        return self.basis_for(self.config.n_control).basis

    @property
    def fine(self) -> NurbsBasis:
        return self.basis_for(self.config.n_control).fine

    @cached_property
    def compiled_field(self) -> tuple:
        """The obstacle field as the arguments of kernels.own_terms (built on first use: the
        clearance grid takes a moment): walls, the clearance lattice (its values, origin, step
        and error bound), the polygons' edges and boxes, an occupancy grid's blocked cells
        (row 0 at the bottom), their origin and size."""
        f = self.field
        ws = self.scenario.workspace
        bounds = np.array([ws.xmin, ws.ymin, ws.xmax, ws.ymax], dtype=float)
        origin = np.array(f.grid_origin, dtype=float)
        if f.cells is None:
            cells, cell_origin, cell_size = np.zeros((0, 0), np.uint8), np.zeros(2), 1.0
        else:
            occ = f.occupancy
            cells = np.ascontiguousarray(occ.blocked, dtype=np.uint8)
            cell_origin, cell_size = np.array(occ.origin, dtype=float), float(occ.resolution)
        cell_args = (cells, cell_origin, cell_size)
        if not f.has_obstacles:
            none = np.zeros((0, 2))
            return (bounds, np.zeros((1, 1)), origin, float(f.grid_step), float(f.grid_error),
                    none, none, none, np.zeros(0), np.zeros(0), np.zeros(1, dtype=np.int64),
                    np.zeros((0, 4)), *cell_args)
        if f.n_polygons:
            offsets = np.append(f.edge_offsets, len(f.a)).astype(np.int64)
            boxes = np.array([[p[:, 0].min(), p[:, 1].min(), p[:, 0].max(), p[:, 1].max()]
                              for p in (np.asarray(poly, float)
                                        for poly in self.scenario.obstacles)])
            edges = (np.ascontiguousarray(f.a), np.ascontiguousarray(f.b),
                     np.ascontiguousarray(f.ab), np.ascontiguousarray(f.inv_ab2),
                     np.ascontiguousarray(f.abx_per_dy), offsets, boxes)
        else:
            none = np.zeros((0, 2))
            edges = (none, none, none, np.zeros(0), np.zeros(0), np.zeros(1, dtype=np.int64),
                     np.zeros((0, 4)))
        if not f.has_grid() and f.cells is None:
            f.adopt_grid(kernels.clearance_grid(*f.grid_coordinates(), bounds, *edges))
        return (bounds, np.ascontiguousarray(f._grid()), origin, float(f.grid_step),
                float(f.grid_error), *edges, *cell_args)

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
        10 x 10 m arena at 0.02 m took seconds per robot), never coarser than rho / 4 unless
        the grid would have more than _GRID_CELLS_MAX cells; on an occupancy grid the multiple
        of its clearance lattice's step nearest to that."""
        ws = self.scenario.workspace
        rho = min(r.safety_radius for r in self.scenario.robots)
        area = ws.width * ws.height
        step = float(max(min(max(_GRID, np.sqrt(area / _GRID_CELLS)), max(_GRID, 0.25 * rho)),
                         np.sqrt(area / _GRID_CELLS_MAX)))
        if self.field.cells is not None:
            lattice = self.field.grid_step
            return lattice * max(1, round(step / lattice))
        return step

    @cached_property
    def route_grid(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The route seeds' grid: x (nx,), y (ny,) and the exact clearance there (ny, nx);
        on an occupancy grid, every k-th point of the clearance lattice."""
        f, h = self.field, self.grid_step
        if f.cells is not None:
            k = int(round(h / f.grid_step))
            xs, ys = (c[::k] for c in f.grid_coordinates())
            return xs, ys, np.ascontiguousarray(f._grid()[::k, ::k].T)
        ws = self.scenario.workspace
        xs = np.arange(ws.xmin, ws.xmax + 1e-9, h)
        ys = np.arange(ws.ymin, ws.ymax + 1e-9, h)
        gx, gy = np.meshgrid(xs, ys)
        clearance = f.clearance(np.stack([gx, gy], -1).reshape(1, -1, 2))[0]
        return xs, ys, clearance.reshape(gx.shape)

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
        if not self.scenario.has_obstacles:
            return None
        cache = self.__dict__.setdefault("_guides", {})
        if index not in cache:
            cache[index] = self._route_seeds(index) or None
        return cache[index]

    def known_guide(self, index: int) -> tuple | None:
        """Robot `index`'s route seeds if this geometry has computed them (() where there are
        none), else None: what a request hands an agent (`adopt_guide`)."""
        cache = self.__dict__.get("_guides", {})
        if not self.scenario.has_obstacles or index not in cache:
            return None
        return tuple(cache[index] or ())

    def adopt_guide(self, index: int, routes) -> None:
        """Take robot `index`'s route seeds from another process's geometry of the same
        scenario (route seeds are deterministic, so `guide` would compute the same)."""
        if self.scenario.has_obstacles:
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
        basis = self.basis_for(len(curve.control_points)).basis
        return basis.evaluate(curve.control_points[None], curve.weights[None])

    def grid_positions(self, trajectory: Trajectory, steps: int) -> tuple[np.ndarray, np.ndarray]:
        """x and y (each of length >= steps) of `trajectory` at t_k = k * time_step: its
        position_at on the temporal check's grid, kept for the trajectories in use (every
        robot's problem asks for the others' again, and a shared curve changes one turn at a
        time) and grown by half again when later instants are asked for. Each instant is
        computed on its own, so a longer series starts with the same values."""
        cache = self.__dict__.setdefault("_grid_positions", {})
        kept = cache.get(id(trajectory))   # the entry holds the trajectory: its id stays its own
        if kept is None or kept[1].shape[0] < steps:
            have = 0 if kept is None else kept[1].shape[0]
            t = self.config.time_step * np.arange(max(steps, have + have // 2))
            at = trajectory.position_at(t)
            if kept is None and len(cache) >= 2 * len(self.scenario.robots) + 16:
                cache.pop(next(iter(cache)))   # oldest first
            kept = cache[id(trajectory)] = (trajectory, at[:, 0].copy(), at[:, 1].copy())
        return kept[1], kept[2]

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


_GEOMETRIES: dict[Scenario, ScenarioGeometry] = {}
_KEPT = 4


def geometry_of(scenario: Scenario, like: ScenarioGeometry | None = None) -> ScenarioGeometry:
    """The scenario's ScenarioGeometry, shared by everything in this process that plans it
    (the coordinator, an in-process pool's agents, a service's next run of the same scenario):
    its route seeds and clearance grid are computed once. A geometry depends on the scenario
    alone (the seed is part of it), so sharing changes no plan. A new one takes over what
    it can from `like` (ScenarioGeometry)."""
    found = _GEOMETRIES.get(scenario)
    if found is None:
        found = ScenarioGeometry(scenario, like)
        if len(_GEOMETRIES) >= _KEPT:
            _GEOMETRIES.pop(next(iter(_GEOMETRIES)))   # the oldest
        _GEOMETRIES[scenario] = found
    return found
