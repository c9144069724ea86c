"""Compiled per-candidate evaluation of a robot's own terms (arc length, h0, h1), and the
clearance grid; h2 is in common.planner.temporal_kernels. common.planner.warmup compiles them all.

The numpy evaluator (benchmarks/numpy_evaluator.py) is dominated by per-call overhead and
dozens of small array passes per batch; these loops do the same arithmetic once per sample.
Results equal the numpy path's to rounding (tests/test_compiled.py): the basis sums run over
the nonzero columns in a fixed order instead of a matrix product, sums are sequential, and
the temporal positions interpolate on the arc directly.

Deterministic by construction: plain loops, no BLAS and no `fastmath`, so LLVM may not
reorder or contract floating-point operations (on an FMA-capable x86-64 host the machine code
of these kernels holds no fused multiply-add: checked with `inspect_asm`, 2026-12-16, numba
0.68.1). Threads appear only in the `*_threaded` drivers, which hand whole candidates to
threads (common.planner.threads), each computed as the serial driver computes it. So the
result does not depend on the thread count or on which module loaded first. The arithmetic is
+, -, *, /, sqrt and floor, which IEEE 754 rounds the same everywhere (hypot, from the C
library, only for points outside the workspace).
Compiled once per machine into numba's cache (`common._numba_cache` picks the folder);
`common.planner.warmup.warm()` fills it.
"""
from __future__ import annotations

import math

import numpy as np

from common.compiled import njit, prange

# h1 is also refined around local minima of the parametric speed below this fraction of its
# mean: a near-cusp whose curvature spike is narrower than a sample gap (problem._REFINE_SLOW)
REFINE_SLOW = 0.25
_HALF_PI_SQUARED = 0.5 * math.pi * math.pi


def compact_basis(stacked: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The nonzero band of B, B', B'' (3, S, Np): (first column per sample (S,), band (S, W, 3)).

    Every nonzero of row s lies in columns first[s] .. first[s] + W - 1 (a degree-k basis has at
    most k + 1); band[s, q] holds the three values of column first[s] + q, side by side."""
    nonzero = np.any(stacked != 0.0, axis=0)                       # (S, Np)
    n = stacked.shape[2]
    cols = np.arange(n)
    some = nonzero.any(axis=1)
    first = np.where(some, np.where(nonzero, cols, n).min(axis=1), 0)
    last = np.where(some, np.where(nonzero, cols, -1).max(axis=1), 0)
    width = int(max(1, (last - first).max() + 1))
    first = np.minimum(first, n - width).astype(np.int64)
    columns = first[:, None] + np.arange(width)                   # (S, W)
    band = np.take_along_axis(stacked, columns[None], axis=2)     # (3, S, W)
    return first, np.ascontiguousarray(band.transpose(1, 2, 0))


@njit(cache=True, inline="always")
def _rational(first, band, hom, s):
    """Position, first and second derivative of one rational curve at basis row s.

    hom (Np, 3): x w, y w, w. Returns x, y, x', y', x'', y''."""
    n0x = n0y = w0 = n1x = n1y = w1 = n2x = n2y = w2 = 0.0
    f = first[s]
    for q in range(band.shape[1]):
        b0, b1, b2 = band[s, q, 0], band[s, q, 1], band[s, q, 2]
        hx, hy, hw = hom[f + q, 0], hom[f + q, 1], hom[f + q, 2]
        n0x += b0 * hx
        n0y += b0 * hy
        w0 += b0 * hw
        n1x += b1 * hx
        n1y += b1 * hy
        w1 += b1 * hw
        n2x += b2 * hx
        n2y += b2 * hy
        w2 += b2 * hw
    inv = 1.0 / w0
    cx, cy = n0x * inv, n0y * inv
    d1x, d1y = (n1x - w1 * cx) * inv, (n1y - w1 * cy) * inv
    return (cx, cy, d1x, d1y,
            (n2x - 2.0 * w1 * d1x - w2 * cx) * inv, (n2y - 2.0 * w1 * d1y - w2 * cy) * inv)


@njit(cache=True, inline="always")
def _kappa(d1x, d1y, d2x, d2y, stationary):
    spd = math.sqrt(d1x * d1x + d1y * d1y)
    if spd > stationary:
        return abs(d1x * d2y - d1y * d2x) / (spd * spd * spd)
    return 0.0


@njit(cache=True, inline="always")
def _wall_distance(x, y, ws):
    inside = min(min(x - ws[0], ws[2] - x), min(y - ws[1], ws[3] - y))
    if inside >= 0.0:
        return inside
    dx = max(max(ws[0] - x, x - ws[2]), 0.0)
    dy = max(max(ws[1] - y, y - ws[3]), 0.0)
    return -math.hypot(dx, dy)


@njit(cache=True)
def _clearance(qx, qy, ws, a, b, ab, inv_ab2, abx_per_dy, offsets, boxes, bound):
    """Signed distance to the nearest wall or polygon (negative inside one), as
    ObstacleField.clearance. A polygon whose bounding box (xmin, ymin, xmax, ymax) is farther
    than the nearest so far, or strictly farther than `bound` (at least the clearance; inf
    where nothing is known), cannot be the nearest and is skipped; the minimum is unchanged.
    (Not inlined: it runs only where the grid cannot prove a point clear.)"""
    best = _wall_distance(qx, qy, ws)
    for k in range(offsets.shape[0] - 1):
        bx = max(max(boxes[k, 0] - qx, qx - boxes[k, 2]), 0.0)
        by = max(max(boxes[k, 1] - qy, qy - boxes[k, 3]), 0.0)
        box2 = bx * bx + by * by   # outside the box, the polygon is at least this far
        if box2 > 0.0 and (best <= 0.0 or box2 >= best * best
                           or bound <= 0.0 or box2 > bound * bound):
            continue
        d2min = np.inf
        crossings = 0
        for e in range(offsets[k], offsets[k + 1]):
            ax, ay = a[e, 0], a[e, 1]
            abx, aby = ab[e, 0], ab[e, 1]
            rx, ry = qx - ax, qy - ay
            t = (rx * abx + ry * aby) * inv_ab2[e]
            t = min(max(t, 0.0), 1.0)
            dx, dy = rx - t * abx, ry - t * aby
            d2 = dx * dx + dy * dy
            if d2 < d2min:
                d2min = d2
            if (ay > qy) != (b[e, 1] > qy):
                if qx < ax + (qy - ay) * abx_per_dy[e]:
                    crossings += 1
            # (a horizontal edge never straddles, so its infinite abx_per_dy is never used)
        d = math.sqrt(d2min)
        if crossings % 2 == 1:
            d = -d
        if d < best:
            best = d
    return best


@njit(cache=True, nogil=True)
def clearance_grid(xs, ys, ws, a, b, ab, inv_ab2, abx_per_dy, offsets, boxes):
    """The exact clearance (`_clearance`) at every point of the grid xs x ys: (nx, ny), the
    values ObstacleField's own grid has."""
    out = np.empty((xs.shape[0], ys.shape[0]))
    for i in range(xs.shape[0]):
        for j in range(ys.shape[0]):
            out[i, j] = _clearance(xs[i], ys[j], ws, a, b, ab, inv_ab2, abx_per_dy, offsets, boxes,
                                   np.inf)
    return out


@njit(cache=True, inline="always")
def _grid_clearance(x, y, origin, grid, step):
    """(whether (x, y) is on the clearance grid, its bilinear interpolant there); the grid's
    point [i, j] is origin + (i, j) step. Clearance is 1-Lipschitz, so the interpolant is
    within grid_error of it, as in ObstacleField.shortfall."""
    nx, ny = grid.shape
    fx = (x - origin[0]) / step
    fy = (y - origin[1]) / step
    if not (fx >= 0 and fy >= 0 and fx <= nx - 1 and fy <= ny - 1):
        return False, np.inf
    ix = min(max(int(math.floor(fx)), 0), nx - 2)
    iy = min(max(int(math.floor(fy)), 0), ny - 2)
    ax = min(max(fx - ix, 0.0), 1.0)
    ay = min(max(fy - iy, 0.0), 1.0)
    return True, ((1 - ax) * ((1 - ay) * grid[ix, iy] + ay * grid[ix, iy + 1])
                  + ax * ((1 - ay) * grid[ix + 1, iy] + ay * grid[ix + 1, iy + 1]))


@njit(cache=True)
def _cell_clearance(qx, qy, cells, cell_origin, size, cap):
    """The distance from (qx, qy) to the nearest blocked cell of an occupancy grid (`cells`
    (H, W), nonzero where blocked, row 0 at the bottom, cell [j, i] the square
    cell_origin + [i, i + 1] x [j, j + 1] size) if it is below `cap`, else `cap`; -1.0 inside a
    blocked cell. Only the cells within `cap` are looked at. (Not inlined: it runs only where
    the grid cannot prove a point clear.)"""
    h, w = cells.shape
    fx = (qx - cell_origin[0]) / size
    fy = (qy - cell_origin[1]) / size
    ci = int(math.floor(fx))
    cj = int(math.floor(fy))
    if 0 <= ci < w and 0 <= cj < h and cells[cj, ci]:
        return -1.0
    reach = cap / size
    i0 = max(int(math.floor(fx - reach)), 0)
    i1 = min(int(math.floor(fx + reach)), w - 1)
    j0 = max(int(math.floor(fy - reach)), 0)
    j1 = min(int(math.floor(fy + reach)), h - 1)
    best2 = cap * cap
    for j in range(j0, j1 + 1):
        y0 = cell_origin[1] + j * size
        dy = max(max(y0 - qy, qy - (y0 + size)), 0.0)
        dy2 = dy * dy
        if dy2 >= best2:
            continue
        for i in range(i0, i1 + 1):
            if cells[j, i]:
                x0 = cell_origin[0] + i * size
                dx = max(max(x0 - qx, qx - (x0 + size)), 0.0)
                d2 = dx * dx + dy2
                if d2 < best2:
                    best2 = d2
    return math.sqrt(best2)


@njit(cache=True)
def own_terms(points, weights, first, band, params, fine_first, fine_band, refine, refine_from,
              stationary_fraction, kappa_max, base_needed,
              ws, grid, origin, step, grid_error, a, b, ab, inv_ab2, abx_per_dy, offsets, boxes,
              cells, cell_origin, cell_size):
    """Samples, arc length, h0 and h1 of P curves.

    points (P, Np, 2), weights (P, Np); (first, band) the basis at the samples `params`
    (compact_basis), (fine_first, fine_band) the same `refine` times finer; kappa_max (P,);
    base_needed = rho + separation margin; the rest the obstacle field
    (ScenarioGeometry.compiled_field). Returns x, y, arc (each (P, S)), h0 (P,), h1 (P,).
    """
    pop, n_control = weights.shape
    n = band.shape[0]
    out = _own_outputs(pop, n)
    # one argument for the field: a call of more than 30 arguments compiles to *args, which
    # numba cannot inline
    field = (ws, grid, origin, step, grid_error, a, b, ab, inv_ab2, abx_per_dy, offsets, boxes,
             cells, cell_origin, cell_size)
    hom = np.empty((n_control, 3))
    speed, cross, kappa, tx, ty = (np.empty(n), np.empty(n), np.empty(n), np.empty(n),
                                   np.empty(n))
    for p in range(pop):
        _own_one_inlined(p, points, weights, first, band, params, fine_first, fine_band,
                         refine, refine_from, stationary_fraction, kappa_max, base_needed, field,
                         out, (hom, speed, cross, kappa, tx, ty))
    return out


@njit(cache=True, parallel=True)
def own_terms_threaded(points, weights, first, band, params, fine_first, fine_band, refine,
                       refine_from, stationary_fraction, kappa_max, base_needed,
                       ws, grid, origin, step, grid_error, a, b, ab, inv_ab2, abx_per_dy,
                       offsets, boxes, cells, cell_origin, cell_size, chunks):
    """`own_terms` with the candidates shared among numba's threads (common.planner.threads)
    in `chunks` shares: each candidate is computed by one thread with its own scratch, by the
    same body (`_own_one`), so the result is bit for bit `own_terms`' whatever the thread
    count (tests/test_threads.py)."""
    pop, n_control = weights.shape
    n = band.shape[0]
    out = _own_outputs(pop, n)
    # one argument for the field: a call of more than 30 arguments compiles to *args, which
    # numba cannot inline
    field = (ws, grid, origin, step, grid_error, a, b, ab, inv_ab2, abx_per_dy, offsets, boxes,
             cells, cell_origin, cell_size)
    # `chunks` shares: share c takes candidates c, c + chunks, ... with scratch of its own
    # (numba hoists a loop-invariant allocation out of a prange loop, so scratch allocated
    # inside it would be shared by the threads)
    hom = np.empty((chunks, n_control, 3))
    work = np.empty((chunks, 5, n))
    for c in prange(chunks):
        for p in range(c, pop, chunks):
            _own_one(p, points, weights, first, band, params, fine_first, fine_band, refine,
                     refine_from, stationary_fraction, kappa_max, base_needed, field, out,
                     (hom[c], work[c, 0], work[c, 1], work[c, 2], work[c, 3], work[c, 4]))
    return out


@njit(cache=True, inline="always")
def _own_outputs(pop, n):
    """own_terms' results, to be filled: xs, ys, arc (P, S), h0, h1 (P,)."""
    return (np.empty((pop, n)), np.empty((pop, n)), np.empty((pop, n)), np.zeros(pop),
            np.zeros(pop))


@njit(cache=True)
def _own_one(p, points, weights, first, band, params, fine_first, fine_band, refine,
             refine_from, stationary_fraction, kappa_max, base_needed, field, out, scratch):
    """Candidate p of own_terms into row p of `out` = (xs, ys, arc, h0, h1); `field` the
    obstacle field's arguments, `scratch` = (hom, speed, cross, kappa, tx, ty) its work
    arrays. The threaded driver calls it compiled on its own: inlined into a prange loop,
    numba 0.68.1 miscompiled it (h1 came out 0). The serial driver inlines its twin
    `_own_one_inlined` (about 3 % faster); both do the same arithmetic in the same order."""
    (ws, grid, origin, step, grid_error, a, b, ab, inv_ab2, abx_per_dy, offsets, boxes, cells,
     cell_origin, cell_size) = field
    xs, ys, arc, h0, h1 = out
    hom, speed, cross, kappa, tx, ty = scratch
    n_control = weights.shape[1]
    n = band.shape[0]
    for i in range(n_control):
        w = weights[p, i]
        hom[i, 0] = points[p, i, 0] * w
        hom[i, 1] = points[p, i, 1] * w
        hom[i, 2] = w
    total = _sample(first, band, hom, params, xs[p], ys[p], arc[p], speed, cross, tx, ty)
    h0[p] = _clearance_term(xs[p], ys[p], arc[p], base_needed, ws, grid, origin, step,
                            grid_error, a, b, ab, inv_ab2, abx_per_dy, offsets, boxes,
                            cells, cell_origin, cell_size)
    stationary = stationary_fraction * max(total / n, 1e-300)
    h1[p] = (_curvature_term(fine_first, fine_band, hom, refine, refine_from, speed, cross,
                             kappa, total, stationary, kappa_max[p])
             + _turning_term(speed, tx, ty, arc[p], stationary, kappa_max[p]))


_own_one_inlined = njit(cache=True, inline="always")(_own_one.py_func)


@njit(cache=True, inline="always")
def _sample(first, band, hom, params, x, y, arc, speed, cross, tx, ty):
    """One curve (homogeneous control points `hom`) at the samples: positions into x, y, the
    arc length (trapezoid rule) into arc, |C'| into speed, C' x C'' into cross, C' into tx, ty;
    returns the summed speed."""
    n = band.shape[0]
    total = 0.0
    for s in range(n):
        cx, cy, d1x, d1y, d2x, d2y = _rational(first, band, hom, s)
        x[s], y[s] = cx, cy
        speed[s] = math.sqrt(d1x * d1x + d1y * d1y)
        cross[s] = d1x * d2y - d1y * d2x
        tx[s], ty[s] = d1x, d1y
        total += speed[s]
    arc[0] = 0.0
    for s in range(1, n):
        arc[s] = arc[s - 1] + 0.5 * (speed[s] + speed[s - 1]) * (params[s] - params[s - 1])
    return total


@njit(cache=True, inline="always")
def _clearance_term(x, y, arc, base_needed, ws, grid, origin, step, grid_error, a, b, ab, inv_ab2,
                    abx_per_dy, offsets, boxes, cells, cell_origin, cell_size):
    """h0 of one curve: clearance rho + margin + half the larger gap to the neighbour samples,
    to walls, polygons and an occupancy grid's blocked cells."""
    n = x.shape[0]
    has_cells = cells.shape[0] > 0
    obstacles = offsets.shape[0] > 1 or has_cells
    acc = 0.0
    for s in range(n):
        left = arc[s] - arc[s - 1] if s > 0 else 0.0
        right = arc[s + 1] - arc[s] if s < n - 1 else 0.0
        needed = base_needed + 0.5 * max(left, right)
        if obstacles:
            on_grid, approx = _grid_clearance(x[s], y[s], origin, grid, step)
            if not on_grid or approx - grid_error < needed:   # the grid proves nothing
                # the interpolant bounds the exact clearance: polygons beyond it are skipped
                bound = approx + grid_error + 1e-9 if on_grid else np.inf
                clearance = _clearance(x[s], y[s], ws, a, b, ab, inv_ab2, abx_per_dy, offsets,
                                       boxes, bound)
                if has_cells:
                    cap = min(clearance, needed)
                    if cap > 0.0:
                        c = _cell_clearance(x[s], y[s], cells, cell_origin, cell_size, cap)
                        if c < 0.0:   # in a blocked cell: the lattice's depth, at most 0
                            clearance = min(clearance, min(approx, 0.0) if on_grid else 0.0)
                        elif c < clearance:
                            clearance = c
                acc += max(0.0, needed - clearance)
        else:
            acc += max(0.0, needed - _wall_distance(x[s], y[s], ws))
    return acc


@njit(cache=True, inline="always")
def _curvature_term(fine_first, fine_band, hom, refine, refine_from, speed, cross, kappa, total,
                    stationary, km):
    """h1 at the samples of one curve, then re-sampled finer around the near-critical peaks
    and around near-cusps (as benchmarks/numpy_evaluator.py does in numpy)."""
    n = speed.shape[0]
    acc = 0.0
    for s in range(n):
        spd = speed[s]
        kappa[s] = abs(cross[s]) / (spd * spd * spd) if spd > stationary else 0.0
        acc += max(0.0, kappa[s] - km)
    slow = REFINE_SLOW * total / n
    for s in range(1, n - 1):
        if ((kappa[s] >= kappa[s - 1] and kappa[s] >= kappa[s + 1]
                and kappa[s] > refine_from * km)
                or (speed[s] <= speed[s - 1] and speed[s] <= speed[s + 1]
                    and speed[s] < slow)):
            worst = 0.0
            for r in range(s * refine - refine + 1, s * refine + refine):
                _, _, d1x, d1y, d2x, d2y = _rational(fine_first, fine_band, hom, r)
                excess = _kappa(d1x, d1y, d2x, d2y, stationary) - km
                if excess > worst:
                    worst = excess
            acc += worst
    return acc


@njit(cache=True, inline="always")
def _turning_term(speed, tx, ty, arc, stationary, km):
    """Tangent turning between neighbouring samples beyond 1.05 kappa_max x their arc: what
    the sampled curvature cannot see (a cusp between samples). A sample where the curve
    stands still (a cusp right on it, where the tangent is undefined) is stepped over: the
    turning is taken between the moving samples on either side of it."""
    n = speed.shape[0]
    turning = 0.0
    prev = 0 if speed[0] > stationary else -1
    for s in range(1, n):
        if speed[s] <= stationary:
            continue
        if prev >= 0:
            ux0, uy0 = tx[prev] / speed[prev], ty[prev] / speed[prev]
            ux1, uy1 = tx[s] / speed[s], ty[s] / speed[s]
            c = min(max(ux1 * ux0 + uy1 * uy0, -1.0), 1.0)
            allowed = 1.05 * km * (arc[s] - arc[prev]) + 1e-9
            # acos(c)^2 <= (pi^2 / 2)(1 - c) (asin t <= pi t / 2 on [0, 1]): where that bound
            # is within `allowed`, the term is 0 without the acos, a fifth of a sample's time
            if _HALF_PI_SQUARED * (1.0 - c) * (1.0 + 1e-12) > allowed * allowed:
                turning += max(0.0, math.acos(c) - allowed)
        prev = s
    return turning


@njit(cache=True, nogil=True)
def decode(x, reference_points, first_free, n_free, departs):
    """PathEncoding.decode and .departures of a population in one pass: control points
    (P, Np, 2), the reference's with the free points displaced; weights (P, Np), 1 but the free
    points'; speeds (P,); departures (P,), 0 without the variable."""
    pop, dim = x.shape
    n_control = reference_points.shape[0]
    points = np.empty((pop, n_control, 2))
    weights = np.empty((pop, n_control))
    speed = np.empty(pop)
    departure = np.zeros(pop)
    for p in range(pop):
        for k in range(n_control):
            points[p, k, 0] = reference_points[k, 0]
            points[p, k, 1] = reference_points[k, 1]
            weights[p, k] = 1.0
        for f in range(n_free):
            k = first_free + f
            points[p, k, 0] = reference_points[k, 0] + x[p, 2 * f]
            points[p, k, 1] = reference_points[k, 1] + x[p, 2 * f + 1]
            weights[p, k] = x[p, 2 * n_free + f]
        speed[p] = x[p, 3 * n_free]
        if departs:
            departure[p] = x[p, dim - 1]
    return points, weights, speed, departure


@njit(cache=True, nogil=True)
def timing_and_cost(arc, speed, departure, alpha1, alpha2, v_pref):
    """Length, travel time, arrival and cost (eq. 7 with the arrival for the travel time:
    waiting costs what it delays) of a population from its arc-length tables."""
    pop = speed.shape[0]
    last = arc.shape[1] - 1
    length, travel, arrival, cost = np.empty(pop), np.empty(pop), np.empty(pop), np.empty(pop)
    for p in range(pop):
        length[p] = arc[p, last]
        travel[p] = length[p] / speed[p]
        arrival[p] = departure[p] + travel[p]
        d = speed[p] - v_pref
        cost[p] = alpha1 * arrival[p] + alpha2 * (d * d)
    return length, travel, arrival, cost

