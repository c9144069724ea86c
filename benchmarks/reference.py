"""The per-candidate reference evaluator: the same cost and constraints as
`common.planner.problem.RobotProblem.evaluate`, computed one candidate at a time as a careful
implementation with the usual libraries would, the way the paper's code works (one decision
vector per call, no batching across candidates).

Per candidate:

* the curve: geomdl evaluates the B-spline of the homogeneous control points (x w, y w, w) on
  the planner's knot vector (`common.curves.nurbs.knot_vector`) at the sample parameters, and
  its first two hodographs (the derivative B-splines, degree k - 1 and k - 2, whose control
  points are the scaled differences of the curve's), with `evaluate_list`. The rational
  position and derivatives follow by the quotient rule (numpy). This is geomdl's fast path: its
  own `derivatives(u)` builds the basis derivatives of every point in Python and is ~3x slower;
* arc length: the trapezoid rule on the speeds (numpy);
* h0: walls in numpy; obstacles with shapely's vectorised distance to each polygon's boundary
  and `contains_xy` (signed), against rho + margin + half the gap to the neighbour samples;
* h1: curvature at the samples (numpy), plus the excess of the curvature peaks (and
  near-cusps) re-sampled 8 times finer (geomdl again, on the refined parameters only), as
  the planner's h1 (kernels._curvature_term), plus the tangent's turning between samples
  beyond the bound (kernels._turning_term);
* h2: the instants t_k = k dt as a numpy grid: the candidate's positions by np.interp along its
  arc, the distances to every other robot's positions at once.

Why this is a fair reference: it does per candidate what the compiled evaluator does, with the
libraries one would reach for, and each library does its part in one call over all samples
(geomdl per curve, shapely and numpy per array). What it cannot do is amortise the Python and
library call overhead over a whole population, which is what the batched and compiled
evaluators are for. The others' shared curves do not depend on the candidate, so their
positions at the instants are computed once per problem, as every evaluator caches them.

Agreement with the planner's evaluator (tests/test_benchmarks.py): cost to 1e-9 relative,
violation to 1e-6 relative + 1e-9 absolute. One difference by design: the batched h2 sums over
the instants up to the longest travel time in the *batch*, the reference up to this
candidate's own (and the others'); the agreement check therefore evaluates the batched
evaluator one row at a time.
"""
from __future__ import annotations

import math

import numpy as np
import shapely
from geomdl import BSpline
from shapely.geometry import Polygon

from common.curves.encoding import Curve
from common.curves.nurbs import knot_vector, moving_domain
from common.planner.scenario_geometry import REFINE as _REFINE
from common.planner.scenario_geometry import ScenarioGeometry
from common.planner.kernels import REFINE_SLOW as _REFINE_SLOW
from common.planner.problem import _REFINE_FROM

_STATIONARY_FRACTION = 1e-4  # as common.curves.nurbs


def _hodograph(ctrl: np.ndarray, knots: np.ndarray, degree: int) -> tuple[np.ndarray, np.ndarray]:
    """Control points and knots of the derivative of a B-spline (degree - 1)."""
    n = len(ctrl)
    scale = degree / (knots[degree + 1:degree + n] - knots[1:n])
    return scale[:, None] * (ctrl[1:] - ctrl[:-1]), knots[1:-1]


def _bspline(ctrl: np.ndarray, knots: np.ndarray, degree: int) -> BSpline.Curve:
    curve = BSpline.Curve(normalize_kv=False)   # the hodographs' knots do not span [0, 1]
    curve.degree = degree
    curve.ctrlpts = ctrl.tolist()
    curve.knotvector = knots.tolist()
    return curve


class RationalCurve:
    """One NURBS curve as geomdl B-splines of its homogeneous coordinates and two hodographs."""

    def __init__(self, control_points: np.ndarray, weights: np.ndarray, degree: int,
                 clamped: bool):
        knots = knot_vector(len(weights), degree, clamped)
        h0 = np.column_stack([control_points * weights[:, None], weights])
        h1, k1 = _hodograph(h0, knots, degree)
        h2, k2 = _hodograph(h1, k1, degree - 1)
        self.curves = (_bspline(h0, knots, degree), _bspline(h1, k1, degree - 1),
                       _bspline(h2, k2, degree - 2))

    def at(self, params: list[float]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Positions, first and second derivatives at `params`, each (len(params), 2)."""
        a, b, c = (np.asarray(curve.evaluate_list(params)) for curve in self.curves)
        w, w1, w2 = a[:, 2:], b[:, 2:], c[:, 2:]
        pos = a[:, :2] / w
        d1 = (b[:, :2] - w1 * pos) / w
        d2 = (c[:, :2] - 2.0 * w1 * d1 - w2 * pos) / w
        return pos, d1, d2


def _curvature(d1: np.ndarray, d2: np.ndarray, stationary: float) -> np.ndarray:
    speed = np.hypot(d1[:, 0], d1[:, 1])
    cross = np.abs(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0])
    moving = speed > stationary
    return np.where(moving, cross / np.where(moving, speed, 1.0) ** 3, 0.0)


class ReferenceProblem:
    """Subproblem of robot `index` against the others' curves, one candidate at a time."""

    def __init__(self, geometry: ScenarioGeometry, index: int, reference: Curve,
                 others: dict[int, Curve]):
        sc = geometry.scenario
        self.cfg = cfg = sc.planner
        self.scenario = sc
        self.robot = sc.robots[index]
        self.encoding = geometry.encodings[index]
        self.reference = reference
        self.degree = cfg.degree
        n_control = self.encoding.n_control
        lo, hi = moving_domain(knot_vector(n_control, cfg.degree, cfg.clamped_knots), cfg.degree)
        self.params_array = np.linspace(lo, hi, cfg.samples)
        self.params = self.params_array.tolist()
        self.fine = np.linspace(lo, hi, (cfg.samples - 1) * _REFINE + 1)
        self.polygons = [Polygon(p) for p in sc.obstacles]
        self.boundaries = [p.exterior for p in self.polygons]
        for geometry_object in self.polygons + self.boundaries:
            shapely.prepare(geometry_object)
        # the others: sampled once, then their positions at every instant (they rest at the end)
        self.others = []   # (speed, safety_radius, arrival, arc, points, departure)
        for j, c in sorted(others.items()):
            if j == index:
                continue
            pos, d1, _ = RationalCurve(c.control_points, c.weights, cfg.degree,
                                       cfg.clamped_knots).at(self.params)
            arc = self._arc(d1)
            self.others.append((float(c.speed), sc.robots[j].safety_radius,
                                c.departure + arc[-1] / float(c.speed), arc, pos, c.departure))
        self.horizon = max((o[2] for o in self.others), default=0.0)
        self._other_x = self._other_y = np.zeros((len(self.others), 0))
        self._other_speed = np.array([o[0] for o in self.others])
        self._other_radius = np.array([o[1] for o in self.others])

    def _arc(self, d1: np.ndarray) -> np.ndarray:
        speed = np.hypot(d1[:, 0], d1[:, 1])
        steps = 0.5 * (speed[1:] + speed[:-1]) * np.diff(self.params_array)
        return np.concatenate([[0.0], np.cumsum(steps)])

    def _others_until(self, steps: int) -> None:
        if self._other_x.shape[1] < steps:
            t = self.cfg.time_step * np.arange(steps)
            xs, ys = [], []
            for speed, _, _, arc, pos, departure in self.others:
                s = np.clip(speed * (t - departure), 0.0, arc[-1])   # waits at its start
                xs.append(np.interp(s, arc, pos[:, 0]))
                ys.append(np.interp(s, arc, pos[:, 1]))
            self._other_x, self._other_y = np.array(xs), np.array(ys)

    def clearance(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Signed distance of points to the nearest wall or obstacle (negative inside one)."""
        ws = self.scenario.workspace
        inside = np.minimum(np.minimum(x - ws.xmin, ws.xmax - x), np.minimum(y - ws.ymin, ws.ymax - y))
        out_x = np.maximum(np.maximum(ws.xmin - x, x - ws.xmax), 0.0)
        out_y = np.maximum(np.maximum(ws.ymin - y, y - ws.ymax), 0.0)
        d = np.where(inside >= 0.0, inside, -np.hypot(out_x, out_y))
        if self.polygons:
            points = shapely.points(x, y)
            for poly, ring in zip(self.polygons, self.boundaries):
                dist = shapely.distance(ring, points)
                d = np.minimum(d, np.where(shapely.contains_xy(poly, x, y), -dist, dist))
        return d

    # --- one candidate -----------------------------------------------------------------------
    def evaluate_one(self, x) -> tuple[float, float, float, float, float]:
        """(cost, violation, h0, h1, h2) of one decision vector."""
        cfg, robot = self.cfg, self.robot
        points, weights, speed = self.encoding.decode(np.asarray(x, float)[None, :], self.reference)
        v = float(speed[0])
        departure = float(self.encoding.departures(np.asarray(x, float)[None, :])[0])
        curve = RationalCurve(points[0], weights[0], self.degree, self.cfg.clamped_knots)
        pos, d1, d2 = curve.at(self.params)
        arc = self._arc(d1)
        length = float(arc[-1])
        arrival = departure + length / v
        cost = cfg.alpha1 * arrival + cfg.alpha2 * (v - robot.v_pref) ** 2

        # h0
        gap = np.diff(arc)
        half_gap = 0.5 * np.maximum(np.concatenate([[0.0], gap]), np.concatenate([gap, [0.0]]))
        needed = robot.safety_radius + cfg.separation_margin + half_gap
        h0 = float(np.maximum(0.0, needed - self.clearance(pos[:, 0], pos[:, 1])).sum())

        # h1 at the samples, then refined around the peaks
        kappa_max = (1.0 - cfg.curvature_margin) * robot.omega_max / v
        stationary = _STATIONARY_FRACTION * max(float(np.hypot(d1[:, 0], d1[:, 1]).mean()), 1e-300)
        kappa = _curvature(d1, d2, stationary)
        h1 = float(np.maximum(0.0, kappa - kappa_max).sum())
        inner = kappa[1:-1]
        spd = np.hypot(d1[:, 0], d1[:, 1])
        slow = spd[1:-1]
        peaks = np.flatnonzero(((inner >= kappa[:-2]) & (inner >= kappa[2:])
                                & (inner > _REFINE_FROM * kappa_max))
                               | ((slow <= spd[:-2]) & (slow <= spd[2:])
                                  & (slow < _REFINE_SLOW * spd.mean()))) + 1
        if peaks.size:
            idx = peaks[:, None] * _REFINE + np.arange(-_REFINE + 1, _REFINE)
            _, f1, f2 = curve.at(self.fine[idx.ravel()].tolist())
            fine = _curvature(f1, f2, stationary).reshape(idx.shape)
            h1 += float(np.maximum(0.0, fine - kappa_max).max(axis=1).sum())
        # and the tangent's turning between neighbouring samples beyond 1.05 kappa_max x arc
        # (a stationary sample, a cusp right on it, is stepped over)
        speed_s = np.hypot(d1[:, 0], d1[:, 1])
        moving = np.flatnonzero(speed_s > stationary)
        unit = d1[moving] / speed_s[moving][:, None]
        cos = np.clip(np.sum(unit[1:] * unit[:-1], axis=1), -1.0, 1.0)
        allowed = 1.05 * kappa_max * np.diff(arc[moving]) + 1e-9
        h1 += float(np.maximum(0.0, np.arccos(cos) - allowed).sum())

        # h2: the instants as a grid, every other robot at once
        h2 = 0.0
        if self.others:
            dt = cfg.time_step
            steps = int(math.ceil(max(arrival, self.horizon) / dt)) + 1
            self._others_until(steps)
            s = np.clip(v * (dt * np.arange(steps) - departure), 0.0, length)
            px, py = np.interp(s, arc, pos[:, 0]), np.interp(s, arc, pos[:, 1])
            need = (self._other_radius + robot.safety_radius + cfg.separation_margin
                    + 0.5 * dt * (v + self._other_speed))
            dist = np.hypot(self._other_x[:, :steps] - px, self._other_y[:, :steps] - py)
            h2 = float(np.maximum(0.0, need[:, None] - dist).sum())
        return cost, h0 + h1 + h2, h0, h1, h2

    def evaluate(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Cost and violation of each row of `x`, one candidate at a time."""
        out = np.array([self.evaluate_one(row)[:2] for row in np.atleast_2d(x)])
        return out[:, 0], out[:, 1]
