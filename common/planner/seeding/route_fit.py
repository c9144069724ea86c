"""Fitting a robot's free points to a route (`fit_route`), and the bilinear grid fields it
follows (`GridField`): the last step of a route seed (common.planner.seeding.route_seed).

Putting the free points evenly along a route gives a curve that cuts the route's corners
(clearance and curvature violated where the route turns). `fit_route` fits the curve instead, as a smooth penalty problem solved by BFGS:

    1e4 sum (need + half sample gap - clearance)_+^2  +  100 sum (kappa / kappa_max - 1)_+^2
    + 100 sum (distance to the route - 8 cm)_+^2 (keeps to the route's side of obstacles)
    + 0.01 length

With unit weights the samples are linear in the free points, so the gradient is exact and cheap
(one curve per step). No randomness and no fitness evaluations: geometry done once per robot.
The objective and its gradient are compiled (`route_objective`): BFGS calls them thousands of
times per scenario, and in numpy each call cost about half a millisecond of overhead.
"""
from __future__ import annotations

import math

import numpy as np

from common.compiled import njit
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
        if not (np.isfinite(res.fun) and np.all(np.isfinite(res.x))):
            continue       # (the compiled grid lookup does not check its index: no NaN seeds)
        if best is None or res.fun < best.fun:
            best = res
        # done once the penalties are ~0 (only the length term 0.01 L left): in the paper's
        # arena f < 0.05 says so; on a long route the length term alone is more
        if best.fun < 0.05 or best.fun - objective.length_term(best.x) < 1e-3:
            break
    return None if best is None else best.x.reshape(encoding.n_free, 2)


class _RouteFit:
    """The penalty objective of `fit_route` and its exact gradient (`route_objective`), with
    the basis columns and fixed points' contributions it needs."""

    def __init__(self, encoding: PathEncoding, basis, clearance, route_distance, need, kappa_max):
        self.n, sl = encoding.n_free, encoding.free_slice
        fixed = encoding.fixed_points
        self.F0, self.F1, self.F2 = (np.ascontiguousarray(b[:, sl])                 # (S, n)
                                     for b in (basis.B0, basis.B1, basis.B2))
        rest = fixed.copy()
        rest[sl] = 0.0
        self.c_fix, self.d1_fix, self.d2_fix = basis.B0 @ rest, basis.B1 @ rest, basis.B2 @ rest
        self.clearance, self.route_distance = clearance, route_distance
        self.need, self.kappa_max = float(need), float(kappa_max)   # the compiled types

    def __call__(self, z: np.ndarray) -> tuple[float, np.ndarray]:
        c, r = self.clearance, self.route_distance
        f, grad = route_objective(np.ascontiguousarray(z, dtype=np.float64), self.F0, self.F1,
                                  self.F2, self.c_fix, self.d1_fix, self.d2_fix,
                                  c.values, c.x0, c.y0, c.h, r.values, r.x0, r.y0, r.h,
                                  self.need, self.kappa_max)
        return f, grad

    def length_term(self, z: np.ndarray) -> float:
        """The objective's length term 0.01 L (the rest of it is the penalties)."""
        c = self.c_fix + self.F0 @ z.reshape(self.n, 2)
        return 0.01 * float(np.hypot(*np.diff(c, axis=0).T).sum())


@njit(cache=True, nogil=True)
def _bilinear(values, x0, y0, h, x, y):
    """GridField.value_and_gradient at one point: (value, d/dx, d/dy)."""
    ny, nx = values.shape
    fx = min(max((x - x0) / h, 0.0), nx - 1.000001)
    fy = min(max((y - y0) / h, 0.0), ny - 1.000001)
    ix, iy = int(fx), int(fy)
    tx, ty = fx - ix, fy - iy
    v00, v01 = values[iy, ix], values[iy, ix + 1]
    v10, v11 = values[iy + 1, ix], values[iy + 1, ix + 1]
    value = (1 - ty) * ((1 - tx) * v00 + tx * v01) + ty * ((1 - tx) * v10 + tx * v11)
    gx = ((1 - ty) * (v01 - v00) + ty * (v11 - v10)) / h
    gy = ((1 - tx) * (v10 - v00) + tx * (v11 - v01)) / h
    return value, gx, gy


@njit(cache=True, nogil=True)
def route_objective(z, F0, F1, F2, c_fix, d1_fix, d2_fix, cv, cx0, cy0, ch, rv, rx0, ry0, rh,
                    need, kappa_max):
    """The penalty objective of `fit_route` at free points z (2n,) and its exact gradient.

    F0, F1, F2 (S, n): the free points' columns of the basis and its derivatives; c_fix,
    d1_fix, d2_fix (S, 2): what the fixed points contribute; (cv, cx0, cy0, ch) and (rv, rx0,
    ry0, rh): the clearance and route-distance grids. Terms, with their gradients into the
    samples (gc), their derivatives (gd1, gd2) and the step lengths (gs):
    * 0.01 length;
    * clearance 1e4 sum (need + half the larger neighbouring step - clearance)_+^2;
    * route 100 sum (distance to the route - 8 cm)_+^2;
    * curvature 100 sum (kappa / kappa_max - 1)_+^2 where the curve moves."""
    c, d1, d2 = _fit_samples(z, F0, F1, F2, c_fix, d1_fix, d2_fix)
    s = c.shape[0]
    gc, gd1, gd2 = np.zeros((s, 2)), np.zeros((s, 2)), np.zeros((s, 2))
    step, ux, uy, f = _fit_steps(c)
    gs = np.full(s - 1, 0.01)
    f += 1e4 * _fit_clearance(c, step, cv, cx0, cy0, ch, need, gc, gs)
    f += 100.0 * _fit_route(c, rv, rx0, ry0, rh, gc)
    for k in range(s - 1):            # step lengths -> samples
        gc[k + 1, 0] += gs[k] * ux[k]
        gc[k + 1, 1] += gs[k] * uy[k]
        gc[k, 0] -= gs[k] * ux[k]
        gc[k, 1] -= gs[k] * uy[k]
    f += 100.0 * _fit_curvature(d1, d2, kappa_max, gd1, gd2)
    n = F0.shape[1]
    grad = np.zeros(2 * n)
    for j in range(n):                # samples and derivatives -> free points
        for a in range(2):
            g = 0.0
            for k in range(s):
                g += F0[k, j] * gc[k, a] + F1[k, j] * gd1[k, a] + F2[k, j] * gd2[k, a]
            grad[2 * j + a] = g
    return f, grad


@njit(cache=True, inline="always")
def _fit_samples(z, F0, F1, F2, c_fix, d1_fix, d2_fix):
    """The samples (S, 2) of the curve with free points z, and its first and second
    derivatives."""
    s, n = F0.shape
    c, d1, d2 = np.empty((s, 2)), np.empty((s, 2)), np.empty((s, 2))
    for k in range(s):
        for a in range(2):
            c0, e1, e2 = c_fix[k, a], d1_fix[k, a], d2_fix[k, a]
            for j in range(n):
                p = z[2 * j + a]
                c0 += F0[k, j] * p
                e1 += F1[k, j] * p
                e2 += F2[k, j] * p
            c[k, a], d1[k, a], d2[k, a] = c0, e1, e2
    return c, d1, d2


@njit(cache=True, inline="always")
def _fit_steps(c):
    """The step lengths between samples, their unit directions, and the length term 0.01 L."""
    s = c.shape[0]
    step, ux, uy = np.empty(s - 1), np.empty(s - 1), np.empty(s - 1)
    f = 0.0
    for k in range(s - 1):
        dx, dy = c[k + 1, 0] - c[k, 0], c[k + 1, 1] - c[k, 1]
        st = max(math.hypot(dx, dy), 1e-12)
        step[k], ux[k], uy[k] = st, dx / st, dy / st
        f += 0.01 * st
    return step, ux, uy, f


@njit(cache=True, inline="always")
def _fit_clearance(c, step, cv, cx0, cy0, ch, need, gc, gs):
    """sum (need + half the larger neighbouring step - clearance)_+^2 (as RobotProblem's h0);
    its gradient (x 1e4) into gc and gs."""
    s = c.shape[0]
    total = 0.0
    for k in range(s):
        prev = step[k - 1] if k > 0 else 0.0
        nxt = step[k] if k < s - 1 else 0.0
        value, gx, gy = _bilinear(cv, cx0, cy0, ch, c[k, 0], c[k, 1])
        gap = max(0.0, need + 0.5 * max(prev, nxt) - value)
        dg = 2e4 * gap
        gc[k, 0] -= dg * gx
        gc[k, 1] -= dg * gy
        if prev >= nxt:
            if k > 0:
                gs[k - 1] += 0.5 * dg
        elif k < s - 1:
            gs[k] += 0.5 * dg
        total += gap * gap
    return total


@njit(cache=True, inline="always")
def _fit_route(c, rv, rx0, ry0, rh, gc):
    """sum (distance to the route - 8 cm)_+^2; its gradient (x 100) into gc."""
    total = 0.0
    for k in range(c.shape[0]):
        value, gx, gy = _bilinear(rv, rx0, ry0, rh, c[k, 0], c[k, 1])
        far = max(0.0, value - 0.08)
        gc[k, 0] += 200.0 * far * gx
        gc[k, 1] += 200.0 * far * gy
        total += far * far
    return total


@njit(cache=True, inline="always")
def _fit_curvature(d1, d2, kappa_max, gd1, gd2):
    """sum (kappa / kappa_max - 1)_+^2 where the curve moves (its parametric speed above 1e-4
    of the mean); its gradient (x 100) into gd1 and gd2."""
    s = d1.shape[0]
    speed = np.empty(s)
    mean = 0.0
    for k in range(s):
        speed[k] = math.hypot(d1[k, 0], d1[k, 1])
        mean += speed[k]
    moving_above = 1e-4 * (mean / s)
    total = 0.0
    for k in range(s):
        sp = speed[k]
        if not sp > moving_above:
            continue
        cross = d1[k, 0] * d2[k, 1] - d1[k, 1] * d2[k, 0]
        r = max(0.0, abs(cross) / sp ** 3 / kappa_max - 1.0)
        if r == 0.0:
            continue
        dk = 200.0 * r / kappa_max
        sgn = 1.0 if cross > 0 else (-1.0 if cross < 0 else 0.0)
        sp3, sp5 = sp ** 3, sp ** 5
        gd1[k, 0] += dk * (sgn * d2[k, 1] / sp3 - 3.0 * (abs(cross) / sp5) * d1[k, 0])
        gd1[k, 1] += dk * (sgn * -d2[k, 0] / sp3 - 3.0 * (abs(cross) / sp5) * d1[k, 1])
        gd2[k, 0] += dk * sgn * -d1[k, 1] / sp3
        gd2[k, 1] += dk * sgn * d1[k, 0] / sp3
        total += r * r
    return total


class GridField:
    """Bilinear interpolation of a scalar field sampled on a regular grid (values (ny, nx))."""

    def __init__(self, x0: float, y0: float, h: float, values: np.ndarray):
        self.x0, self.y0, self.h = float(x0), float(y0), float(h)   # route_objective's types
        self.values = np.ascontiguousarray(values, dtype=float)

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
