"""Route seeds: a robot's route through the free space, and free points whose curve follows it.

`ScenarioGeometry.guide` (common.planner.problem) caches what `route_seeds` returns:

* `grid_route`: a shortest route on a grid of the free space inflated by the safety radius
  (`GridGraph`), beginning (ending) with a turning arc where the pose's heading points away from
  the route (`end_arc`);
* `least_squares_free_points`: the free points whose curve follows a route best (with unit
  weights the curve is linear in them), the first start of `route_fit.fit_route`, which then
  makes the curve clear obstacles and keep the curvature bound;
* `seed_speeds`: the fastest speed each seed's curvature allows.
"""
from __future__ import annotations

import numpy as np

from common.planner.constraints import clearance_needed
from common.planner.seeding.grid_graph import GridGraph
from common.planner.seeding.route_fit import GridField, fit_route


def arc_points(route: np.ndarray, fractions: np.ndarray) -> np.ndarray:
    """Points at the given fractions (0..1) of a polyline's length."""
    seg = np.hypot(*np.diff(route, axis=0).T)
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    t = np.clip(fractions, 0.0, 1.0) * arc[-1]
    return np.stack([np.interp(t, arc, route[:, 0]), np.interp(t, arc, route[:, 1])], -1)


def least_squares_free_points(encoding, basis, route: np.ndarray, smooth: float = 1e-3,
                              rounds: int = 3) -> np.ndarray:
    """Free points (n, 2) whose curve (unit weights) is closest to `route` (a polyline from the
    inner start orientation point to the inner goal one), sample by sample at matching fractions
    of arc length; `smooth` weighs second differences of the free points (keeps the solve well
    posed when samples crowd). The fractions are re-matched to the fitted curve `rounds` times."""
    n, sl = encoding.n_free, encoding.free_slice
    fixed = encoding.fixed_points
    B0 = basis.B0
    F = B0[:, sl]                                   # (S, n)
    rest = fixed.copy()
    rest[sl] = 0.0
    c_fix = B0 @ rest                               # (S, 2)
    # a route that begins (ends) with a turning arc starts at the pose itself, not beyond the
    # orientation points
    c, i_s, i_g = encoding.pose_copies, encoding.inner_start, encoding.inner_goal
    head = fixed[:c] if np.allclose(route[0], fixed[0]) else fixed[: i_s + 1]
    tail = fixed[-c:] if np.allclose(route[-1], fixed[-1]) else fixed[i_g:]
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


# Turning arcs tried at a route's ends: turn angles (rad) and how far ahead progress is judged.
_ARC_ANGLES = np.radians(np.arange(0, 271, 22.5))
_PROGRESS = 0.6   # moving along the exit heading must lower the distance to go by this fraction


def end_arc(inner, heading: float, radius: float, dist: np.ndarray, grid: GridGraph,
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


# Route seeds: at most this many routes per robot; each next one pays this factor more near the
# earlier ones.
_ROUTES = 2
_AVOID = 10.0


def seed_speeds(geo, index: int) -> list[float]:
    """The fastest speed within [v_min, v_max] at which each route seed of robot `index`
    keeps the curvature bound (v_min where none does)."""
    robot, enc = geo.scenario.robots[index], geo.encodings[index]
    basis = geo.path_basis(index).basis
    omega = (1.0 - geo.config.curvature_margin) * robot.omega_max
    speeds = []
    for free, weights in geo.guide(index) or []:
        points = enc.fixed_points.copy()
        points[enc.free_slice] = free
        w = np.ones(enc.n_control)
        w[enc.free_slice] = weights
        peak = float(basis.evaluate(points[None], w[None]).curvature().max())
        v = 0.97 * omega / max(peak, 1e-9)
        speeds.append(float(np.clip(v, robot.v_min, robot.v_max)))
    return speeds


def route_seeds(geo, index: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """Up to _ROUTES seeds (free points, free weights) of robot `index` of the
    ScenarioGeometry `geo` (see its `guide`): its grid routes (`grid_routes`), each with the
    free points fitted to it."""
    robot, enc = geo.scenario.robots[index], geo.encodings[index]
    basis = geo.path_basis(index).basis
    h = geo.grid_step
    xs, ys, clearance = geo.route_grid
    clear_fn = GridField(xs[0], ys[0], h, clearance)
    cfg = geo.config
    # seed targets a little stricter than the planner's (the grid's interpolation error)
    need = clearance_needed(robot.safety_radius, cfg) + 0.4 * h
    # bent for the curvature bound at v_pref (v_max bent seeds in clutter into wide swings,
    # v_min let cusps form; docs/quality.md 2026-12-17): seed_speeds then gives each seed the
    # speed its curvature allows
    kappa_max = 0.9 * (1.0 - cfg.curvature_margin) * robot.omega_max / robot.v_pref
    seeds = []
    for route, dist in grid_routes(geo, index):
        seg = np.hypot(*np.diff(route, axis=0).T)
        arc = np.concatenate([[0.0], np.cumsum(seg)])
        starts = [least_squares_free_points(enc, basis, route)]
        for shift in (0.0, 0.5):
            t = arc[-1] * (np.arange(1, enc.n_free + 1) - shift * 0.5) / (enc.n_free + 1 - shift)
            starts.append(np.stack([np.interp(t, arc, route[:, 0]),
                                    np.interp(t, arc, route[:, 1])], -1))
        fitted = fit_route(enc, basis, clear_fn, GridField(xs[0], ys[0], h, dist),
                           need=need, kappa_max=kappa_max, starts=starts)
        if fitted is not None:
            seeds.append((fitted, np.ones(enc.n_free)))
    return seeds


def grid_routes(geo, index: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """Up to _ROUTES grid routes of robot `index` (`grid_route`; each next one pays _AVOID x
    near the earlier ones), each as (polyline, distance to it on the route grid); cached in
    the geometry (they do not depend on the robot's free points)."""
    from scipy.ndimage import distance_transform_edt

    cache = geo.__dict__.setdefault("_routes", {})
    if index in cache:
        return cache[index]
    enc = geo.encodings[index]
    h = geo.grid_step
    xs, ys, clearance = geo.route_grid
    gx, gy = np.meshgrid(xs, ys)
    routes, used, dist_prev = [], np.zeros(gx.shape, bool), None
    a, b = enc.fixed_points[enc.inner_start], enc.fixed_points[enc.inner_goal]
    ends = np.minimum(np.hypot(gx - a[0], gy - a[1]), np.hypot(gx - b[0], gy - b[1]))
    for _ in range(_ROUTES):
        found = geo._grid_route(index, clearance, gx, gy, used)
        if found is None:
            break
        route, cells = found
        mask = np.zeros(gx.shape, bool)
        mask.flat[cells] = True
        dist = distance_transform_edt(~mask) * h
        if dist_prev is not None and dist_prev[mask].mean() < 0.1:
            break                  # the penalty did not move the route: no other class
        dist_prev = dist if dist_prev is None else np.minimum(dist_prev, dist)
        # the next route pays _AVOID x within 0.3 m of the earlier ones, except near the
        # start and goal (which every route shares)
        used = (dist_prev < 0.3) & (ends > 0.4)
        routes.append((route, dist))
    cache[index] = routes
    return routes


def grid_route(geo, index: int, clearance: np.ndarray, gx: np.ndarray, gy: np.ndarray,
               avoid: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """Shortest grid path (cells with clearance rho + 3 cm, cost rising near obstacles so the
    route keeps to the middle of passages; cells in `avoid` cost _AVOID times more) from the
    inner start orientation point to the inner goal one: (polyline, cell ids) or None.

    Where a pose's heading points away from the route (a robot facing a wall, or its goal
    behind it), the polyline begins (ends) with a turning arc (`route_seed.end_arc`) so
    that the curve fitted to it need not double back."""
    robot, enc = geo.scenario.robots[index], geo.encodings[index]
    cfg = geo.config
    excess = clearance.ravel() - robot.safety_radius
    penalty = 1.0 + _AVOID * avoid.ravel()
    a, b = enc.fixed_points[enc.inner_start], enc.fixed_points[enc.inner_goal]
    need = clearance_needed(robot.safety_radius, cfg) + 0.005
    field = GridField(gx[0, 0], gy[0, 0], geo.grid_step, clearance)

    def clear_ok(points):
        return field.value_and_gradient(points)[0] >= need

    omega = (1.0 - cfg.curvature_margin) * robot.omega_max
    radii = [1.08 * v / omega for v in (robot.v_pref, robot.v_min)]
    hs, hg = enc.outward_headings   # the pose's headings, or a turned end's
    h = geo.grid_step
    # what end_arc reads of a search: the distances within its arcs' reach of the pose (and
    # the 5-cell filter around them): the searches need settle no more than that
    reach = 2.0 * max(radii) + max(2.0 * h, 0.5 * max(radii)) + 4.0 * h
    for margin in (0.03, 0.015, 0.0):
        grid = GridGraph(gx, gy, excess, margin, penalty)
        if not grid.free.any():
            continue
        i1 = grid.nearest(b)
        to_goal, _ = grid.search(i1, near=a, reach=reach)
        arc_s = next((arc for arc in (end_arc(a, hs, r, to_goal, grid, clear_ok)
                                      for r in radii) if arc is not None), a[None])
        i0 = grid.nearest(arc_s[-1])
        dist, pred = grid.search(i0, near=b, reach=reach)
        arc_g = next((arc for arc in (end_arc(b, hg, r, dist, grid, clear_ok)
                                      for r in radii) if arc is not None), b[None])
        i1 = grid.nearest(arc_g[-1])
        if not np.isfinite(dist[i1]):
            continue
        cells = grid.cells_to(pred, i0, i1)
        return np.vstack([arc_s, grid.grid[cells], arc_g[::-1]]), cells
    return None
