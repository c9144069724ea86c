"""A robot's path as control points (eq. 4-5) and its decision vector (eq. 8).

Decision vector x (D = 3 * N_pfree + 1, or + 2 with a departure time):
    [dx_1, dy_1, ..., dx_n, dy_n, w_1, ..., w_n, v (, departure)]
displacements of the free control points from the reference curve of the current epoch, the
free points' weights (absolute), the constant speed and, where the scenario lets robots wait
(`PathEncoding.departure_max`), the time the robot waits at its start.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .model import PlannerConfig, Robot
from .nurbs import knot_vector


@dataclass(frozen=True)
class Curve:
    """One robot's path and speed in absolute terms: what is shared, accepted and planned."""

    control_points: np.ndarray  # (Np, 2)
    weights: np.ndarray         # (Np,)
    speed: float
    departure: float = 0.0      # s the robot waits at its start before it moves

    @property
    def departs_late(self) -> bool:
        return self.departure != 0.0

    def to_wire(self) -> dict:
        wire = {
            "control_points": self.control_points.tolist(),
            "weights": self.weights.tolist(),
            "speed": float(self.speed),
        }
        if self.departs_late:        # absent means 0 (messages of runs without waiting unchanged)
            wire["departure"] = float(self.departure)
        return wire

    @classmethod
    def from_wire(cls, data: dict) -> "Curve":
        return cls(
            np.asarray(data["control_points"], dtype=float),
            np.asarray(data["weights"], dtype=float),
            float(data["speed"]),
            float(data.get("departure", 0.0)),
        )


class PathEncoding:
    """Maps decision vectors of one robot to control points, weights and speed."""

    def __init__(self, robot: Robot, config: PlannerConfig,
                 lam: tuple[float, float] | None = None, departure_max: float = 0.0,
                 orientation: tuple | None = None):
        """`lam`: the distances lambda of the start's and the goal's orientation points
        (eq. 4); 2 x the robot's radius (the paper's) unless given. `orientation`, if given,
        are the points themselves ((2, 2) for the start, inner one last; (2, 2) for the goal,
        inner one last) and the outward headings at the inner points (`common.pose_ends`).
        `departure_max` > 0 adds a departure time in [0, departure_max] after the speed."""
        k, n_free = config.degree, config.free_points
        self.robot = robot
        self.config = config
        self.degree = k
        self.n_free = n_free
        c = config.pose_copies
        self.pose_copies = c
        self.n_control = config.n_control
        self.knots = knot_vector(self.n_control, k, config.clamped_knots)
        self.departure_max = float(departure_max)
        self.dimension = 3 * n_free + 1 + (1 if self.departs else 0)
        self.speed_index = 3 * n_free
        self.free_slice = slice(c + 2, c + 2 + n_free)
        # the inner orientation points (next to the free points) of the start and the goal
        self.inner_start, self.inner_goal = c + 1, self.n_control - c - 2
        lam_s, lam_g = lam if lam is not None else (2.0 * robot.radius, 2.0 * robot.radius)
        sx, sy, sh = robot.start
        gx, gy, gh = robot.goal
        start, goal = np.array([sx, sy]), np.array([gx, gy])
        ds, dg = np.array([np.cos(sh), np.sin(sh)]), np.array([np.cos(gh), np.sin(gh)])
        fixed = np.zeros((self.n_control, 2))
        fixed[:c] = start
        fixed[c] = start + (2.0 / 3.0) * lam_s * ds
        fixed[c + 1] = fixed[c] + (1.0 / 3.0) * lam_s * ds
        fixed[-c:] = goal
        fixed[-(c + 1)] = goal - (2.0 / 3.0) * lam_g * dg
        fixed[-(c + 2)] = fixed[-(c + 1)] - (1.0 / 3.0) * lam_g * dg
        # the way the path runs at the inner orientation points, away from its pose
        self.outward_headings = (sh, gh + np.pi)
        if orientation is not None:
            fixed[c: c + 2] = orientation[0]
            fixed[-(c + 1)], fixed[-(c + 2)] = orientation[1]
            self.outward_headings = orientation[2]
        self.fixed_points = fixed
        # A dodge has to clear the robot's own size: for large robots the bound grows to
        # 4 rho (rho 0.4 m: 1.6 m), the paper's (rho 0.1075 m) keep displacement_bound.
        bound = max(config.displacement_bound, 4.0 * robot.safety_radius)
        self.displacement_bound = bound
        wait = [0.0] if self.departs else []
        self.lower = np.concatenate(
            [np.full(2 * n_free, -bound), np.full(n_free, config.weight_min), [robot.v_min], wait]
        )
        self.upper = np.concatenate(
            [np.full(2 * n_free, bound), np.full(n_free, config.weight_max), [robot.v_max],
             [self.departure_max] if self.departs else []]
        )

    @property
    def departs(self) -> bool:
        """Whether the decision vector holds a departure time (the last variable)."""
        return self.departure_max > 0.0

    def departures(self, x: np.ndarray) -> np.ndarray:
        """The departure times of decision vectors x (P, D): (P,), zeros without the variable."""
        x = np.atleast_2d(x)
        return x[:, -1].copy() if self.departs else np.zeros(x.shape[0])

    def straight_reference(self) -> Curve:
        """Free points evenly on the segment between the two inner orientation points."""
        a, b = self.fixed_points[self.inner_start], self.fixed_points[self.inner_goal]
        t = np.arange(1, self.n_free + 1) / (self.n_free + 1)
        points = self.fixed_points.copy()
        points[self.free_slice] = a + t[:, None] * (b - a)
        speed = float(np.clip(self.robot.v_pref, self.robot.v_min, self.robot.v_max))
        return Curve(points, np.ones(self.n_control), speed)

    def decode(self, x: np.ndarray, reference: Curve) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Decision vectors (P, D) -> control points (P, Np, 2), weights (P, Np), speeds (P,)."""
        x = np.atleast_2d(x)
        n = self.n_free
        pop = x.shape[0]
        points = np.broadcast_to(reference.control_points, (pop, self.n_control, 2)).copy()
        points[:, self.free_slice] += x[:, : 2 * n].reshape(pop, n, 2)
        weights = np.ones((pop, self.n_control))
        weights[:, self.free_slice] = x[:, 2 * n : 3 * n]
        return points, weights, x[:, self.speed_index].copy()

    def curve(self, x: np.ndarray, reference: Curve) -> Curve:
        points, weights, speed = self.decode(np.asarray(x)[None, :], reference)
        return Curve(points[0], weights[0], float(speed[0]), float(self.departures(x)[0]))

    def encode_at_reference(self, curve: Curve) -> np.ndarray:
        """The decision vector of `curve` when `curve` itself is the reference (zero displacement)."""
        wait = [min(curve.departure, self.departure_max)] if self.departs else []
        return np.concatenate(
            [np.zeros(2 * self.n_free), curve.weights[self.free_slice], [curve.speed], wait]
        )


def fit_route(encoding: PathEncoding, basis, clearance: "GridField", route_distance: "GridField",
              *, need: float, kappa_max: float, starts: list[np.ndarray], iterations: int = 200
              ) -> np.ndarray | None:
    """Free points whose curve follows a route *and* clears obstacles (weights all 1).

    Putting the free points evenly along the route (what the seeds used to be) gives a curve that
    cuts the route's corners: in scenario 3 such seeds had h0 ~ 0.7 and h1 up to ~120, so no
    initial individual of r2/r4 was feasible and their bests drifted into a blocked gap (where
    the summed violation is small but never zero). This fits the seed instead, as a smooth
    penalty problem solved by BFGS from each of `starts` (free points (n, 2)):

        1e4 sum (need + half sample gap - clearance)_+^2  +  100 sum (kappa / kappa_max - 1)_+^2
        + 100 sum (distance to the route - 8 cm)_+^2 (keeps to the route's side of obstacles)
        + 0.01 length

    With unit weights the samples are linear in the free points, so the gradient is exact and
    cheap (one curve per step); `clearance` and `route_distance` are bilinear grids. No
    randomness and no fitness evaluations: geometry done once per robot and cached (~0.1-0.2 s CPU per robot).
    Returns the free points of the best start, or None.
    """
    from scipy.optimize import minimize

    n, sl = encoding.n_free, encoding.free_slice
    fixed = encoding.fixed_points
    B0, B1, B2 = basis.B0, basis.B1, basis.B2                 # (S, Np)
    F0, F1, F2 = B0[:, sl], B1[:, sl], B2[:, sl]              # the free columns (S, n)
    rest = fixed.copy()
    rest[sl] = 0.0
    c_fix, d1_fix, d2_fix = B0 @ rest, B1 @ rest, B2 @ rest

    def fun(z: np.ndarray) -> tuple[float, np.ndarray]:
        p = z.reshape(n, 2)
        c, d1, d2 = c_fix + F0 @ p, d1_fix + F1 @ p, d2_fix + F2 @ p   # (S, 2)
        gc, gd1, gd2 = np.zeros_like(c), np.zeros_like(c), np.zeros_like(c)
        diff = np.diff(c, axis=0)
        step = np.maximum(np.hypot(diff[:, 0], diff[:, 1]), 1e-12)
        u = diff / step[:, None]                                 # d step_i / d c_{i+1}
        length = step.sum()
        f = 0.01 * length
        gs = np.full(step.shape, 0.01)                           # d f / d step
        # clearance, with half the larger neighbouring step (as RobotProblem's h0)
        prev = np.concatenate([[0.0], step])
        nxt = np.concatenate([step, [0.0]])
        half = 0.5 * np.maximum(prev, nxt)
        clr, clr_grad = clearance.value_and_gradient(c)
        gap = np.maximum(0.0, need + half - clr)
        f += 1e4 * (gap ** 2).sum()
        dg = 2e4 * gap
        gc -= dg[:, None] * clr_grad
        use_prev = prev >= nxt                                   # which step `half` is
        idx = np.arange(len(c))
        k_prev = idx[use_prev & (idx > 0)]
        k_next = idx[~use_prev & (idx < len(step))]
        np.add.at(gs, k_prev - 1, 0.5 * dg[k_prev])
        np.add.at(gs, k_next, 0.5 * dg[k_next])
        # route attraction
        dist, dist_grad = route_distance.value_and_gradient(c)
        far = np.maximum(0.0, dist - 0.08)
        f += 100.0 * (far ** 2).sum()
        gc += (200.0 * far)[:, None] * dist_grad
        # step lengths -> points
        gc[1:] += gs[:, None] * u
        gc[:-1] -= gs[:, None] * u
        # curvature
        cross = d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]
        sp = np.hypot(d1[:, 0], d1[:, 1])
        moving = sp > 1e-4 * sp.mean()
        sp_s = np.where(moving, sp, 1.0)
        kappa = np.where(moving, np.abs(cross) / sp_s ** 3, 0.0)
        r = np.maximum(0.0, kappa / kappa_max - 1.0)
        f += 100.0 * (r ** 2).sum()
        dk = np.where(moving, 200.0 * r / kappa_max, 0.0)
        sgn = np.sign(cross)
        gd1 += dk[:, None] * (sgn[:, None] * np.stack([d2[:, 1], -d2[:, 0]], -1) / sp_s[:, None] ** 3
                              - 3.0 * (np.abs(cross) / sp_s ** 5)[:, None] * d1)
        gd2 += dk[:, None] * sgn[:, None] * np.stack([-d1[:, 1], d1[:, 0]], -1) / sp_s[:, None] ** 3
        grad = F0.T @ gc + F1.T @ gd1 + F2.T @ gd2               # (n, 2)
        return float(f), grad.ravel()

    best = None
    for start in starts:
        res = minimize(fun, np.asarray(start, float).ravel(), jac=True, method="BFGS",
                       options={"maxiter": iterations})
        if best is None or res.fun < best.fun:
            best = res
        if best.fun < 0.05:   # ~ only the length term (0.01 * L) left: penalties ~0, done
            break
    return None if best is None else best.x.reshape(n, 2)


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
