"""Batched NURBS evaluation on a fixed knot vector (paper eq. 2-3).

Knots and sample parameters never change during a run, so the B-spline basis and its first
two derivatives are constant matrices. A whole population of P curves, each with its own
control points and weights, is then evaluated at S samples with a handful of matrix products.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property, lru_cache

import numpy as np

# Parametric speeds below this fraction of the curve's mean speed count as "stationary": there
# rounding noise in C' x C'' / |C'|^3 dominates (0/0 at the end spans), so curvature is set to 0.
# The robot moves well under a micrometre while that slow.
_STATIONARY_FRACTION = 1e-4


def uniform_knots(n_control: int, degree: int) -> np.ndarray:
    """Fully uniform knot vector h = [0, 1, ..., Np + k] / (Np + k) (eq. 3)."""
    m = n_control + degree
    return np.arange(m + 1, dtype=float) / m


def clamped_knots(n_control: int, degree: int) -> np.ndarray:
    """Clamped (open) uniform knot vector: k + 1 zeros, uniform interior knots, k + 1 ones.

    The curve then starts at its first control point, tangent to the first leg of the control
    polygon, with a curvature set by the second leg: it can turn from its very first point,
    which the fully uniform vector with k + 1 copies of the start cannot (its first spans are
    straight)."""
    spans = n_control - degree
    inner = np.arange(1, spans, dtype=float) / spans
    return np.concatenate([np.zeros(degree + 1), inner, np.ones(degree + 1)])


def knot_vector(n_control: int, degree: int, clamped: bool) -> np.ndarray:
    """The planner's knot vector: clamped (`PlannerConfig.clamped_knots`) or fully uniform."""
    return clamped_knots(n_control, degree) if clamped else uniform_knots(n_control, degree)


def valid_domain(knots: np.ndarray, degree: int) -> tuple[float, float]:
    """The domain over which the curve is defined, [h_k, h_{-k-1}] (as geomdl evaluates it)."""
    return float(knots[degree]), float(knots[-degree - 1])


def moving_domain(knots: np.ndarray, degree: int) -> tuple[float, float]:
    """The part of the valid domain where the robot actually moves.

    With fully uniform knots and k+1 repeated control points at each end, the first and last
    knot spans of the valid domain map to a single point (start, goal); sampling them wastes
    samples. Clamped knots (one copy of each pose) move over the whole valid domain.
    """
    if knots[0] == knots[degree]:
        return valid_domain(knots, degree)
    return float(knots[degree + 1]), float(knots[-degree - 2])


def _basis_by_degree(knots: np.ndarray, degree: int, u: np.ndarray) -> list[np.ndarray]:
    """B-spline basis functions of every degree 0..degree at u (Cox-de Boor, vectorised).

    Entry p has shape (S, len(knots) - 1 - p): column i is N_{i,p}(u).
    """
    t = knots
    cur = ((t[:-1] <= u[:, None]) & (u[:, None] < t[1:])).astype(float)  # N_{i,0}
    out = [cur]
    for p in range(1, degree + 1):
        n = len(t) - 1 - p
        left_den = t[p:p + n] - t[:n]
        right_den = t[p + 1:p + 1 + n] - t[1:1 + n]
        with np.errstate(divide="ignore", invalid="ignore"):
            left = np.where(left_den > 0, (u[:, None] - t[:n]) / left_den, 0.0)
            right = np.where(right_den > 0, (t[p + 1:p + 1 + n] - u[:, None]) / right_den, 0.0)
        cur = left * cur[:, :n] + right * cur[:, 1:n + 1]
        out.append(cur)
    return out


def _derivative(knots: np.ndarray, p: int, lower: np.ndarray) -> np.ndarray:
    """d/du of the degree-p basis from the degree-(p-1) functions (or their derivatives)."""
    t = knots
    n = len(t) - 1 - p
    with np.errstate(divide="ignore", invalid="ignore"):
        a = np.where(t[p:p + n] - t[:n] > 0, p / (t[p:p + n] - t[:n]), 0.0)
        b = np.where(t[p + 1:p + 1 + n] - t[1:1 + n] > 0,
                     p / (t[p + 1:p + 1 + n] - t[1:1 + n]), 0.0)
    return a * lower[:, :n] - b * lower[:, 1:n + 1]


def basis_matrices(knots: np.ndarray, degree: int, params: np.ndarray) -> np.ndarray:
    """B-spline basis values and first two derivatives: array (3, S, Np), read-only.

    The last few are kept: the dense check and its curvature bound ask for the same knots and
    samples once per robot (scenario1-8's dense check asks 18 times for 4 distinct bases; it
    took 87 ms computing each, 48 ms with them kept, 2026-12-22)."""
    knots = np.asarray(knots, dtype=float)
    params = np.asarray(params, dtype=float)
    return _kept_basis(int(degree), knots.tobytes(), params.tobytes())


@lru_cache(maxsize=16)   # a team's robots share a knot vector and their dense samples
def _kept_basis(degree: int, knots: bytes, params: bytes) -> np.ndarray:
    stacked = _basis_matrices(np.frombuffer(knots), degree, np.frombuffer(params))
    stacked.flags.writeable = False
    return stacked


def _basis_matrices(knots: np.ndarray, degree: int, params: np.ndarray) -> np.ndarray:
    lo, hi = valid_domain(knots, degree)
    # Half-open spans: the right end of the domain belongs to the last span.
    u = np.clip(params, lo, np.nextafter(hi, lo))
    by_degree = _basis_by_degree(knots, degree, u)
    b0 = by_degree[degree]
    b1 = _derivative(knots, degree, by_degree[degree - 1]) if degree >= 1 else np.zeros_like(b0)
    if degree >= 2:
        d_lower = _derivative(knots, degree - 1, by_degree[degree - 2])
        b2 = _derivative(knots, degree, d_lower)
    else:
        b2 = np.zeros_like(b0)
    return np.stack([b0, b1, b2])


@dataclass(frozen=True)
class CurveSamples:
    """Positions and derivatives of P curves at S parameters."""

    params: np.ndarray     # (S,)
    points: np.ndarray     # (P, S, 2)
    d1: np.ndarray         # (P, S, 2) dC/ds
    d2: np.ndarray         # (P, S, 2) d2C/ds2

    @cached_property
    def speed(self) -> np.ndarray:
        """Parametric speed |C'(s)|, (P, S)."""
        return np.hypot(self.d1[..., 0], self.d1[..., 1])

    @cached_property
    def stationary_speed(self) -> np.ndarray:
        """(P, 1): parametric speeds at or below this count as stationary."""
        return _STATIONARY_FRACTION * np.maximum(self.speed.mean(axis=-1, keepdims=True), 1e-300)

    def curvature(self) -> np.ndarray:
        """Unsigned curvature |C' x C''| / |C'|^3, (P, S); 0 where the curve is stationary."""
        cross = self.d1[..., 0] * self.d2[..., 1] - self.d1[..., 1] * self.d2[..., 0]
        speed = self.speed
        moving = speed > self.stationary_speed
        safe = np.where(moving, speed, 1.0)
        return np.where(moving, np.abs(cross) / safe**3, 0.0)

    def arc_length(self) -> np.ndarray:
        """Cumulative arc length from the first sample, (P, S), by the trapezoid rule on |C'|."""
        speed = self.speed
        ds = np.diff(self.params)
        steps = 0.5 * (speed[:, 1:] + speed[:, :-1]) * ds
        return np.concatenate([np.zeros((speed.shape[0], 1)), np.cumsum(steps, axis=1)], axis=1)


class NurbsBasis:
    """The constant basis matrices of one knot vector at one set of sample parameters."""

    def __init__(self, n_control: int, degree: int, params: np.ndarray,
                 knots: np.ndarray | None = None):
        self.degree = degree
        self.n_control = n_control
        self.knots = uniform_knots(n_control, degree) if knots is None else np.asarray(knots, float)
        self.params = np.asarray(params, dtype=float)
        self.stacked = basis_matrices(self.knots, degree, self.params)   # (3, S, Np)
        self.B0, self.B1, self.B2 = self.stacked
        self._all_rows = self.stacked.reshape(-1, n_control).T.copy()     # (Np, 3S)
        self.by_sample = self.stacked.transpose(1, 0, 2).copy()           # (S, 3, Np)

    @classmethod
    def over_moving_domain(cls, n_control: int, degree: int, samples: int,
                           clamped: bool) -> "NurbsBasis":
        knots = knot_vector(n_control, degree, clamped)
        lo, hi = moving_domain(knots, degree)
        return cls(n_control, degree, np.linspace(lo, hi, samples), knots=knots)

    def evaluate(self, control_points: np.ndarray, weights: np.ndarray) -> CurveSamples:
        """Evaluate P rational curves: control_points (P, Np, 2), weights (P, Np)."""
        # One matrix product gives all three: rows x*w, y*w, w of every curve, columns the
        # samples of B, B' and B''. The results are (2, P, S) underneath, so that the x and y
        # planes the constraints read are contiguous.
        pop, s = weights.shape[0], len(self.params)
        homogeneous = np.concatenate([control_points[..., 0] * weights,
                                      control_points[..., 1] * weights, weights])  # (3P, Np)
        r = (homogeneous @ self._all_rows).reshape(3, pop, 3, s)
        n0, n1, n2 = r[:2, :, 0], r[:2, :, 1], r[:2, :, 2]                       # (2, P, S)
        w0, w1, w2 = r[2, :, 0], r[2, :, 1], r[2, :, 2]                          # (P, S)
        c = n0 / w0
        d1 = (n1 - w1 * c) / w0
        d2 = (n2 - 2.0 * w1 * d1 - w2 * c) / w0
        c, d1, d2 = (np.moveaxis(a, 0, -1) for a in (c, d1, d2))                # (P, S, 2)
        return CurveSamples(self.params, c, d1, d2)
