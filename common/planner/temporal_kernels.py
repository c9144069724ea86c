"""Compiled temporal separation (h2): what `RobotProblem.evaluate` computes for every
candidate against every other robot, with the same determinism as common.planner.kernels
(plain loops, no BLAS, no fastmath; the threaded variant shares whole candidates among threads)."""
from __future__ import annotations

import math

import numpy as np

from common.compiled import njit, prange


@njit(cache=True)
def temporal_pairs(xs, ys, arc, speed, departure, arrival, others_x, others_y, needed,
                   others_reach, dt, horizon, coarse, top):
    """h2 per candidate and other robot (P, J): the excess of `needed` (P, J) over their distance
    at t_k = k dt for every k until both rest (as benchmarks/numpy_evaluator.py). Candidate p stands at
    its start until departure[p] and reaches its goal at arrival[p].

    Windows whose ends clear `needed` by the distance both can cover in between (reach: the
    fastest each interpolated position moves) contribute exactly 0 and are skipped: windows of
    `top` instants, inside an unsafe one windows of `coarse` instants, inside an unsafe one
    each instant. So the sum is the full one, in the order of the instants.
    """
    out = np.zeros((xs.shape[0], others_x.shape[0]))
    for p in range(xs.shape[0]):
        _pairs_one_inlined(p, xs, ys, arc, speed, departure, arrival, others_x, others_y,
                           needed, others_reach, dt, horizon, coarse, top, out)
    return out


@njit(cache=True, parallel=True)
def temporal_pairs_threaded(xs, ys, arc, speed, departure, arrival, others_x, others_y, needed,
                            others_reach, dt, horizon, coarse, top, chunks):
    """`temporal_pairs` with the candidates shared among numba's threads
    (common.planner.threads) in `chunks` shares: each row by one thread, through the same
    compiled body (`_pairs_one`), bit for bit the serial one's."""
    pop = xs.shape[0]
    out = np.zeros((pop, others_x.shape[0]))
    for c in prange(chunks):
        for p in range(c, pop, chunks):
            _pairs_one(p, xs, ys, arc, speed, departure, arrival, others_x, others_y, needed,
                       others_reach, dt, horizon, coarse, top, out)
    return out


@njit(cache=True)
def _pairs_one(p, xs, ys, arc, speed, departure, arrival, others_x, others_y, needed,
               others_reach, dt, horizon, coarse, top, out):
    """Row p of temporal_pairs into out[p] (not inlined into the threaded driver, and inlined
    into the serial one as `_pairs_one_inlined`, as kernels._own_one)."""
    n = xs.shape[1]
    v = speed[p]
    steps = int(math.ceil(max(arrival[p], horizon) / dt)) + 1
    px, py = _positions(xs[p], ys[p], arc[p], v, departure[p], dt, steps)
    rate = 1.0
    for s in range(n - 1):
        dx, dy = xs[p, s + 1] - xs[p, s], ys[p, s + 1] - ys[p, s]
        r = math.sqrt(dx * dx + dy * dy) / max(arc[p, s + 1] - arc[p, s], 1e-300)
        if r > rate:
            rate = r
    for j in range(others_x.shape[0]):
        out[p, j] = _pair_excess(px, py, others_x[j], others_y[j], needed[p, j],
                                 v * rate + others_reach[j], dt, steps, coarse, top)


_pairs_one_inlined = njit(cache=True, inline="always")(_pairs_one.py_func)


@njit(cache=True, inline="always")
def _positions(x, y, arc, v, wait, dt, steps):
    """One candidate's positions at every instant t_k = k dt, k < steps (it waits `wait` at its
    start, then drives at v; s rises with k, so the segment search walks forward)."""
    n = x.shape[0]
    length = arc[n - 1]
    px = np.empty(steps)
    py = np.empty(steps)
    seg = 0
    for k in range(steps):
        s = min(v * max(dt * k - wait, 0.0), length)
        while seg < n - 2 and arc[seg + 1] <= s:
            seg += 1
        g0, g1 = arc[seg], arc[seg + 1]
        f = min(max((s - g0) / max(g1 - g0, 1e-300), 0.0), 1.0)
        px[k] = x[seg] + f * (x[seg + 1] - x[seg])
        py[k] = y[seg] + f * (y[seg + 1] - y[seg])
    return px, py


@njit(cache=True, inline="always")
def _pair_excess(px, py, ox, oy, need, reach, dt, steps, coarse, top):
    """The summed excess of `need` over the distance of two position series: windows of `top`
    instants first (pairs far apart for a while skip them whole), then the `coarse` windows
    inside an unsafe one, then its instants."""
    if steps == 1:
        dx, dy = ox[0] - px[0], oy[0] - py[0]
        return max(0.0, need - math.sqrt(dx * dx + dy * dy))
    total = 0.0
    t0 = 0
    dx, dy = ox[0] - px[0], oy[0] - py[0]
    e0 = math.sqrt(dx * dx + dy * dy)
    while t0 < steps - 1:
        t1 = min(t0 + top, steps - 1)
        dx, dy = ox[t1] - px[t1], oy[t1] - py[t1]
        e1 = math.sqrt(dx * dx + dy * dy)
        if 0.5 * (e0 + e1 - reach * (dt * (t1 - t0))) < need:
            c0, d0 = t0, e0
            while c0 < t1:
                c1 = min(c0 + coarse, t1)
                if c1 == t1:
                    d1 = e1
                else:
                    dx, dy = ox[c1] - px[c1], oy[c1] - py[c1]
                    d1 = math.sqrt(dx * dx + dy * dy)
                if 0.5 * (d0 + d1 - reach * (dt * (c1 - c0))) < need:
                    stop = c1 + 1 if c1 == steps - 1 else c1
                    for k in range(c0, stop):
                        dx, dy = ox[k] - px[k], oy[k] - py[k]
                        total += max(0.0, need - math.sqrt(dx * dx + dy * dy))
                c0, d0 = c1, d1
        t0, e0 = t1, e1
    return total
