"""From a grid route to free control points that follow it (the route seeds' second half).

`ScenarioGeometry._grid_route` finds a route through the free space inflated by the safety
radius; this module turns it into a curve the planner can start from:

* `route_turns` counts how often the route changes direction once shortened by line of sight
  (a measure of how many free points a curve needs to follow it);
* `least_squares_free_points` puts the free points where the curve follows the route best (with
  unit weights the curve is linear in the free points, so this is one linear solve);
* `free_points_for` is the number of free points a scenario's routes need.
"""
from __future__ import annotations

import numpy as np

# Free points per turn of a route: a cubic B-spline follows a corner with about two.
_PER_TURN = 2
_MIN_FREE, _MAX_FREE = 4, 16
_TURN = np.radians(25.0)     # a change of direction at least this large counts as a turn


def arc_points(route: np.ndarray, fractions: np.ndarray, turn_weight: float = 0.0) -> np.ndarray:
    """Points at the given fractions (0..1) of a polyline's length, where each radian of turning
    at a vertex counts as `turn_weight` metres (so that turns get a larger share)."""
    seg = np.hypot(*np.diff(route, axis=0).T)
    if turn_weight > 0.0 and len(seg) > 1:
        d = np.diff(route, axis=0)
        ang = np.arctan2(d[:, 1], d[:, 0])
        turn = np.abs((np.diff(ang) + np.pi) % (2 * np.pi) - np.pi)
        turn[(seg[1:] < 1e-12) | (seg[:-1] < 1e-12)] = 0.0
        seg = seg + turn_weight * 0.5 * (np.append(turn, 0.0) + np.insert(turn, 0, 0.0))
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    t = np.clip(fractions, 0.0, 1.0) * arc[-1]
    return np.stack([np.interp(t, arc, route[:, 0]), np.interp(t, arc, route[:, 1])], -1)


def shortened(route: np.ndarray, clear_ok) -> np.ndarray:
    """The route's vertices kept by a greedy line-of-sight pass: from each kept vertex, the
    farthest later one whose segment `clear_ok(points (M, 2)) -> bool (M,)` accepts."""
    keep, i, n = [0], 0, len(route)
    while i < n - 1:
        j = n - 1
        while j > i + 1:
            a, b = route[i], route[j]
            m = max(2, int(np.ceil(np.hypot(*(b - a)) / 0.01)))
            pts = a + np.linspace(0.0, 1.0, m)[:, None] * (b - a)
            if clear_ok(pts).all():
                break
            j = max(i + 1, i + (j - i) // 2) if j - i > 8 else j - 1
        keep.append(j)
        i = j
    return route[keep]


def route_turns(polyline: np.ndarray) -> int:
    """How many vertices of a polyline turn by at least _TURN."""
    d = np.diff(polyline, axis=0)
    d = d[np.hypot(*d.T) > 1e-9]
    if len(d) < 2:
        return 0
    ang = np.arctan2(d[:, 1], d[:, 0])
    turn = np.abs((np.diff(ang) + np.pi) % (2 * np.pi) - np.pi)
    return int(np.count_nonzero(turn >= _TURN))


def free_points_for(turns: int) -> int:
    """Free points a curve needs to follow a route with `turns` turns (4, the paper's, for
    routes of up to one turn)."""
    return int(np.clip(2 + _PER_TURN * turns, _MIN_FREE, _MAX_FREE))


def least_squares_free_points(encoding, basis, route: np.ndarray, smooth: float = 1e-3,
                              rounds: int = 3) -> np.ndarray:
    """Free points (n, 2) whose curve (unit weights) is closest to `route` (a polyline from the
    inner start orientation point to the inner goal one), sample by sample at matching fractions
    of arc length; `smooth` weighs second differences of the free points (keeps the solve well
    posed when samples crowd). The fractions are re-matched to the fitted curve `rounds` times."""
    n, sl = encoding.n_free, encoding.free_slice
    fixed = encoding.fixed_points
    k = encoding.degree
    B0 = basis.B0
    F = B0[:, sl]                                   # (S, n)
    rest = fixed.copy()
    rest[sl] = 0.0
    c_fix = B0 @ rest                               # (S, 2)
    # a route that begins (ends) with a turning arc starts at the pose itself, not beyond the
    # orientation points
    head = fixed[: k + 1] if np.allclose(route[0], fixed[0]) else fixed[: k + 3]
    tail = fixed[-(k + 1):] if np.allclose(route[-1], fixed[-1]) else fixed[-(k + 3):]
    full = np.vstack([head, route, tail])
    s = len(B0)
    frac = np.linspace(0.0, 1.0, s)
    diff2 = np.diff(np.eye(n), 2, axis=0) if n > 2 else np.zeros((0, n))
    a = np.vstack([F, np.sqrt(smooth) * diff2 * s ** 0.5])
    p = None
    for _ in range(rounds):
        target = arc_points(full, frac)
        rhs = np.vstack([target - c_fix, np.zeros((len(diff2), 2))])
        p = np.linalg.lstsq(a, rhs, rcond=None)[0]
        c = c_fix + F @ p
        step = np.hypot(*np.diff(c, axis=0).T)
        arc = np.concatenate([[0.0], np.cumsum(step)])
        frac = arc / max(arc[-1], 1e-12)
    return p


class FreeGrid:
    """The route grid's free cells (clearance at least rho + margin) as a weighted graph: cost
    rising near obstacles so routes keep to the middle of passages, `avoid` cells dearer."""

    def __init__(self, gx, gy, excess: np.ndarray, margin: float, penalty: np.ndarray,
                 hug_cost: float = 0.02):
        from scipy.sparse import coo_matrix

        h = float(gx[0, 1] - gx[0, 0])
        self.h, self.shape = h, gx.shape
        self.grid = np.stack([gx, gy], axis=-1).reshape(-1, 2)
        self.free = excess >= margin
        ny, nx = gx.shape
        ids = np.arange(nx * ny).reshape(ny, nx)
        src, dst, wgt = [], [], []
        for dy, dx in ((0, 1), (1, 0), (1, 1), (1, -1)):
            s0 = ids[max(0, -dy): ny - max(0, dy), max(0, -dx): nx - max(0, dx)]
            s1 = ids[max(0, dy): ny + min(0, dy) or None, max(0, dx): nx + min(0, dx) or None]
            s0, s1 = s0.ravel(), s1.ravel()
            ok = self.free[s0] & self.free[s1]
            s0, s1 = s0[ok], s1[ok]
            near = np.minimum(excess[s0], excess[s1]) - margin
            w = (h * np.hypot(dx, dy) * (1.0 + hug_cost / (near + 0.01))
                 * 0.5 * (penalty[s0] + penalty[s1]))
            src += [s0, s1]
            dst += [s1, s0]
            wgt += [w, w]
        n = nx * ny
        self.graph = coo_matrix((np.concatenate(wgt), (np.concatenate(src), np.concatenate(dst))),
                                shape=(n, n)).tocsr()
        self.cells = np.flatnonzero(self.free)

    def nearest(self, point) -> int:
        return int(self.cells[np.argmin(np.hypot(*(self.grid[self.cells] - point).T))])

    def search(self, source: int) -> tuple[np.ndarray, np.ndarray]:
        from scipy.sparse.csgraph import dijkstra
        return dijkstra(self.graph, indices=source, return_predecessors=True)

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


# Turning arcs tried at a route's ends: turn angles (rad) and how far ahead progress is judged.
_ARC_ANGLES = np.radians(np.arange(0, 271, 22.5))
_PROGRESS = 0.6   # moving along the exit heading must lower the distance to go by this fraction


def end_arc(inner, heading: float, radius: float, dist: np.ndarray, grid: FreeGrid,
            clear_ok) -> np.ndarray:
    """Points of the turning arc (radius `radius`) from the inner orientation point `inner`
    with the pose's `heading` after which
    driving on along the arc's exit heading makes progress towards the route's other end
    (`dist`: the grid distance to it): no arc (just `inner`) where the heading already does,
    else the cheapest of the left and right arcs by turn angle (arc length + distance left).
    An arc must pass `clear_ok`; None if no candidate does (the caller then goes straight)."""
    from scipy.ndimage import minimum_filter

    step = max(2.0 * grid.h, 0.5 * radius)
    # near a pose the cells are often not free at the grid's margin: judge by the nearest ones
    dist = minimum_filter(dist.reshape(grid.shape), size=5, mode="nearest").ravel()
    best, best_cost = None, np.inf
    for phi in _ARC_ANGLES:
        for side in ((1.0,) if phi == 0 else (1.0, -1.0)):
            t = np.linspace(0.0, phi, max(2, int(np.ceil(phi / 0.1)) + 1))
            normal = np.array([-np.sin(heading), np.cos(heading)])
            centre = np.asarray(inner) + side * radius * normal
            ang = heading + side * t
            pts = centre - side * radius * np.stack([-np.sin(ang), np.cos(ang)], -1)
            exit_h = heading + side * phi
            ahead = pts[-1] + step * np.array([np.cos(exit_h), np.sin(exit_h)])
            d0, d1 = grid.value_at(dist, np.vstack([pts[-1:], ahead[None]]))
            if not (np.isfinite(d0) and np.isfinite(d1) and d0 - d1 >= _PROGRESS * step):
                continue
            if phi > 0 and not clear_ok(np.vstack([pts, ahead[None]])).all():
                continue
            cost = radius * phi + d0
            if phi == 0:
                return pts[:1]
            if cost < best_cost:
                best, best_cost = pts, cost
    return best
