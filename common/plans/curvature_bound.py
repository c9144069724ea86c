"""A certified upper bound on a NURBS curve's curvature, between samples as well as at them.

Write the curve in homogeneous coordinates H = (X, Y, W) = sum_i N_i (w_i x_i, w_i y_i, w_i),
a polynomial spline on each knot span, with P = (X, Y) and C = P / W. Then (' = d/du)

    A = W P' - W' P = W^2 C',   D = det(H, H', H'') = W^3 (C' x C''),   kappa = |D| W^3 / |A|^3,

and both A and D are polynomials on a span, unchanged by a translation of the curve. Their
derivatives are bounded on a whole span by the convex hull of the derivative splines' control
points (Piegl & Tiller eq. 3.8):

    D' = det(H, H', H''') = W (P' x P''') - W' (P x P''') + W''' (P x P'),
    A' = W P'' - W'' P,

so |D'| <= LD and |A'| <= LA on the span (P measured from the centroid of the span's control
points, which keeps |P| small). On an interval [a, b] of the span every point is within
h / 2 = (b - a) / 2 of an end, hence over the interval

    kappa <= (max |D| + LD h/2) (max W + sup|W'| h/2)^3 / (min |A| - LA h/2)^3,

the max and min taken over its two ends. An interval whose bound exceeds the limit is split in
SPLIT and bounded again, up to MAX_REFINEMENTS times (the bound's excess shrinks with h); one
whose ends already exceed it is a sampled violation and is not refined. Every interval lies in
one knot span: D and A need not be continuous across a knot (degree 2).

Where the parametric speed |C'| is at most `stationary_speed` (1e-4 of its mean: the robot
moves well under a micrometre there), the ratio above is rounding noise and the curve may have
a corner. Such a stretch between two moving ones must not turn the path: the tangents on its
two sides may differ by at most the limit x an upper bound of the stretch's length, plus
CORNER_TOL. That is necessary for any path with curvature <= limit, and it is all that is
checked there.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from common.curves.nurbs import basis_matrices

MAX_REFINEMENTS = 8     # each splits an uncertified interval in SPLIT: 8^8 = 1.7e7 x finer
SPLIT = 8
# refined samples per curve at most, in units of `samples`: a peak of 0.91 x the limit on a
# db-CBS-sized path needed ~300 (50 left a feasible plan uncertified); ~1 s per such curve
MAX_REFINED = 400
RATIO_TOL = 1e-9        # the same tolerance on kappa * v / omega_max as the sampled check
CORNER_TOL = 1e-3       # rad: a turn across a stationary stretch (the pose heading tolerance)


@dataclass(frozen=True)
class CurvatureBound:
    """The largest certified curvature over the curve's moving stretches, and where; and the
    largest unexplained turn across a stationary stretch."""
    bound: float                 # 1/m; inf where the parametric speed may vanish
    param: float                 # an end of the interval with that bound (normalised knots)
    certified: bool              # bound <= limit (1 + RATIO_TOL), and no corner
    corner: float = 0.0          # rad: the largest turn beyond what the limit allows
    corner_param: float = 0.0


@dataclass(frozen=True)
class _Curve:
    degree: int
    knots: np.ndarray            # normalised to [0, 1]
    homogeneous: np.ndarray      # (Np, 3): w x, w y, w (translated to the control centroid)


@dataclass
class _Intervals:
    """Intervals [lo, hi] of one span each, with their span constants and ends' values."""
    lo: np.ndarray
    hi: np.ndarray
    lip: np.ndarray              # (n, 3): LD, LA, sup |W'|
    at_lo: np.ndarray            # (n, 5): W, |D|, A_x, A_y, |C'| at lo
    at_hi: np.ndarray            # (n, 5) at hi

    def select(self, keep: np.ndarray) -> "_Intervals":
        return _Intervals(self.lo[keep], self.hi[keep], self.lip[keep], self.at_lo[keep],
                          self.at_hi[keep])


def _span_lipschitz(curve: _Curve) -> dict[int, tuple[float, float, float]]:
    """Per knot span j (t_j < t_{j+1}): (LD, LA, sup |W'|) on that span."""
    p, t, hc = curve.degree, curve.knots, curve.homogeneous
    out = {}
    for j in range(p, len(hc)):
        if not t[j] < t[j + 1]:
            continue
        q = hc[j - p:j + 1].copy()
        q[:, :2] -= q[:, 2:3] * (q[:, :2] / q[:, 2:3]).mean(axis=0)   # translate: small |P|
        sup_p, sup_w = [float(np.hypot(q[:, 0], q[:, 1]).max())], [float(np.abs(q[:, 2]).max())]
        for k in range(1, 4):                 # control points of the k-th derivative spline
            if k > p:
                sup_p.append(0.0)
                sup_w.append(0.0)
                continue
            first = j - p                     # global index of q[0]
            den = np.array([t[first + i + p + 1] - t[first + i + k] for i in range(len(q) - 1)])
            scale = np.where(den > 0, (p - k + 1) / np.where(den > 0, den, 1.0), 0.0)
            q = scale[:, None] * np.diff(q, axis=0)
            sup_p.append(float(np.hypot(q[:, 0], q[:, 1]).max()))
            sup_w.append(float(np.abs(q[:, 2]).max()))
        ld = sup_w[0] * sup_p[1] * sup_p[3] + sup_w[1] * sup_p[0] * sup_p[3] \
            + sup_w[3] * sup_p[0] * sup_p[1]
        la = sup_w[0] * sup_p[2] + sup_w[2] * sup_p[0]
        out[j] = (ld, la, sup_w[1])
    return out


def _evaluate(curve: _Curve, params: np.ndarray) -> np.ndarray:
    """(S, 5): W, |D|, A_x, A_y and |C'| at params (each inside its half-open span)."""
    b0, b1, b2 = basis_matrices(curve.knots, curve.degree, params)
    h0, h1, h2 = b0 @ curve.homogeneous, b1 @ curve.homogeneous, b2 @ curve.homogeneous
    w = h0[:, 2]
    a = w[:, None] * h1[:, :2] - h1[:, 2:3] * h0[:, :2]
    d = (h0[:, 0] * (h1[:, 1] * h2[:, 2] - h1[:, 2] * h2[:, 1])
         - h0[:, 1] * (h1[:, 0] * h2[:, 2] - h1[:, 2] * h2[:, 0])
         + h0[:, 2] * (h1[:, 0] * h2[:, 1] - h1[:, 1] * h2[:, 0]))
    return np.column_stack([w, np.abs(d), a, np.hypot(a[:, 0], a[:, 1]) / (w * w)])


def _half(iv: _Intervals) -> np.ndarray:
    # half the width, and a few ulps for the one-sided span ends (evaluated at nextafter)
    return 0.5 * (iv.hi - iv.lo) + 4 * np.spacing(np.maximum(np.abs(iv.lo), np.abs(iv.hi)))


def _bounds(iv: _Intervals) -> np.ndarray:
    """The bound on kappa over each interval from its ends' values."""
    ld, la, lw = iv.lip.T
    half = _half(iv)
    d_max = np.maximum(iv.at_lo[:, 1], iv.at_hi[:, 1]) + ld * half
    w_max = np.maximum(iv.at_lo[:, 0], iv.at_hi[:, 0]) + lw * half
    a_min = np.minimum(np.hypot(iv.at_lo[:, 2], iv.at_lo[:, 3]),
                       np.hypot(iv.at_hi[:, 2], iv.at_hi[:, 3])) - la * half
    positive = a_min > 0
    return np.where(positive, d_max * w_max**3 / np.where(positive, a_min, 1.0)**3, np.inf)


def _kappa(at: np.ndarray) -> np.ndarray:
    with np.errstate(all="ignore"):          # 0/0 at stationary ends: not used there
        return at[:, 1] * at[:, 0]**3 / np.hypot(at[:, 2], at[:, 3])**3


def _length_bound(iv: _Intervals) -> np.ndarray:
    """An upper bound on each interval's arc length: h max |C'|, |C'| = |A| / W^2."""
    _, la, lw = iv.lip.T
    half = _half(iv)
    a_max = np.maximum(np.hypot(iv.at_lo[:, 2], iv.at_lo[:, 3]),
                       np.hypot(iv.at_hi[:, 2], iv.at_hi[:, 3])) + la * half
    w_min = np.minimum(iv.at_lo[:, 0], iv.at_hi[:, 0]) - lw * half
    return np.where(w_min > 0, 2 * half * a_max / np.where(w_min > 0, w_min, 1.0)**2, np.inf)


def certify_curvature(degree: int, knots: np.ndarray, control_points: np.ndarray,
                      weights: np.ndarray, limit: float, stationary_speed: float,
                      samples: int) -> CurvatureBound:
    """The largest curvature bound over the curve's moving stretches, refined where it exceeds
    `limit` (1/m) until it does not, MAX_REFINEMENTS is reached or the refined samples would
    exceed MAX_REFINED x `samples` (what is left then stays uncertified); and the corners."""
    knots = np.asarray(knots, float)
    knots = (knots - knots[0]) / (knots[-1] - knots[0])
    pts, w = np.asarray(control_points, float), np.asarray(weights, float)
    curve = _Curve(degree, knots, np.column_stack([(pts - pts.mean(axis=0)) * w[:, None], w]))
    grids, lips = [], []
    for j, lip in _span_lipschitz(curve).items():
        a, b = knots[j], knots[j + 1]
        grid = np.linspace(a, b, max(2, int(np.ceil(samples * (b - a)))) + 1)
        grid[-1] = np.nextafter(b, a)            # the span's own one-sided end
        grids.append(grid)
        lips.append(np.repeat(np.array(lip)[None], len(grid) - 1, axis=0))
    # one evaluation of every span's grid; pairs (i, i + 1) within a span are the intervals
    params = np.concatenate(grids)
    values = _evaluate(curve, params)
    last = np.cumsum([len(g) for g in grids]) - 1
    first = np.setdiff1d(np.arange(last[-1]), last)
    start = _Intervals(params[first], params[first + 1], np.concatenate(lips), values[first],
                       values[first + 1])
    settled = _refine(curve, start, limit * (1 + RATIO_TOL), stationary_speed,
                      MAX_REFINED * samples)
    return _verdict(settled, limit, stationary_speed)


def _refine(curve: _Curve, iv: _Intervals, limit: float, stationary: float,
            budget: int) -> _Intervals:
    """Every interval split (SPLIT at a time) while its bound exceeds `limit` and its ends do
    not; the final intervals, in no particular order."""
    done = []
    for depth in range(MAX_REFINEMENTS + 1):
        moving = (iv.at_lo[:, 4] > stationary) & (iv.at_hi[:, 4] > stationary)
        sampled = np.maximum(_kappa(iv.at_lo), _kappa(iv.at_hi))
        todo = moving & (_bounds(iv) > limit) & (sampled <= limit)
        if depth == MAX_REFINEMENTS or todo.sum() * (SPLIT - 1) > budget:
            todo[:] = False
        budget -= int(todo.sum()) * (SPLIT - 1)
        done.append(iv.select(~todo))
        if not todo.any():
            break
        iv = iv.select(todo)
        fine = iv.lo[:, None] + (iv.hi - iv.lo)[:, None] * np.linspace(0.0, 1.0, SPLIT + 1)
        fine[:, -1] = iv.hi                       # the ends stay exactly the evaluated ones
        inner = _evaluate(curve, fine[:, 1:-1].ravel()).reshape(len(iv.lo), SPLIT - 1, 5)
        ends = np.concatenate([iv.at_lo[:, None], inner, iv.at_hi[:, None]], axis=1)
        iv = _Intervals(fine[:, :-1].ravel(), fine[:, 1:].ravel(),
                        np.repeat(iv.lip, SPLIT, axis=0), ends[:, :-1].reshape(-1, 5),
                        ends[:, 1:].reshape(-1, 5))
    return _Intervals(*(np.concatenate([getattr(d, f) for d in done])
                        for f in ("lo", "hi", "lip", "at_lo", "at_hi")))


def _verdict(iv: _Intervals, limit: float, stationary: float) -> CurvatureBound:
    """The worst bound over the moving intervals, and the worst turn across a run of
    stationary ones (sorted along the curve, they tile its domain)."""
    order = np.argsort(iv.lo, kind="stable")
    iv = iv.select(order)
    moving = (iv.at_lo[:, 4] > stationary) & (iv.at_hi[:, 4] > stationary)
    bound = np.where(moving, _bounds(iv), 0.0)
    k = int(np.argmax(bound)) if len(bound) else 0
    worst, at = (float(bound[k]), float(iv.lo[k])) if len(bound) else (0.0, 0.0)
    corner, corner_at = 0.0, 0.0
    runs = np.flatnonzero(np.diff(np.r_[0, (~moving).astype(np.int8), 0]))
    length = _length_bound(iv)
    for begin, end in zip(runs[::2], runs[1::2]):     # stationary intervals begin..end-1
        if begin == 0 or end == len(iv.lo):
            continue                                   # at the curve's ends: the pose check
        turn = _turn(iv.at_lo[begin, 2:4], iv.at_hi[end - 1, 2:4])
        excess = turn - limit * float(length[begin:end].sum()) - CORNER_TOL
        if excess > corner:
            corner, corner_at = excess, float(iv.lo[begin])
    # a knot of multiplicity `degree` leaves the tangent free to jump between two spans
    junction = np.flatnonzero((iv.lo[1:] > iv.hi[:-1]) & moving[:-1] & moving[1:])
    for i in junction:
        excess = _turn(iv.at_hi[i, 2:4], iv.at_lo[i + 1, 2:4]) - CORNER_TOL
        if excess > corner:
            corner, corner_at = excess, float(iv.lo[i + 1])
    certified = bool(worst <= limit * (1 + RATIO_TOL)) and corner == 0.0
    return CurvatureBound(worst, at, certified, corner, corner_at)


def _turn(before: np.ndarray, after: np.ndarray) -> float:
    """The angle between two tangents (rad)."""
    cos = np.dot(before, after) / max(np.hypot(*before) * np.hypot(*after), 1e-300)
    return float(np.arccos(np.clip(cos, -1.0, 1.0)))
