"""The route grid's free cells as an implicit weighted graph, and its shortest paths.

A cell is free when its clearance exceeds rho by at least a margin; free cells are joined to
their 8 neighbours. An edge costs its length times (1 + hug / (clearance beyond the margin +
1 cm)), so routes keep to the middle of passages, times the mean of its cells' penalties (the
cells near earlier routes cost more). Nothing is stored per edge: the compiled Dijkstra
(`_dijkstra`, a binary heap) computes each weight when it relaxes the edge, in the same
arithmetic as the sparse graph this replaced, so a route costs O(cells log cells) with no
graph to build, which matters on maps of millions of cells.
"""
from __future__ import annotations

import math

import numpy as np

from common.compiled import njit

HUG_COST = 0.02
# the 8 neighbours, in the order the relaxations run
_STEPS = np.array([[0, 1], [1, 0], [1, 1], [1, -1], [0, -1], [-1, 0], [-1, -1], [-1, 1]],
                  dtype=np.int64)


class GridGraph:
    """The free cells of a route grid (gx, gy: (ny, nx), row j at y = gy[j, 0]) with clearance
    `excess` (cells,) beyond rho: free at `margin` or more, edges dearer by `penalty`."""

    def __init__(self, gx, gy, excess: np.ndarray, margin: float, penalty: np.ndarray,
                 hug_cost: float = HUG_COST):
        self.h = float(gx[0, 1] - gx[0, 0])
        self.shape = gx.shape
        self.grid = np.stack([gx, gy], axis=-1).reshape(-1, 2)
        self.free = excess >= margin
        self.excess = np.ascontiguousarray(excess, dtype=float)
        self.margin = float(margin)
        self.penalty = np.ascontiguousarray(penalty, dtype=float)
        self.hug_cost = float(hug_cost)
        self.cells = np.flatnonzero(self.free)

    def nearest(self, point) -> int:
        return int(self.cells[np.argmin(np.hypot(*(self.grid[self.cells] - point).T))])

    def search(self, source: int, near=None, reach: float = 0.0
               ) -> tuple[np.ndarray, np.ndarray]:
        """(distance to every cell from `source`, inf where unreachable; predecessors, -9999
        where none), as scipy.sparse.csgraph.dijkstra returns them. With `near` (a point), the
        search may stop once every free cell within `reach` of it (a box) is settled: only
        those cells' distances, and the paths to them, are then final."""
        ny, nx = self.shape
        box = np.array([0, -1, 0, -1], dtype=np.int64)          # an empty box: search all
        if near is not None:
            x0, y0 = self.grid[0]
            box = np.array([np.floor((near[0] - reach - x0) / self.h),
                            np.ceil((near[0] + reach - x0) / self.h),
                            np.floor((near[1] - reach - y0) / self.h),
                            np.ceil((near[1] + reach - y0) / self.h)], dtype=np.int64)
            box = np.clip(box, 0, [nx - 1, nx - 1, ny - 1, ny - 1])
        return _dijkstra(self.free, self.excess, self.penalty, self.margin, self.hug_cost,
                         self.h, nx, ny, int(source), _STEPS, box, near is not None)

    def cells_to(self, pred: np.ndarray, source: int, target: int) -> np.ndarray:
        path = [target]
        while path[-1] != source:
            path.append(pred[path[-1]])
        return np.array(path[::-1])

    def value_at(self, field: np.ndarray, points: np.ndarray) -> np.ndarray:
        """`field` (one value per cell) at the cells nearest to `points` (inf outside)."""
        ny, nx = self.shape
        x0, y0 = self.grid[0]
        ix = np.rint((points[:, 0] - x0) / self.h).astype(int)
        iy = np.rint((points[:, 1] - y0) / self.h).astype(int)
        inside = (ix >= 0) & (ix < nx) & (iy >= 0) & (iy < ny)
        out = np.full(len(points), np.inf)
        out[inside] = field[iy[inside] * nx + ix[inside]]
        return out


@njit(cache=True, inline="always")
def _push(keys, nodes, size, key, node):
    i = size
    keys[i], nodes[i] = key, node
    while i > 0:
        parent = (i - 1) >> 1
        if keys[parent] < keys[i] or (keys[parent] == keys[i] and nodes[parent] <= nodes[i]):
            break
        keys[parent], keys[i] = keys[i], keys[parent]
        nodes[parent], nodes[i] = nodes[i], nodes[parent]
        i = parent
    return size + 1


@njit(cache=True, inline="always")
def _pop(keys, nodes, size):
    key, node = keys[0], nodes[0]
    size -= 1
    keys[0], nodes[0] = keys[size], nodes[size]
    i = 0
    while True:
        left = 2 * i + 1
        if left >= size:
            break
        best = left
        right = left + 1
        if right < size and (keys[right] < keys[left]
                             or (keys[right] == keys[left] and nodes[right] < nodes[left])):
            best = right
        if keys[i] < keys[best] or (keys[i] == keys[best] and nodes[i] <= nodes[best]):
            break
        keys[i], keys[best] = keys[best], keys[i]
        nodes[i], nodes[best] = nodes[best], nodes[i]
        i = best
    return key, node, size


@njit(cache=True, nogil=True)
def _dijkstra(free, excess, penalty, margin, hug, h, nx, ny, source, steps, box, stop_early):
    """Dijkstra from `source`; with `stop_early`, until every free cell of `box` (columns
    box[0]..box[1], rows box[2]..box[3]) is settled."""
    n = nx * ny
    dist = np.full(n, np.inf)
    pred = np.full(n, -9999, dtype=np.int64)
    done = np.zeros(n, dtype=np.bool_)
    keys = np.empty(n + 16)
    nodes = np.empty(n + 16, dtype=np.int64)
    size = 0
    if not free[source]:
        return dist, pred
    waiting = 0
    if stop_early:
        for y in range(box[2], box[3] + 1):
            for x in range(box[0], box[1] + 1):
                if free[y * nx + x]:
                    waiting += 1
    dist[source] = 0.0
    size = _push(keys, nodes, size, 0.0, source)
    diagonal = math.hypot(1.0, 1.0)
    while size > 0:
        key, u, size = _pop(keys, nodes, size)
        if done[u]:
            continue
        done[u] = True
        ux, uy = u % nx, u // nx
        if stop_early and box[0] <= ux <= box[1] and box[2] <= uy <= box[3]:
            waiting -= 1
            if waiting == 0:
                break
        for k in range(steps.shape[0]):
            dy, dx = steps[k, 0], steps[k, 1]
            vx, vy = ux + dx, uy + dy
            if vx < 0 or vx >= nx or vy < 0 or vy >= ny:
                continue
            v = vy * nx + vx
            if not free[v] or done[v]:
                continue
            near = min(excess[u], excess[v]) - margin
            length = diagonal if dx != 0 and dy != 0 else 1.0
            w = h * length * (1.0 + hug / (near + 0.01)) * 0.5 * (penalty[u] + penalty[v])
            candidate = key + w
            if candidate < dist[v]:
                dist[v] = candidate
                pred[v] = u
                if size == keys.shape[0]:   # grow the heap (rare: lazy deletion keeps it short)
                    grown_k = np.empty(2 * size)
                    grown_n = np.empty(2 * size, dtype=np.int64)
                    grown_k[:size] = keys
                    grown_n[:size] = nodes
                    keys, nodes = grown_k, grown_n
                size = _push(keys, nodes, size, candidate, v)
    return dist, pred
