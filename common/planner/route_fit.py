"""Fitting a robot's free points to a route (`fit_route`), and the bilinear grid fields it
follows (`GridField`): the last step of a route seed (common.planner.route_seed).

Putting the free points evenly along a route gives a curve that cuts the route's corners (in
scenario 3 such seeds had h0 ~ 0.7 and h1 up to ~120, so no initial individual was feasible).
`fit_route` fits the curve instead, as a smooth penalty problem solved by BFGS:

    1e4 sum (need + half sample gap - clearance)_+^2  +  100 sum (kappa / kappa_max - 1)_+^2
    + 100 sum (distance to the route - 8 cm)_+^2 (keeps to the route's side of obstacles)
    + 0.01 length

With unit weights the samples are linear in the free points, so the gradient is exact and cheap
(one curve per step). No randomness and no fitness evaluations: geometry done once per robot.
"""
from __future__ import annotations

import numpy as np

from common.curves.encoding import PathEncoding


def fit_route(encoding: PathEncoding, basis, clearance: "GridField", route_distance: "GridField",
              *, need: float, kappa_max: float, starts: list[np.ndarray], iterations: int = 200
              ) -> np.ndarray | None:
    """Free points (n, 2) whose curve (weights all 1) follows a route and clears obstacles:
    the best of BFGS runs from each of `starts` (free points (n, 2)), or None without starts.
    `clearance` and `route_distance` are bilinear grids."""
    from scipy.optimize import minimize

    objective = _RouteFit(encoding, basis, clearance, route_distance, need, kappa_max)
    best = None
    for start in starts:
        res = minimize(objective, np.asarray(start, float).ravel(), jac=True, method="BFGS",
                       options={"maxiter": iterations})
        if best is None or res.fun < best.fun:
            best = res
        # done once the penalties are ~0 (only the length term 0.01 L left): in the paper's
        # arena f < 0.05 says so; on a long route the length term alone is more
        if best.fun < 0.05 or best.fun - objective.length_term(best.x) < 1e-3:
            break
    return None if best is None else best.x.reshape(encoding.n_free, 2)


class _RouteFit:
    """The penalty objective of `fit_route` and its exact gradient, per term."""

    def __init__(self, encoding: PathEncoding, basis, clearance, route_distance, need, kappa_max):
        self.n, sl = encoding.n_free, encoding.free_slice
        fixed = encoding.fixed_points
        self.F0, self.F1, self.F2 = basis.B0[:, sl], basis.B1[:, sl], basis.B2[:, sl]   # (S, n)
        rest = fixed.copy()
        rest[sl] = 0.0
        self.c_fix, self.d1_fix, self.d2_fix = basis.B0 @ rest, basis.B1 @ rest, basis.B2 @ rest
        self.clearance, self.route_distance = clearance, route_distance
        self.need, self.kappa_max = need, kappa_max

    def __call__(self, z: np.ndarray) -> tuple[float, np.ndarray]:
        p = z.reshape(self.n, 2)
        c = self.c_fix + self.F0 @ p                                    # (S, 2)
        d1, d2 = self.d1_fix + self.F1 @ p, self.d2_fix + self.F2 @ p
        gc, gd1, gd2 = np.zeros_like(c), np.zeros_like(c), np.zeros_like(c)
        diff = np.diff(c, axis=0)
        step = np.maximum(np.hypot(diff[:, 0], diff[:, 1]), 1e-12)
        u = diff / step[:, None]                                 # d step_i / d c_{i+1}
        f = 0.01 * step.sum()
        gs = np.full(step.shape, 0.01)                           # d f / d step
        f += self._clearance(c, step, gc, gs)
        f += self._route(c, gc)
        gc[1:] += gs[:, None] * u                                # step lengths -> points
        gc[:-1] -= gs[:, None] * u
        f += self._curvature(d1, d2, gd1, gd2)
        grad = self.F0.T @ gc + self.F1.T @ gd1 + self.F2.T @ gd2   # (n, 2)
        return float(f), grad.ravel()

    def length_term(self, z: np.ndarray) -> float:
        """The objective's length term 0.01 L (the rest of it is the penalties)."""
        c = self.c_fix + self.F0 @ z.reshape(self.n, 2)
        return 0.01 * float(np.hypot(*np.diff(c, axis=0).T).sum())

    def _clearance(self, c, step, gc, gs) -> float:
        """The clearance term, with half the larger neighbouring step (as RobotProblem's h0);
        its gradient into gc (points) and gs (steps)."""
        prev = np.concatenate([[0.0], step])
        nxt = np.concatenate([step, [0.0]])
        half = 0.5 * np.maximum(prev, nxt)
        clr, clr_grad = self.clearance.value_and_gradient(c)
        gap = np.maximum(0.0, self.need + half - clr)
        dg = 2e4 * gap
        gc -= dg[:, None] * clr_grad
        use_prev = prev >= nxt                                   # which step `half` is
        idx = np.arange(len(c))
        k_prev = idx[use_prev & (idx > 0)]
        k_next = idx[~use_prev & (idx < len(step))]
        np.add.at(gs, k_prev - 1, 0.5 * dg[k_prev])
        np.add.at(gs, k_next, 0.5 * dg[k_next])
        return 1e4 * (gap ** 2).sum()

    def _route(self, c, gc) -> float:
        """The route attraction term; its gradient into gc."""
        dist, dist_grad = self.route_distance.value_and_gradient(c)
        far = np.maximum(0.0, dist - 0.08)
        gc += (200.0 * far)[:, None] * dist_grad
        return 100.0 * (far ** 2).sum()

    def _curvature(self, d1, d2, gd1, gd2) -> float:
        """The curvature term; its gradient into gd1 and gd2 (the derivatives)."""
        kappa_max = self.kappa_max
        cross = d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]
        sp = np.hypot(d1[:, 0], d1[:, 1])
        moving = sp > 1e-4 * sp.mean()
        sp_s = np.where(moving, sp, 1.0)
        kappa = np.where(moving, np.abs(cross) / sp_s ** 3, 0.0)
        r = np.maximum(0.0, kappa / kappa_max - 1.0)
        dk = np.where(moving, 200.0 * r / kappa_max, 0.0)
        sgn = np.sign(cross)
        gd1 += dk[:, None] * (sgn[:, None] * np.stack([d2[:, 1], -d2[:, 0]], -1) / sp_s[:, None] ** 3
                              - 3.0 * (np.abs(cross) / sp_s ** 5)[:, None] * d1)
        gd2 += dk[:, None] * sgn[:, None] * np.stack([-d1[:, 1], d1[:, 0]], -1) / sp_s[:, None] ** 3
        return 100.0 * (r ** 2).sum()


class GridField:
    """Bilinear interpolation of a scalar field sampled on a regular grid (values (ny, nx))."""

    def __init__(self, x0: float, y0: float, h: float, values: np.ndarray):
        self.x0, self.y0, self.h = x0, y0, h
        self.values = np.asarray(values, float)

    def value_and_gradient(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Values (...) and gradients (..., 2) at points (..., 2); clamped at the border."""
        ny, nx = self.values.shape
        fx = np.clip((points[..., 0] - self.x0) / self.h, 0.0, nx - 1.000001)
        fy = np.clip((points[..., 1] - self.y0) / self.h, 0.0, ny - 1.000001)
        ix, iy = fx.astype(int), fy.astype(int)
        tx, ty = fx - ix, fy - iy
        v = self.values
        v00, v01, v10, v11 = v[iy, ix], v[iy, ix + 1], v[iy + 1, ix], v[iy + 1, ix + 1]
        value = (1 - ty) * ((1 - tx) * v00 + tx * v01) + ty * ((1 - tx) * v10 + tx * v11)
        gx = ((1 - ty) * (v01 - v00) + ty * (v11 - v10)) / self.h
        gy = ((1 - tx) * (v10 - v00) + tx * (v11 - v01)) / self.h
        return value, np.stack([gx, gy], -1)
