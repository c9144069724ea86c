"""A lower bound on the length of any path through the free space (clearance >= rho) between
two points, from the route grid's exact clearance and an 8-connected Dijkstra.

A grid shortest path is not by itself a lower bound (its steps are longer than a straight
line, and a coarse grid may block a narrow gap); this one is built so that it is. On a grid of
step h with the exact clearance d at its nodes (ScenarioGeometry.route_grid):

1. A square cell of the grid is *free* when its centre has d >= rho - h / sqrt(2). Every
   point with d >= rho lies in a free cell (d is 1-Lipschitz), so the union U of the free
   cells holds every path a plan may drive, and the shortest path in U is no longer than it.
2. U is a polygonal domain whose vertices are grid nodes, so a shortest path in U is a
   polyline bending only at grid nodes (e.g. Mitchell, Geometric shortest paths and network
   optimization, 2000).
3. Along each straight piece, the nodes nearest to it on every grid column it crosses (rows,
   where it is steeper than 45 degrees) are corners of free cells it passes through, and
   they form an 8-connected, monotone grid path of octile length
   <= sqrt(4 - 2 sqrt(2)) = OCTILE times the piece's length, plus h / 2 at each end of the
   whole path (where it starts within 2 h of the first node). A node that is a corner of a
   free cell has d >= rho - sqrt(2) h.
4. So on the graph of the nodes with d >= rho - sqrt(2) h (8 neighbours, edges h and
   sqrt(2) h), the shortest distance D from the nodes within 3 h of the start to those within
   3 h of the goal is at most OCTILE (L + h) for any free path of length L:
   L >= D / OCTILE - h.  (Within 3 h: a start and a goal too close for step 3 share a corner.)
"""
from __future__ import annotations

import math

import numpy as np

from common.compiled import njit
from common.planner.seeding.grid_graph import _STEPS, _pop, _push

OCTILE = math.sqrt(4.0 - 2.0 * math.sqrt(2.0))   # the worst octile / Euclidean length ratio
_ENDS = 3.0          # h: sources and targets are the free nodes this near the start and goal
_EXACT = 2e-9        # m: the dense check's distance tolerance and the clearance's rounding


def free_path_bound(xs: np.ndarray, ys: np.ndarray, clearance: np.ndarray, rho: float,
                    start, goal) -> float | None:
    """A lower bound (m) on the length of every path from `start` to `goal` (points) that keeps
    clearance >= rho, on the grid x `xs` (nx,), y `ys` (ny,) with the exact clearance
    `clearance` (ny, nx) at its nodes; None where the grid cannot bound it (it does not cover
    the free space, or finds no path between the two: a scenario no plan solves)."""
    xs, ys = np.asarray(xs, float), np.asarray(ys, float)
    if len(xs) < 2 or len(ys) < 2:
        return None
    steps = np.concatenate([np.diff(xs), np.diff(ys)])
    h, h_min = float(steps.max()), float(steps.min())
    if h_min <= 0.0 or h > h_min * (1.0 + 1e-6):
        return None                                  # not a square grid
    free = (np.asarray(clearance, float) >= rho - math.sqrt(2.0) * h * (1.0 + 1e-9) - _EXACT)
    # every path of clearance >= rho from start to goal must stay within the grid's cells
    if not _inside(xs, ys, start) or not _inside(xs, ys, goal) or _rim_free(free):
        return None
    gx, gy = np.meshgrid(xs, ys)
    near_start = np.hypot(gx - start[0], gy - start[1]) <= _ENDS * h
    near_goal = np.hypot(gx - goal[0], gy - goal[1]) <= _ENDS * h
    sources = np.flatnonzero((near_start & free).ravel())
    targets = (near_goal & free).ravel()
    if not len(sources) or not targets.any():
        return None
    d = _nearest_target(free.ravel(), len(xs), len(ys), h_min, sources, targets, _STEPS)
    if not math.isfinite(d):
        return None
    return max(0.0, d / OCTILE - h)


def _inside(xs, ys, point) -> bool:
    return bool(xs[0] <= point[0] <= xs[-1] and ys[0] <= point[1] <= ys[-1])


def _rim_free(free: np.ndarray) -> bool:
    """Whether a node of the grid's outer rows or columns is free. If none is, a path of
    clearance >= rho cannot leave the grid: where it crossed the rim it would be within h / 2
    of a rim node, whose clearance would then be >= rho - h / 2 (a free node)."""
    return bool(free[0].any() or free[-1].any() or free[:, 0].any() or free[:, -1].any())


@njit(cache=True, nogil=True)
def _nearest_target(free, nx, ny, h, sources, targets, steps):
    """The shortest 8-connected distance (edges h and sqrt(2) h between free nodes) from any
    node of `sources` to the nearest node where `targets` holds; inf if none is reachable."""
    n = nx * ny
    dist = np.full(n, np.inf)
    done = np.zeros(n, dtype=np.bool_)
    keys = np.empty(n + 16)
    nodes = np.empty(n + 16, dtype=np.int64)
    size = 0
    for s in sources:
        dist[s] = 0.0
        size = _push(keys, nodes, size, 0.0, s)
    diagonal = math.hypot(1.0, 1.0) * h
    while size > 0:
        key, u, size = _pop(keys, nodes, size)
        if done[u]:
            continue
        if targets[u]:
            return key
        done[u] = True
        ux, uy = u % nx, u // nx
        for k in range(steps.shape[0]):
            dy, dx = steps[k, 0], steps[k, 1]
            vx, vy = ux + dx, uy + dy
            if vx < 0 or vx >= nx or vy < 0 or vy >= ny:
                continue
            v = vy * nx + vx
            if not free[v] or done[v]:
                continue
            candidate = key + (diagonal if dx != 0 and dy != 0 else h)
            if candidate < dist[v]:
                dist[v] = candidate
                if size == keys.shape[0]:
                    grown_k = np.empty(2 * size)
                    grown_n = np.empty(2 * size, dtype=np.int64)
                    grown_k[:size] = keys
                    grown_n[:size] = nodes
                    keys, nodes = grown_k, grown_n
                size = _push(keys, nodes, size, candidate, v)
    return np.inf
