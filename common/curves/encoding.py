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

from common.world.model import PlannerConfig, Robot
from common.curves.nurbs import knot_vector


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
        inner one last) and the outward headings at the inner points (`common.planner.seeding.pose_ends`).
        `departure_max` > 0 adds a departure time in [hold, hold + departure_max] after the
        speed, hold being the robot's start turn (`PlannerConfig.hold_for`, 0 for most)."""
        k, n_free = config.degree, config.free_points_for(robot.id)
        self.robot = robot
        self.config = config
        self.degree = k
        self.n_free = n_free
        c = config.pose_copies
        self.pose_copies = c
        self.n_control = config.n_control_for(robot.id)
        self.knots = knot_vector(self.n_control, k, config.clamped_knots)
        # a robot that turns on the spot at its start stands there that long at least
        self.hold = config.hold_for(robot.id)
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
        wait = [self.hold] if self.departs else []
        self.lower = np.concatenate(
            [np.full(2 * n_free, -bound), np.full(n_free, config.weight_min), [robot.v_min], wait]
        )
        self.upper = np.concatenate(
            [np.full(2 * n_free, bound), np.full(n_free, config.weight_max), [robot.v_max],
             [self.hold + self.departure_max] if self.departs else []]
        )

    @property
    def departs(self) -> bool:
        """Whether the decision vector holds a departure time (the last variable)."""
        return self.departure_max > 0.0

    def departures(self, x: np.ndarray) -> np.ndarray:
        """The departure times of decision vectors x (P, D): (P,), zeros without the variable."""
        x = np.atleast_2d(x)
        return x[:, -1].copy() if self.departs else np.full(x.shape[0], self.hold)

    def straight_reference(self) -> Curve:
        """Free points evenly on the segment between the two inner orientation points."""
        a, b = self.fixed_points[self.inner_start], self.fixed_points[self.inner_goal]
        t = np.arange(1, self.n_free + 1) / (self.n_free + 1)
        points = self.fixed_points.copy()
        points[self.free_slice] = a + t[:, None] * (b - a)
        speed = float(np.clip(self.robot.v_pref, self.robot.v_min, self.robot.v_max))
        return Curve(points, np.ones(self.n_control), speed, self.hold)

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
        wait = ([min(max(curve.departure, self.hold), self.hold + self.departure_max)]
                if self.departs else [])
        return np.concatenate(
            [np.zeros(2 * self.n_free), curve.weights[self.free_slice], [curve.speed], wait]
        )
