"""One robot's constrained subproblem (paper eq. 7), evaluated for a whole population at once.

cost      = alpha1 * T + alpha2 * (v - v_pref)^2
violation = h0 (clearance) + h1 (curvature) + h2 (temporal separation)

Sampling is made safe for the continuous curve: every distance check carries a margin of half
the gap between neighbouring samples (distances are 1-Lipschitz in position), so a plan that
passes at the samples also passes the dense check of `common.validate`.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property, lru_cache

import numpy as np

from .blas import one_blas_thread
from . import kernels
from .encoding import Curve, PathEncoding
from .geometry import ObstacleField
from . import route_seed
from .model import Robot, Scenario
from .nurbs import _STATIONARY_FRACTION, CurveSamples, NurbsBasis
from .pose_ends import Ends, orientation_points


_COARSE = 8  # fine instants per coarse instant in the temporal check
_TOP = 4     # coarse windows per top window in the temporal check
_TRAJECTORY_CACHE = 512


def _distance(ax, ay, bx, by) -> np.ndarray:
    dx, dy = ax - bx, ay - by
    return np.sqrt(dx * dx + dy * dy)


def _unsafe(d0, d1, reach, span, needed) -> np.ndarray:
    """Whether a window may hold an instant closer than `needed`: the distance moves at most
    `reach` per second, so inside it is at least max(d0 - r (t - t0), d1 - r (t1 - t)) >=
    (d0 + d1 - r (t1 - t0)) / 2."""
    return 0.5 * (d0 + d1 - reach * span) < needed


class ArcLookup:
    """Positions at given arc lengths along P sampled curves (row-wise linear interpolation).

    Each row has its own grid, which np.interp cannot do; scaling every row into its own
    disjoint interval [2p, 2p + 1] turns all the searches into one searchsorted. The scaled
    grid is built once and serves every query on these curves.
    """

    def __init__(self, arc: np.ndarray, values: np.ndarray):
        self.n = arc.shape[1]
        self.values = values                                   # (P, S, 2)
        self.start = arc[:, 0]
        self.span = np.maximum(arc[:, -1] - self.start, 1e-300)
        self.offset = 2.0 * np.arange(arc.shape[0])
        self.grid = ((arc - self.start[:, None]) / self.span[:, None]
                     + self.offset[:, None])                    # (P, S)
        self.flat = self.grid.ravel()
        self.flat_x = np.ravel(values[..., 0])                 # no copy when values is (2, P, S)
        self.flat_y = np.ravel(values[..., 1])                 # underneath (NurbsBasis.evaluate)

    def rows(self, query: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """query (P, M) arc lengths, row p on curve p -> x and y, each (P, M)."""
        rows = np.broadcast_to(np.arange(query.shape[0])[:, None], query.shape)
        return self.pairs(rows, query)

    def pairs(self, rows: np.ndarray, query: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Arc length query[i] on curve rows[i] (any equal shapes) -> x and y (that shape)."""
        q = (np.clip((query - self.start[rows]) / self.span[rows], 0.0, 1.0)
             + self.offset[rows])
        found = np.searchsorted(self.flat, q.ravel(), side="right").reshape(q.shape) - 1
        base = self.n * rows
        idx = np.clip(found - base, 0, self.n - 2) + base    # flat index of the left sample
        g0, g1 = self.flat.take(idx), self.flat.take(idx + 1)
        frac = np.clip((q - g0) / np.maximum(g1 - g0, 1e-300), 0.0, 1.0)
        x0, y0 = self.flat_x.take(idx), self.flat_y.take(idx)
        return (x0 + frac * (self.flat_x.take(idx + 1) - x0),
                y0 + frac * (self.flat_y.take(idx + 1) - y0))


@dataclass(frozen=True)
class Trajectory:
    """A robot waiting at its start until `departure`, then moving along a sampled curve at
    constant speed, resting at its goal."""

    points: np.ndarray   # (S, 2)
    arc: np.ndarray      # (S,) cumulative arc length
    speed: float
    safety_radius: float
    departure: float = 0.0

    @property
    def length(self) -> float:
        return float(self.arc[-1])

    @property
    def travel_time(self) -> float:
        return self.length / self.speed

    @property
    def arrival(self) -> float:
        return self.departure + self.travel_time

    @cached_property
    def reach(self) -> float:
        """Top speed of the interpolated position: speed x the largest chord / arc ratio."""
        chord = np.hypot(*np.diff(self.points, axis=0).T)
        return self.speed * max(1.0, float(np.max(chord / np.maximum(np.diff(self.arc), 1e-300))))

    def position_at(self, t: np.ndarray) -> np.ndarray:
        # (t - 0.0 is t: without a departure the positions are those of before, bit for bit)
        s = np.minimum(self.speed * np.maximum(np.asarray(t) - self.departure, 0.0), self.length)
        return np.stack(
            [np.interp(s, self.arc, self.points[:, 0]), np.interp(s, self.arc, self.points[:, 1])],
            axis=-1,
        )


_REFINE = 8          # curvature refinement: sub-samples per sample interval
_REFINE_FROM = 0.8   # refine around local curvature maxima above this fraction of the bound
_REFINE_SLOW = kernels.REFINE_SLOW  # ... and around local minima of the parametric speed
#                      below this fraction of its mean (a near-cusp's spike between samples)
_GRID = 0.02         # route seeds: finest grid step (m)
_GRID_CELLS = 18000  # route seeds: the step grows so that the grid has at most about this many
#                      cells (the paper's arena at 0.02 m); never beyond a quarter of the smallest rho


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
        # The same parameters refined _REFINE times: sample j of `basis` is row j * _REFINE
        # here. Used only around curvature peaks (see RobotProblem._curvature).
        lo, hi = self.basis.params[0], self.basis.params[-1]
        fine = np.linspace(lo, hi, (cfg.samples - 1) * _REFINE + 1)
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
        return (bounds, np.ascontiguousarray(f._grid()), float(f.grid_step), float(f.grid_error),
                np.ascontiguousarray(f.a), np.ascontiguousarray(f.b), np.ascontiguousarray(f.ab),
                np.ascontiguousarray(f.inv_ab2), np.ascontiguousarray(f.abx_per_dy), offsets,
                boxes)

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
        """The orientation points of both ends (eq. 4 where there is room; common.pose_ends)."""
        return orientation_points(robot, self.config, self.field.clearance)

    @cached_property
    def grid_step(self) -> float:
        """Step of the route seeds' grid: 0.02 m, coarser in large arenas (Dijkstra on a
        10 x 10 m arena at 0.02 m took seconds per robot), never coarser than rho / 4."""
        ws = self.scenario.workspace
        rho = min(r.safety_radius for r in self.scenario.robots)
        return float(min(max(_GRID, np.sqrt(ws.width * ws.height / _GRID_CELLS)),
                         max(_GRID, 0.25 * rho)))

    def guide(self, index: int) -> list[tuple[np.ndarray, np.ndarray]] | None:
        """Seed curves of robot `index` through free space: a list of (free points (n, 2),
        free weights (n,)) in absolute coordinates, or None without obstacles.

        Used to seed the initial population (Algorithm 1, line 3) and as the base of the
        restart rows of the explicit memory (AgentCore.explicit_memory): in a cluttered scenario
        the straight line crosses obstacles and local search from it stays stuck on the wrong
        side of them (or in a passage narrower than 2 rho, whose summed violation is small but
        never zero). Up to `_ROUTES` grid routes (each next one pays `_AVOID` times more within
        0.3 m of the earlier ones; in scenario 3 that gives a variant, mostly not another
        homotopy class), each turned into control points by `fit_route`, so that the *curve*
        clears the obstacles, not just its control polygon. Deterministic (no randomness, no
        fitness evaluations); cached per robot, about 0.2-0.3 s CPU per robot.
        """
        if not self.scenario.obstacles:
            return None
        cache = self.__dict__.setdefault("_guides", {})
        if index not in cache:
            cache[index] = self._route_seeds(index) or None
        return cache[index]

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


def _turning(cs: CurveSamples, arc: np.ndarray, kappa_max: np.ndarray) -> np.ndarray:
    """(P,): how far the tangent turns between neighbouring samples beyond kappa_max x the
    arc between them (radians, summed).

    A curve within the curvature bound turns by at most kappa_max x arc length, so this never
    rejects a feasible curve (5 % slack for the trapezoid arc); it catches what the sampled
    curvature cannot see: a cusp between two samples (the path doubling back, curvature
    infinite only at one point) or a peak sharper than the refinement around sampled maxima.
    """
    d1 = cs.d1
    speed = cs.speed
    moving = speed > cs.stationary_speed
    unit = d1 / np.where(moving, speed, 1.0)[..., None]
    cos = np.clip(np.sum(unit[:, 1:] * unit[:, :-1], axis=-1), -1.0, 1.0)
    turn = np.where(moving[:, 1:] & moving[:, :-1], np.arccos(cos), 0.0)
    allowed = 1.05 * kappa_max[:, None] * np.diff(arc, axis=1) + 1e-9
    return np.maximum(0.0, turn - allowed).sum(axis=1)


@lru_cache(maxsize=4)
def geometry_of(scenario: Scenario) -> ScenarioGeometry:
    """The scenario's ScenarioGeometry, shared by everything in this process that plans it
    (the coordinator, an in-process pool's agents, a service's next run of the same scenario):
    its route seeds and clearance grid are computed once. A geometry depends on the scenario
    alone (the seed is part of it), so sharing changes no plan."""
    return ScenarioGeometry(scenario)


@dataclass(frozen=True)
class Evaluation:
    cost: np.ndarray       # (P,)
    violation: np.ndarray  # (P,)
    clearance: np.ndarray  # (P,) h0
    curvature: np.ndarray  # (P,) h1
    temporal: np.ndarray   # (P,) h2
    length: np.ndarray     # (P,)
    travel_time: np.ndarray  # (P,) length / speed
    pairs: np.ndarray        # (P, J) h2 against each other robot (J in robot order)
    arrival: np.ndarray | None = None  # (P,) departure + travel time


class RobotProblem:
    """Subproblem of robot `index`: its decision vectors against the others' shared curves."""

    def __init__(self, geometry: ScenarioGeometry, index: int, reference: Curve,
                 others: dict[int, Curve]):
        self.geometry = geometry
        self.index = index
        self.robot: Robot = geometry.scenario.robots[index]
        self.encoding = geometry.encodings[index]
        self.reference = reference
        self.others = [geometry.trajectory(j, c) for j, c in sorted(others.items()) if j != index]
        self.lower, self.upper = self.encoding.lower, self.encoding.upper
        self._others_horizon = max((o.arrival for o in self.others), default=0.0)
        self._others_radius = np.array([o.safety_radius for o in self.others])
        self._others_speed = np.array([o.speed for o in self.others])
        # Top speed of each other's interpolated position (speed x largest chord/arc ratio).
        self._others_reach = np.array([o.reach for o in self.others])
        self._others_x = self._others_y = np.zeros((len(self.others), 0))

    def evaluate(self, x: np.ndarray) -> Evaluation:
        """Cost and constraints of the decision vectors x (P, D), by the compiled kernels
        (common.kernels); equal to `evaluate_numpy` to rounding."""
        cfg = self.geometry.config
        robot = self.robot
        geo = self.geometry
        points, weights, speed = self.encoding.decode(x, self.reference)
        speed = speed.astype(float, copy=False)   # the kernels' argument types, whatever x's
        departure = self.encoding.departures(x).astype(float, copy=False)
        kappa_max = (1.0 - cfg.curvature_margin) * robot.omega_max / speed
        xs, ys, arc, h0, h1 = kernels.own_terms(
            points, weights, *geo.basis_band, geo.basis.params, *geo.fine_band, _REFINE,
            _REFINE_FROM, _STATIONARY_FRACTION, kappa_max,
            robot.safety_radius + cfg.separation_margin, *geo.compiled_field)
        length = arc[:, -1]
        travel_time = length / speed
        arrival = departure + travel_time
        # the paper's cost with the arrival for the travel time: waiting costs what it delays
        cost = cfg.alpha1 * arrival + cfg.alpha2 * (speed - robot.v_pref) ** 2
        pop = len(speed)
        if self.others:
            dt = cfg.time_step
            steps = int(np.ceil(max(arrival.max(), self._others_horizon) / dt)) + 1
            self._extend_others(steps)
            needed = (self._others_radius + robot.safety_radius + cfg.separation_margin
                      + 0.5 * dt * (speed[:, None] + self._others_speed))            # (P, J)
            pairs = kernels.temporal_pairs(xs, ys, arc, speed, departure, arrival, self._others_x,
                                           self._others_y, needed, self._others_reach, dt,
                                           self._others_horizon, _COARSE, _COARSE * _TOP)
        else:
            pairs = np.zeros((pop, 0))
        h2 = pairs.sum(axis=1)
        return Evaluation(cost, h0 + h1 + h2, h0, h1, h2, length, travel_time, pairs, arrival)

    def evaluate_numpy(self, x: np.ndarray) -> Evaluation:
        """The same evaluation in numpy, batch-wise (the reference of the compiled path)."""
        cfg = self.geometry.config
        robot = self.robot
        points, weights, speed = self.encoding.decode(x, self.reference)
        departure = self.encoding.departures(x)
        cs = self.geometry.basis.evaluate(points, weights)
        arc = cs.arc_length()
        length = arc[:, -1]
        travel_time = length / speed
        arrival = departure + travel_time
        cost = cfg.alpha1 * arrival + cfg.alpha2 * (speed - robot.v_pref) ** 2

        # h0: clearance rho from walls and obstacles, plus half the gap to the neighbour samples.
        gap = np.diff(arc, axis=1)
        zero = np.zeros((arc.shape[0], 1))
        half_gap = 0.5 * np.maximum(np.hstack([zero, gap]), np.hstack([gap, zero]))
        needed = robot.safety_radius + cfg.separation_margin + half_gap
        h0 = self.geometry.field.shortfall(cs.points, needed).sum(axis=1)

        # h1: curvature bound kappa <= omega_max / v, with a relative margin for between samples.
        kappa_max = (1.0 - cfg.curvature_margin) * robot.omega_max / speed
        h1 = self._curvature(cs, points, weights, kappa_max) + _turning(cs, arc, kappa_max)

        pairs = self._temporal(cs.points, arc, speed, departure, arrival)
        h2 = pairs.sum(axis=1)
        return Evaluation(cost, h0 + h1 + h2, h0, h1, h2, length, travel_time, pairs, arrival)

    def _curvature(self, cs: CurveSamples, points, weights, kappa_max) -> np.ndarray:
        """h1 at the samples, plus the excess of curvature peaks that fall between samples.

        Curvature is not Lipschitz like distance: a large weight makes a sharp peak that 150
        samples can miss by several percent (seen: 3.7 % against a 2 % margin, rejected by the
        dense validator). So every local maximum above _REFINE_FROM of the bound is re-sampled
        _REFINE times finer over its two neighbouring intervals; the worst refined excess is
        added. So is every local minimum of the parametric speed below _REFINE_SLOW of its mean:
        at a near-cusp the curvature spikes between two samples that both look harmless (a plan
        of the generality benchmark: sampled 1.31 1/m, dense 2.14, bound 1.63). Only
        near-critical candidates pay, and h1 stays 0 iff every checked point passes.
        """
        kappa = cs.curvature()
        h1 = np.maximum(0.0, kappa - kappa_max[:, None]).sum(axis=1)
        inner = kappa[:, 1:-1]
        speed = cs.speed
        slow = speed[:, 1:-1]
        peak = (((inner >= kappa[:, :-2]) & (inner >= kappa[:, 2:])
                 & (inner > _REFINE_FROM * kappa_max[:, None]))
                | ((slow <= speed[:, :-2]) & (slow <= speed[:, 2:])
                   & (slow < _REFINE_SLOW * speed.mean(axis=1)[:, None])))
        rows, cols = np.nonzero(peak)
        if rows.size == 0:
            return h1
        cols = cols + 1
        fine = self.geometry.fine
        idx = cols[:, None] * _REFINE + np.arange(-_REFINE + 1, _REFINE)[None, :]  # (Q, R')
        w = weights[rows]                                             # (Q, Np)
        homogeneous = np.concatenate([points[rows] * w[..., None], w[..., None]], axis=-1)
        # One batched product for the basis and both derivatives: (Q, 3R', Np) @ (Q, Np, 3).
        b = fine.by_sample[idx].reshape(len(rows), -1, w.shape[1])   # (Q, R' * 3, Np)
        r = (b @ homogeneous).reshape(len(rows), idx.shape[1], 3, 3)
        n0, n1, n2 = r[:, :, 0, :2], r[:, :, 1, :2], r[:, :, 2, :2]
        w0, w1, w2 = r[:, :, 0, 2:], r[:, :, 1, 2:], r[:, :, 2, 2:]
        c = n0 / w0
        d1 = (n1 - w1 * c) / w0
        d2 = (n2 - 2.0 * w1 * d1 - w2 * c) / w0
        # As CurveSamples.curvature, but "stationary" relative to the whole curve's mean speed.
        cross = d1[..., 0] * d2[..., 1] - d1[..., 1] * d2[..., 0]
        spd = np.hypot(d1[..., 0], d1[..., 1])
        moving = spd > cs.stationary_speed[rows]
        ref = np.where(moving, np.abs(cross) / np.where(moving, spd, 1.0) ** 3, 0.0)
        excess = np.maximum(0.0, ref - kappa_max[rows, None]).max(axis=1)
        np.add.at(h1, rows, excess)
        return h1

    def _temporal(self, points, arc, speed, departure, arrival) -> np.ndarray:
        """h2 per other robot, (P, J): separation rho_i + rho_j at every instant until both rest
        (a robot stands at its start until its departure and at its goal after its arrival).

        Instants are a fixed grid t_k = k * dt, so the others' positions (fixed during a run)
        are computed once. A coarse pass every _COARSE instants first proves most windows
        safe: positions move at bounded speed, so a window whose ends clear the separation by
        the distance both robots can cover in it contributes exactly 0 at every fine instant.
        Only the remaining windows are checked instant by instant; the sum equals the full
        fine-grid sum.
        """
        pop = points.shape[0]
        nj = len(self.others)
        if not self.others:
            return np.zeros((pop, 0))
        cfg = self.geometry.config
        dt = cfg.time_step
        steps = int(np.ceil(max(arrival.max(), self._others_horizon) / dt)) + 1
        self._extend_others(steps)
        # Relative position moves at most (v_i + v_j) * dt between instants: half a step of margin.
        needed = (self._others_radius + self.robot.safety_radius + cfg.separation_margin
                  + 0.5 * dt * (speed[:, None] + self._others_speed))                # (P, J)
        length = arc[:, -1]
        along = ArcLookup(arc, points)

        coarse = np.arange(0, steps, _COARSE)
        if coarse[-1] != steps - 1:
            coarse = np.append(coarse, steps - 1)
        moved = np.maximum(dt * coarse - departure[:, None], 0.0)     # time on the move (P, C)
        own_x, own_y = along.rows(np.minimum(speed[:, None] * moved, length[:, None]))
        at_x, at_y = self._others_x[:, coarse], self._others_y[:, coarse]          # (J, C)
        # How fast the interpolated positions can move (a chord may outrun its arc estimate).
        chord = np.hypot(*np.diff(points, axis=1).transpose(2, 0, 1))
        rate = np.max(chord / np.maximum(np.diff(arc, axis=1), 1e-300), axis=1, initial=1.0)
        reach = (speed * rate)[:, None] + self._others_reach[None, :]               # (P, J)

        # Top pass over windows of _TOP coarse windows (pairs far apart for a while are then
        # skipped); then the coarse windows inside the unsafe top ones.
        top = np.arange(0, len(coarse), _TOP)
        if top[-1] != len(coarse) - 1:
            top = np.append(top, len(coarse) - 1)
        dist_t = _distance(at_x[None, :, top], at_y[None, :, top],
                           own_x[:, None, top], own_y[:, None, top])                 # (P, J, U)
        p, j, u = np.nonzero(_unsafe(dist_t[..., :-1], dist_t[..., 1:], reach[..., None],
                                     dt * np.diff(coarse[top]), needed[..., None]))
        if p.size == 0:
            return np.zeros((pop, nj))
        c = top[u][:, None] + np.arange(_TOP)                                        # (Q, _TOP)
        inside = c < top[u + 1][:, None]
        c = c[inside]
        p = np.broadcast_to(p[:, None], inside.shape)[inside]
        j = np.broadcast_to(j[:, None], inside.shape)[inside]
        d0 = _distance(at_x[j, c], at_y[j, c], own_x[p, c], own_y[p, c])
        d1 = _distance(at_x[j, c + 1], at_y[j, c + 1], own_x[p, c + 1], own_y[p, c + 1])
        near = _unsafe(d0, d1, reach[p, j], dt * (coarse[c + 1] - coarse[c]), needed[p, j])
        p, j, c = p[near], j[near], c[near]                                          # unsafe windows
        if p.size == 0:
            return np.zeros((pop, nj))
        # Window c holds instants coarse[c] .. coarse[c+1] - 1; the last one also steps - 1.
        # Each candidate is checked only until both it and the others rest, whatever the rest
        # of its batch needs: its h2 must not depend on which batch it came in.
        own_steps = np.ceil(np.maximum(arrival, self._others_horizon) / dt) + 1
        end = np.where(c == len(coarse) - 2, steps, coarse[np.minimum(c + 1, len(coarse) - 1)])
        k = coarse[c][:, None] + np.arange(_COARSE + 1)                             # (Q, W)
        inside = k < np.minimum(end, own_steps[p])[:, None]
        k = k[inside]
        p = np.broadcast_to(p[:, None], inside.shape)[inside]
        j = np.broadcast_to(j[:, None], inside.shape)[inside]
        x, y = along.pairs(p, np.minimum(speed[p] * np.maximum(dt * k - departure[p], 0.0),
                                         length[p]))
        excess = np.maximum(0.0, needed[p, j] - _distance(self._others_x[j, k],
                                                          self._others_y[j, k], x, y))
        return np.bincount(p * nj + j, weights=excess, minlength=pop * nj).reshape(pop, nj)

    def _extend_others(self, steps: int) -> None:
        """self._others_x / _others_y (J, >= steps): the other robots' positions at
        t_k = k * dt (they rest at their goals); computed once per run, extended on demand."""
        if self._others_x.shape[1] < steps:
            t = self.geometry.config.time_step * np.arange(steps)
            at = np.stack([o.position_at(t) for o in self.others])                 # (J, K, 2)
            self._others_x, self._others_y = at[..., 0].copy(), at[..., 1].copy()


def evaluate_solution(geometry: ScenarioGeometry, curves: list[Curve]) -> list[Evaluation]:
    """Every robot's own evaluation within the complete solution `curves` (one per robot)."""
    out = []
    for i, curve in enumerate(curves):
        others = {j: c for j, c in enumerate(curves) if j != i}
        problem = RobotProblem(geometry, i, curve, others)
        out.append(problem.evaluate(problem.encoding.encode_at_reference(curve)[None, :]))
    return out
