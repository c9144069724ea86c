"""Explicit memory (Algorithm 1, line 20): the population an agent's run starts from, built
around and including the robot's accepted best.

Row 0 is the accepted best itself (zero displacement). The rest is split in two:

* local rows: the best perturbed at a per-row scale drawn log-uniformly over two decades. With
  ~15 generations per run the population has to already hold fine steps (a few mm, to shave a
  detour) and coarse ones (tens of cm, to change how a robot dodges). Weights are perturbed in
  log space (they act by ratios), the speed only slightly around the best.
* detour rows (fraction `reinit_uniform`): smooth lateral bends of all free points together
  (two sine modes across the free points plus a little noise): getting around an obstacle or
  another robot needs neighbouring points to move the same way. From epoch 1 a fraction
  `reinit_restart` of them bends around the robot's base route (the straight line, or a route
  seed) instead of around the best, so that a detour taken against curves that have since
  moved is not kept for good; in the extra epochs of a run still infeasible after its epochs,
  a fraction `extra_restart` (by default all of them).

At epoch 0 (evaluation only) the bends reach `initial_spread` times the displacement bound,
half of the population is built around the route seeds (`ScenarioGeometry.guide`), and the
robot's curve in the seed plan replaces the last row. A departure time, where the encoding has
one, is a last column (`departure_column`). docs/quality.md has the measurements behind each.
"""
from __future__ import annotations

import numpy as np

from common.curves.encoding import Curve, PathEncoding
from common.planner.scenario_geometry import ScenarioGeometry


def population(geometry: ScenarioGeometry, robot: int, reference: Curve,
               rng: np.random.Generator, size: int, epoch: int, planned: Curve | None,
               bounds: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    """The (size, D) initial population of robot `robot`'s run in `epoch`, clipped to
    `bounds`; every random draw from `rng`, in a fixed order."""
    cfg = geometry.config
    enc = geometry.encodings[robot]
    bound = enc.displacement_bound * (cfg.initial_spread if epoch == 0 else 1.0)
    best = enc.encode_at_reference(reference)[: enc.speed_index + 1]
    rows = size - 1
    n_detour = int(round(cfg.reinit_uniform * rows))
    n_local = rows - n_detour
    local = _local_rows(enc, best, rng, n_local, bound, cfg.reinit_sigma)
    detour = _detour_rows(enc, best, rng, n_detour, bound)
    # a run still infeasible after its epochs has stalled: in its extra epochs more (by default
    # all) of the detour rows restart from a base route
    restart = cfg.extra_restart if epoch > cfg.epochs else cfg.reinit_restart
    if epoch > 0 and restart > 0:
        _bend_around_base_routes(geometry, robot, reference, detour, rng,
                                 int(round(restart * n_detour)))
    pop = np.vstack([best[None, :], local, detour])
    seeds = geometry.guide(robot) if epoch == 0 else None
    if seeds:
        _around_route_seeds(geometry, robot, reference, pop, best, seeds, rows)
    if planned is not None:
        n = enc.n_free
        pop[-1, : 2 * n] = (planned.control_points[enc.free_slice]
                            - reference.control_points[enc.free_slice]).ravel()
        pop[-1, 2 * n: 3 * n] = planned.weights[enc.free_slice]
        pop[-1, -1] = planned.speed
    if enc.departs:
        pop = np.hstack([pop, departure_column(enc, reference, rng, size, n_local, planned)])
    return np.clip(pop, *bounds)


def _local_rows(enc: PathEncoding, best, rng, count: int, bound: float, sigma: float):
    n = enc.n_free
    w_best, v_best = best[2 * n: 3 * n], best[-1]
    # The speed's spread is scaled by the *last* variable's range: with a departure variable
    # that is the departure's (tens of seconds), so these speeds are mostly clipped to v_min
    # or v_max. Scaling by the speed's own range was measured worse (docs/quality.md,
    # 2026-12-17, fourth session), so the extremes stay.
    v_lo, v_hi = enc.lower[-1], enc.upper[-1]
    scale = np.exp(rng.uniform(np.log(0.01), 0.0, size=(count, 1)))
    disp = rng.normal(size=(count, 2 * n)) * (sigma * 2.0 * bound) * scale
    logw = np.log(w_best) + rng.normal(size=(count, n)) * 0.7 * scale
    speed = v_best + rng.normal(size=(count, 1)) * (v_hi - v_lo) * 0.3 * scale
    return np.hstack([disp, np.exp(logw), speed])


def _detour_rows(enc: PathEncoding, best, rng, count: int, bound: float):
    """Lateral profile a1 sin(pi t) + a2 sin(2 pi t) at the free points, plus noise."""
    n = enc.n_free
    w_best, v_best = best[2 * n: 3 * n], best[-1]
    v_lo, v_hi = enc.lower[-1], enc.upper[-1]     # (as in _local_rows)
    t = np.arange(1, n + 1) / (n + 1)
    a = rng.uniform(-1.0, 1.0, size=(count, 2)) * bound * np.array([1.0, 0.5])
    profile = a[:, :1] * np.sin(np.pi * t) + a[:, 1:] * np.sin(2 * np.pi * t)   # (R, n)
    offset = profile[..., None] * _lateral(enc)                                 # (R, n, 2)
    offset = offset + rng.normal(size=offset.shape) * 0.05 * bound
    logw = np.log(w_best) + rng.normal(size=(count, n)) * 0.3
    speed = np.where(rng.random((count, 1)) < 0.25,
                     rng.uniform(v_lo, v_hi, size=(count, 1)), v_best)
    return np.hstack([offset.reshape(count, 2 * n), np.exp(logw), speed])


def _lateral(enc: PathEncoding) -> np.ndarray:
    """Unit normal of the robot's straight chord (between its inner orientation points)."""
    chord = enc.fixed_points[enc.inner_goal] - enc.fixed_points[enc.inner_start]
    chord = chord / max(float(np.hypot(*chord)), 1e-12)
    return np.array([-chord[1], chord[0]])


def _bend_around_base_routes(geometry, robot, reference, detour, rng, count: int) -> None:
    """The first `count` detour rows bend around the base routes (route seeds, else the
    straight line) instead of around the best, in place."""
    enc = geometry.encodings[robot]
    n = enc.n_free
    bases = [(f, w) for f, w in (geometry.guide(robot) or [])] or [
        (enc.straight_reference().control_points[enc.free_slice], np.ones(n))]
    free0 = reference.control_points[enc.free_slice]
    for r in range(count):
        free, weights = bases[r % len(bases)]
        row = detour[r]
        row[: 2 * n] += (free - free0).ravel()
        row[2 * n: 3 * n] = weights * np.exp(rng.normal(size=n) * 0.1)


def _around_route_seeds(geometry, robot, reference, pop, best, seeds, rows: int) -> None:
    """Half of epoch 0's rows, in place: each route seed itself plus local perturbations
    around it, at most at the speed its tightest turn allows."""
    enc = geometry.encodings[robot]
    n = enc.n_free
    m = rows // (2 * len(seeds))
    free0 = reference.control_points[enc.free_slice]
    speeds = geometry.seed_speeds(robot)
    for j, (free, weights) in enumerate(seeds):
        guided = best.copy()
        guided[: 2 * n] = (free - free0).ravel()
        guided[2 * n: 3 * n] = weights
        guided[-1] = min(guided[-1], speeds[j])
        a = 1 + j * m
        pop[a: a + m] = guided + (pop[a: a + m] - best) * 0.5
        pop[a] = guided


def departure_column(enc: PathEncoding, reference: Curve, rng: np.random.Generator, size: int,
                     n_local: int, planned: Curve | None) -> np.ndarray:
    """The departure times of an explicit-memory population (size, 1): the best's in row 0
    and in most rows, a small change of it in the local rows, and a uniform draw over the
    whole range in a quarter of the rest (waiting long enough to let another robot by is
    not a small step from leaving at once)."""
    dmax, lo = enc.departure_max, enc.hold
    column = np.full(size, min(max(reference.departure, lo), lo + dmax))
    scale = np.exp(rng.uniform(np.log(0.01), 0.0, size=n_local))
    column[1: 1 + n_local] += rng.normal(size=n_local) * 0.1 * dmax * scale
    far = 1 + n_local + np.flatnonzero(rng.random(size - 1 - n_local) < 0.25)
    column[far] = lo + rng.uniform(0.0, dmax, size=len(far))
    if planned is not None:
        column[-1] = planned.departure
    return column[:, None]
