"""The numpy evaluator the compiled kernels replaced: `NumpyEvaluator(problem).evaluate(x)`
gives what `RobotProblem.evaluate` gives, to rounding, batch-wise in numpy.

Kept out of the planner on purpose: it is the oracle of tests/test_compiled.py (every term of
every candidate compared with the kernels') and the "numpy" column of the throughput
benchmark, not a second implementation to maintain. A new constraint is written once, in
common/planner/constraints.py and the kernels; this file only needs it to be checked against
numpy as well.
"""
from __future__ import annotations

import numpy as np

from common.curves.nurbs import CurveSamples
from common.planner.constraints import clearance_needed, separation_needed
from common.planner.kernels import REFINE_SLOW as _REFINE_SLOW
from common.planner.problem import (_COARSE, _REFINE, _REFINE_FROM, _TOP, Evaluation,
                                    RobotProblem)
from common.planner.trajectory import ArcLookup


def _distance(ax, ay, bx, by) -> np.ndarray:
    dx, dy = ax - bx, ay - by
    return np.sqrt(dx * dx + dy * dy)


def _unsafe(d0, d1, reach, span, needed) -> np.ndarray:
    """Whether a window may hold an instant closer than `needed`: the distance moves at most
    `reach` per second, so inside it is at least max(d0 - r (t - t0), d1 - r (t1 - t)) >=
    (d0 + d1 - r (t1 - t0)) / 2."""
    return 0.5 * (d0 + d1 - reach * span) < needed


class NumpyEvaluator:
    """RobotProblem.evaluate in numpy for one `RobotProblem` (its geometry, robot, encoding,
    reference and the others' positions, read from it)."""

    def __init__(self, problem: RobotProblem):
        self.problem = problem

    def __getattr__(self, name):      # the problem's attributes, read as its own
        return getattr(self.problem, name)

    def evaluate(self, x: np.ndarray) -> Evaluation:
        """RobotProblem.evaluate of decision vectors x (P, D), in numpy, batch-wise."""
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
        needed = clearance_needed(robot.safety_radius, cfg) + half_gap
        h0 = self.geometry.field.shortfall(cs.points, needed).sum(axis=1)

        # h1: curvature bound kappa <= omega_max / v, with a relative margin for between samples.
        kappa_max = (1.0 - cfg.curvature_margin) * robot.omega_max / speed
        h1 = self._curvature(cs, points, weights, kappa_max) + _turning(cs, arc, kappa_max)

        pairs = self._temporal(cs.points, arc, speed, departure, arrival)
        terms = {"clearance": h0, "curvature": h1, "temporal": pairs.sum(axis=1)}
        return Evaluation.of(cost, terms, length, travel_time, pairs, arrival)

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
        steps = int(np.ceil(max(arrival.max(), self.others_horizon) / dt)) + 1
        self.extend_others(steps)
        needed = separation_needed(self.others_radius, self.robot.safety_radius,
                                   speed[:, None], self.others_speed, cfg)          # (P, J)
        along = ArcLookup(arc, points)
        coarse = np.arange(0, steps, _COARSE)
        if coarse[-1] != steps - 1:
            coarse = np.append(coarse, steps - 1)
        p, j, c = self._unsafe_windows(points, arc, speed, departure, along, coarse, needed)
        if p.size == 0:
            return np.zeros((pop, nj))
        # Window c holds instants coarse[c] .. coarse[c+1] - 1; the last one also steps - 1.
        # Each candidate is checked only until both it and the others rest, whatever the rest
        # of its batch needs: its h2 must not depend on which batch it came in.
        own_steps = np.ceil(np.maximum(arrival, self.others_horizon) / dt) + 1
        end = np.where(c == len(coarse) - 2, steps, coarse[np.minimum(c + 1, len(coarse) - 1)])
        k = coarse[c][:, None] + np.arange(_COARSE + 1)                             # (Q, W)
        inside = k < np.minimum(end, own_steps[p])[:, None]
        k = k[inside]
        p = np.broadcast_to(p[:, None], inside.shape)[inside]
        j = np.broadcast_to(j[:, None], inside.shape)[inside]
        x, y = along.pairs(p, np.minimum(speed[p] * np.maximum(dt * k - departure[p], 0.0),
                                         arc[p, -1]))
        excess = np.maximum(0.0, needed[p, j] - _distance(self.others_x[j, k],
                                                          self.others_y[j, k], x, y))
        return np.bincount(p * nj + j, weights=excess, minlength=pop * nj).reshape(pop, nj)

    def _unsafe_windows(self, points, arc, speed, departure, along: ArcLookup,
                        coarse: np.ndarray, needed: np.ndarray):
        """The coarse windows (candidate p, other robot j, window c) that may hold an instant
        closer than `needed`: a top pass over windows of _TOP coarse windows (pairs far apart
        for a while are skipped), then the coarse windows inside the unsafe top ones."""
        dt = self.geometry.config.time_step
        length = arc[:, -1]
        moved = np.maximum(dt * coarse - departure[:, None], 0.0)     # time on the move (P, C)
        own_x, own_y = along.rows(np.minimum(speed[:, None] * moved, length[:, None]))
        at_x, at_y = self.others_x[:, coarse], self.others_y[:, coarse]          # (J, C)
        # How fast the interpolated positions can move (a chord may outrun its arc estimate).
        chord = np.hypot(*np.diff(points, axis=1).transpose(2, 0, 1))
        rate = np.max(chord / np.maximum(np.diff(arc, axis=1), 1e-300), axis=1, initial=1.0)
        reach = (speed * rate)[:, None] + self.others_reach[None, :]               # (P, J)
        top = np.arange(0, len(coarse), _TOP)
        if top[-1] != len(coarse) - 1:
            top = np.append(top, len(coarse) - 1)
        dist_t = _distance(at_x[None, :, top], at_y[None, :, top],
                           own_x[:, None, top], own_y[:, None, top])                 # (P, J, U)
        p, j, u = np.nonzero(_unsafe(dist_t[..., :-1], dist_t[..., 1:], reach[..., None],
                                     dt * np.diff(coarse[top]), needed[..., None]))
        c = top[u][:, None] + np.arange(_TOP)                                        # (Q, _TOP)
        inside = c < top[u + 1][:, None]
        c = c[inside]
        p = np.broadcast_to(p[:, None], inside.shape)[inside]
        j = np.broadcast_to(j[:, None], inside.shape)[inside]
        d0 = _distance(at_x[j, c], at_y[j, c], own_x[p, c], own_y[p, c])
        d1 = _distance(at_x[j, c + 1], at_y[j, c + 1], own_x[p, c + 1], own_y[p, c + 1])
        near = _unsafe(d0, d1, reach[p, j], dt * (coarse[c + 1] - coarse[c]), needed[p, j])
        return p[near], j[near], c[near]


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
    prev, pairs = _previous_moving(moving)
    before = np.take_along_axis(unit, np.maximum(prev, 0)[..., None], axis=1)
    cos = np.clip(np.sum(unit * before, axis=-1), -1.0, 1.0)
    turn = np.where(pairs, np.arccos(cos), 0.0)
    gap = arc - np.take_along_axis(arc, np.maximum(prev, 0), axis=1)
    allowed = 1.05 * kappa_max[:, None] * gap + 1e-9
    return np.where(pairs, np.maximum(0.0, turn - allowed), 0.0).sum(axis=1)


def _previous_moving(moving: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For every sample (P, S), the last moving sample before it (-1: none), and whether the
    pair counts (both moving): a stationary sample (a cusp right on it) is stepped over, as
    in kernels._turning_term."""
    idx = np.arange(moving.shape[-1])
    last = np.maximum.accumulate(np.where(moving, idx, -1), axis=-1)
    prev = np.concatenate([np.full(moving.shape[:-1] + (1,), -1), last[..., :-1]], axis=-1)
    return prev, moving & (prev >= 0)
