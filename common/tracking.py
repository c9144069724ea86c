"""Robust vector-field path tracking (paper section III-C; Rezende et al.) and its simulation.

Pure computation: no I/O, no networking.

Theory in one paragraph
-----------------------
A point ``q`` that obeys the single integrator ``q' = u + du`` with ``|du| <= Du < v`` and follows
the field ``u = v (G N + H T)`` -- ``p*`` the path point nearest to ``q``, ``D = |q - p*|``,
``N = (p* - q) / D``, ``T`` the unit tangent at ``p*``, ``G = (2/pi) atan(k_f D)``,
``H = sqrt(1 - G^2)`` -- satisfies ``D' = -v G(D) - N.du <= -v G(D) + Du``.  So ``D`` decreases
whenever ``v G(D) > Du`` and every trajectory enters (and stays in) the tube
``D <= r_control = (1/k_f) tan((pi/2) Du / v)``.  The planner's safety radius must cover
``body radius + r_control`` (:func:`check_margin`).

Which point is bounded
----------------------
A unicycle is not a single integrator, but the point ``q = p + d (cos psi, sin psi)`` a
look-ahead ``d`` in front of the body centre ``p`` is, exactly, under the feedback linearisation
``v_cmd = cos(psi) ux + sin(psi) uy``, ``w_cmd = (-sin(psi) ux + cos(psi) uy) / d`` -- as long as
``|w_cmd| <= omega_max`` (no saturation).  Therefore:

* the *reference point* ``q`` is what follows the field, and its deviation (``dev_ref``) is what
  the tube bound ``r_control`` applies to;
* the *body centre* ``p`` is within ``d`` of ``q``; its deviation (``dev_body``) is reported too.
  On a straight path under a steady cross-track push the body sits about ``d Du / v`` further out
  than ``q``; on a curve of radius ``R`` it cuts the corner by about ``d^2 / (2R)``.  A strictly
  conservative margin is ``radius + d + r_control`` (``check_margin(..., lookahead=d)``).

To make the *body centre* (the point the planner models) start and rest at the planned poses,
the reference point follows the planned path extended straight past the goal by ``d`` along the
final tangent.  The robot starts with its centre at the path start (so ``q`` is ``d`` down the
path) and ends with its centre on the goal, heading along the final tangent.

Path end
--------
Near the end of the (extended) reference path the tangent term is scaled by
``sigma = sqrt(r / l_brake)`` (``r`` = remaining arc length of the nearest point, ``sigma = 1``
for ``r >= l_brake``): along the path this is a constant deceleration ``v^2 / (2 l_brake)`` that
reaches the end in finite time (``l_brake / v`` later than at full speed).  The cross-track term
``v G N`` is left untouched, so the tube bound still holds there; once the nearest point is the end
point only the convergence term remains and ``q`` is attracted to the end point.  The robot
*parks* once ``q`` has reached the end along the path (remaining arc length <= ``goal_tol``) and
is within ``park_radius`` of the end point (default ``goal_tol + r_control``: under a disturbance
the reference point is only guaranteed to be inside the tube, and a worst-case push would keep it
at the tube's edge forever).  Without disturbance that is within ``goal_tol`` of the goal.  A
parked robot commands zero speeds from then on, and the disturbance -- which models the
velocity-tracking error of the low-level controller -- is no longer applied (a robot with stopped
wheels does not drift).  Arrival time = first parked instant.

Speed and schedule keeping
--------------------------
Plain tracking moves at the constant planned speed ``v``.  With ``schedule_keeping=True`` the
commanded speed is ``v_now = clip(v + k_s (s_plan - s_body), v_min, v_max)`` where
``s_plan = min(v (s - departure), L)`` at the plan time ``s`` (the shared clock, common.clock;
``s = t`` without it) and ``s_body`` is the arc length of the body centre's nearest path
point.  The tube bound then holds with ``v_now`` in place of ``v``: a slower robot has a *wider*
tube ``r_control(k_f, Du, v_min)`` (:func:`min_speed_for_margin` gives the slowest speed that still
fits a safety radius), and a faster robot needs ``omega = v_now kappa`` on a curve of curvature
``kappa`` -- the planner only checked ``kappa <= omega_max / v``, so ``v_max > v`` can saturate the
turn rate on the tightest curves.  Defaults: ``v_min = max(0.5 v, min_speed_for_margin)`` when a
safety radius and Du are known (else ``0.5 v``), ``v_max = v``.

Defaults (paper numbers v = 0.1 m/s, radius 0.055 m, rho = 0.1075 m, omega_max = 0.8 rad/s)
--------------------------------------------------------------------------------------------
* ``k_f = 10 /m``: ``r_control <= rho - radius = 0.0525 m`` allows ``Du <= 0.0308 m/s`` (31 % of
  v); near the path the cross-track convergence rate is ``(2/pi) k_f v = 0.64 /s``.  ``k_f = 5``
  would allow only 0.0163 m/s; a larger gain makes the field stiffer, which costs turn rate
  (the direction of ``u`` changes at up to ``(2/pi) k_f |D'|``) on top of the ``v kappa`` the path
  already needs.
* ``d = 0.02 m``: the body centre stays within 2 cm of ``q``, corner cutting at the tightest
  admissible curve (R = 0.125 m) is 1.6 mm; the linearisation is unsaturated while the lateral
  component of ``u`` in the body frame is below ``omega_max d = 0.016 m/s`` (heading error up to
  about 9 deg at 0.1 m/s).  Larger transients (start heading far off) saturate ``w``: the robot
  then turns at ``omega_max`` while moving at ``v_cmd`` and re-enters the linear regime.
* ``dt = 0.01 s`` (heading time constant ``d / v = 0.2 s``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Any, Protocol, Sequence, runtime_checkable

import numpy as np

from .nearest_segment import descend

__all__ = [
    "DEFAULT_KF", "DEFAULT_LOOKAHEAD", "DEFAULT_DT", "DEFAULT_BRAKE_DISTANCE", "DEFAULT_GOAL_TOL",
    "DEFAULT_KS",
    "r_control", "max_safe_disturbance", "gain_for_margin", "min_speed_for_margin", "check_margin",
    "SampledPath", "Nearest", "vector_field",
    "RobotModel", "Unicycle",
    "Disturbance", "DisturbanceContext", "NoDisturbance", "RandomDisturbance",
    "WorstCaseDisturbance", "ConstantDisturbance", "PathFrameDisturbance",
    "PathTracker", "Observation", "Execution", "ExecutionStop", "simulate",
]

DEFAULT_KF = 10.0               # 1/m
DEFAULT_LOOKAHEAD = 0.02        # m
DEFAULT_DT = 0.01               # s
DEFAULT_BRAKE_DISTANCE = 0.02   # m (deceleration v^2 / (2 l) = 0.25 m/s^2 at 0.1 m/s)
DEFAULT_GOAL_TOL = 0.005        # m
DEFAULT_KS = 1.0                # 1/s, schedule keeping gain
_TWO_OVER_PI = 2.0 / math.pi


# ---------------------------------------------------------------------------------------------
# Margins
# ---------------------------------------------------------------------------------------------
def r_control(k_f: float, du: float, v: float) -> float:
    """Tube radius ``(1/k_f) tan((pi/2) du / v)``; ``inf`` if ``du >= v`` (no tube exists)."""
    if k_f <= 0 or v <= 0:
        raise ValueError(f"k_f and v must be positive (k_f={k_f}, v={v})")
    du = abs(du)
    if du >= v:
        return math.inf
    return math.tan(0.5 * math.pi * du / v) / k_f


def max_safe_disturbance(k_f: float, v: float, radius: float, safety_radius: float) -> float:
    """Largest ``Du`` with ``radius + r_control(k_f, Du, v) <= safety_radius`` (0 if none)."""
    if k_f <= 0 or v <= 0:
        raise ValueError(f"k_f and v must be positive (k_f={k_f}, v={v})")
    margin = safety_radius - radius
    if margin <= 0:
        return 0.0
    return _TWO_OVER_PI * v * math.atan(k_f * margin)


def gain_for_margin(du: float, v: float, radius: float, safety_radius: float) -> float:
    """Smallest gain ``k_f`` with ``radius + r_control(k_f, du, v) <= safety_radius``."""
    margin = safety_radius - radius
    if abs(du) >= v or margin <= 0:
        return math.inf
    return math.tan(0.5 * math.pi * abs(du) / v) / margin


def min_speed_for_margin(k_f: float, du: float, radius: float, safety_radius: float) -> float:
    """Slowest speed ``v`` with ``radius + r_control(k_f, du, v) <= safety_radius``."""
    margin = safety_radius - radius
    if margin <= 0:
        return math.inf
    return 0.5 * math.pi * abs(du) / math.atan(k_f * margin)


def check_margin(k_f: float, du: float, v: float, radius: float, safety_radius: float,
                 robot: str = "robot", lookahead: float = 0.0, lag: float = 0.0) -> str | None:
    """None if ``radius + lookahead + lag + r_control(k_f, du, v) <= safety_radius``, else a
    message.

    ``lookahead = 0`` is the paper's margin (the reference point is what the theory bounds);
    pass the look-ahead ``d`` to also cover the body centre being up to ``d`` from that point,
    and ``lag`` (m) for how far along its path a robot may be from the common plan time
    (common.clock).
    """
    body = radius + lookahead + lag
    rc = r_control(k_f, du, v)
    needed = body + rc
    if needed <= safety_radius + 1e-12:
        return None
    safe_du = max_safe_disturbance(k_f, v, body, safety_radius)
    what = (f"radius {radius:g}" + (f" + look-ahead {lookahead:g}" if lookahead else "")
            + (f" + clock lag {lag:.4f}" if lag else ""))
    rc_txt = "inf (Du >= v: no tube exists)" if math.isinf(rc) else f"{rc:.4f}"
    msg = (f"robot {robot!r}: safety radius {safety_radius:g} m is too small for the tracking "
           f"tube: needs {what} + r_control {rc_txt} = "
           f"{needed:.4f} m (k_f={k_f:g}/m, Du={du:g} m/s, v={v:g} m/s), available "
           f"{safety_radius:g} m")
    if safe_du > 0:
        # rounded towards safety: the printed Du fits, the printed gain suffices
        msg += f"; a disturbance up to Du={math.floor(safe_du * 1e5) / 1e5:.5f} m/s would be safe"
        k_need = gain_for_margin(du, v, body, safety_radius)
        if math.isfinite(k_need):
            msg += f", or a gain k_f >= {math.ceil(k_need * 100) / 100:g}/m"
    else:
        msg += "; no disturbance is safe (safety radius does not exceed the body)"
    return msg


# ---------------------------------------------------------------------------------------------
# Sampled path
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Nearest:
    """Nearest point of a :class:`SampledPath` to a query position."""
    index: int          # segment index (also the hint for the next query)
    frac: float         # position along the segment, 0..1
    point: np.ndarray   # (2,)
    tangent: np.ndarray  # (2,) unit
    s: float            # arc length of the point
    distance: float


class SampledPath:
    """A planar polyline with arc lengths and a windowed nearest-point search.

    ``points`` (M, 2); ``s`` (M,) cumulative arc length (computed if omitted; if given it is used
    as the path parameter, e.g. the NURBS' own arc length).  Consecutive points closer than
    ``min_spacing`` are merged (the uniform-knot NURBS clusters samples at its ends).  A single
    point (or a zero-length path) is a valid degenerate path: nearest point is that point and the
    tangent is ``(cos heading, sin heading)``.

    Tangents are defined at the vertices (3-point estimate, second order for uneven spacing) and
    interpolated along each segment, so the field has no jumps at the vertices.
    """

    def __init__(self, points: Any, s: Any = None, *, min_spacing: float = 1e-9,
                 heading: float | None = None, jump_tol: float = 0.01, window: int = 3):
        pts = np.asarray(points, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) == 0:
            raise ValueError(f"points must have shape (M, 2), got {pts.shape}")
        if not np.all(np.isfinite(pts)):
            raise ValueError("points must be finite")
        s_in = None if s is None else np.asarray(s, dtype=float)
        if s_in is not None and s_in.shape != (len(pts),):
            raise ValueError(f"s must have shape ({len(pts)},), got {s_in.shape}")
        # merge near-duplicates
        keep = [0]
        for i in range(1, len(pts)):
            if math.hypot(*(pts[i] - pts[keep[-1]])) > min_spacing:
                keep.append(i)
        if len(keep) > 1 and keep[-1] != len(pts) - 1:
            keep[-1] = len(pts) - 1  # keep the exact end point
        pts = pts[keep]
        seg = np.diff(pts, axis=0)
        seglen = np.hypot(seg[:, 0], seg[:, 1])
        if s_in is None:
            s_arr = np.concatenate([[0.0], np.cumsum(seglen)])
        else:
            s_arr = s_in[keep] - s_in[0]
            if np.any(np.diff(s_arr) < 0):
                raise ValueError("arc lengths must be non-decreasing")
        self.degenerate = len(pts) < 2
        if self.degenerate:
            pts = np.vstack([pts, pts])
            seg = np.zeros((1, 2))
            seglen = np.zeros(1)
            s_arr = np.zeros(2)
        self.points = pts
        self.s = s_arr
        self.length = float(s_arr[-1])
        self.jump_tol = float(jump_tol)
        self.window = int(window)
        # vertex tangents
        n = len(pts)
        if self.degenerate:
            h = 0.0 if heading is None else float(heading)
            tang = np.tile([math.cos(h), math.sin(h)], (n, 1))
        else:
            udir = seg / seglen[:, None]
            tang = np.empty((n, 2))
            tang[0] = udir[0]
            tang[-1] = udir[-1]
            if n > 2:
                # derivative estimate at an uneven vertex: weight each side's direction by the
                # *other* side's length
                t = udir[:-1] * seglen[1:, None] + udir[1:] * seglen[:-1, None]
                nrm = np.hypot(t[:, 0], t[:, 1])
                bad = nrm < 1e-15
                t[bad] = udir[1:][bad]
                nrm[bad] = 1.0
                tang[1:-1] = t / nrm[:, None]
        self.tangents = tang
        self._seg = seg
        self._len2 = seglen ** 2
        # python lists for the scalar inner loop
        self._x = pts[:, 0].tolist()
        self._y = pts[:, 1].tolist()
        self._dx = seg[:, 0].tolist()
        self._dy = seg[:, 1].tolist()
        self._l2 = self._len2.tolist()
        # contiguous float64 copies for the compiled descent
        self._xa = np.ascontiguousarray(pts[:-1, 0])
        self._ya = np.ascontiguousarray(pts[:-1, 1])
        self._dxa = np.ascontiguousarray(seg[:, 0])
        self._dya = np.ascontiguousarray(seg[:, 1])
        self._tx = tang[:, 0].tolist()
        self._ty = tang[:, 1].tolist()
        self._sl = s_arr.tolist()
        self.nseg = len(seg)

    # -- construction helpers -------------------------------------------------------------
    @property
    def start(self) -> np.ndarray:
        return self.points[0].copy()

    @property
    def goal(self) -> np.ndarray:
        return self.points[-1].copy()

    @property
    def start_heading(self) -> float:
        t = self.tangents[0]
        return math.atan2(t[1], t[0])

    @property
    def end_tangent(self) -> np.ndarray:
        return self.tangents[-1].copy()

    def extended(self, length: float, step: float = 0.005) -> "SampledPath":
        """This path continued straight along its final tangent by ``length`` metres."""
        if length <= 0:
            return self
        k = max(1, int(math.ceil(length / step)))
        ts = np.linspace(length / k, length, k)
        extra = self.points[-1] + ts[:, None] * self.tangents[-1][None, :]
        pts = np.vstack([self.points, extra])
        s = np.concatenate([self.s, self.length + ts])
        return SampledPath(pts, s, heading=self.start_heading, jump_tol=self.jump_tol,
                           window=self.window)

    # -- queries ----------------------------------------------------------------------------
    def point_at(self, s: float | np.ndarray) -> np.ndarray:
        """Point(s) at arc length ``s`` (clamped to [0, L])."""
        s = np.clip(np.asarray(s, dtype=float), 0.0, self.length)
        x = np.interp(s, self.s, self.points[:, 0])
        y = np.interp(s, self.s, self.points[:, 1])
        return np.stack([x, y], axis=-1)

    def tangent_at(self, s: float) -> np.ndarray:
        """Unit tangent at arc length ``s``."""
        s = min(max(float(s), 0.0), self.length)
        i = int(np.searchsorted(self.s, s, side="right")) - 1
        i = min(max(i, 0), self.nseg - 1)
        ds = self.s[i + 1] - self.s[i]
        f = 0.0 if ds <= 0 else (s - self.s[i]) / ds
        return self._tangent(i, f)

    def _tangent(self, i: int, f: float) -> np.ndarray:
        tx, ty = self._tangent_xy(i, f)
        return np.array([tx, ty])

    def _tangent_xy(self, i: int, f: float) -> tuple[float, float]:
        tx = (1.0 - f) * self._tx[i] + f * self._tx[i + 1]
        ty = (1.0 - f) * self._ty[i] + f * self._ty[i + 1]
        n = math.hypot(tx, ty)
        if n < 1e-9:  # cusp: use the segment direction
            tx, ty = self._dx[i], self._dy[i]
            n = math.hypot(tx, ty)
            if n < 1e-15:
                return self._tx[i], self._ty[i]
        return tx / n, ty / n

    def _search_range(self, px: float, py: float, lo: int, hi: int) -> tuple[int, float, float]:
        """Vectorised nearest over segments lo..hi-1: (index, fraction, squared distance)."""
        p0 = self.points[lo:hi]
        sg = self._seg[lo:hi]
        l2 = self._len2[lo:hi]
        rel = np.array([px, py]) - p0
        with np.errstate(invalid="ignore", divide="ignore"):
            f = np.where(l2 > 0, (rel * sg).sum(axis=1) / np.where(l2 > 0, l2, 1.0), 0.0)
        f = np.clip(f, 0.0, 1.0)
        e = p0 + f[:, None] * sg - np.array([px, py])
        d2 = (e * e).sum(axis=1)
        k = int(np.argmin(d2))
        return lo + k, float(f[k]), float(d2[k])

    def _nearest_raw(self, px: float, py: float, hint: int | None,
                     prev_distance: float | None) -> tuple[int, float, float]:
        nseg = self.nseg
        if hint is None:
            return self._search_range(px, py, 0, nseg)
        i = min(max(int(hint), 0), nseg - 1)
        w = self.window
        # local descent: move while a segment within the window is strictly closer
        i, f, d2 = descend(self._xa, self._ya, self._dxa, self._dya, self._len2, px, py, i, w)
        i, f, d2 = int(i), float(f), float(d2)
        # jump check: the true distance is 1-Lipschitz; a jump means we sit in a stale local
        # minimum -> widen the window (x4 each time) until consistent, at worst the whole path
        if prev_distance is not None and math.sqrt(d2) > prev_distance + self.jump_tol:
            half = 4 * w + 4
            while True:
                lo, hi = max(0, i - half), min(nseg, i + half + 1)
                j, fj, dj = self._search_range(px, py, lo, hi)
                if dj < d2:
                    i, f, d2 = j, fj, dj
                if math.sqrt(d2) <= prev_distance + self.jump_tol or (lo == 0 and hi == nseg):
                    break
                half *= 4
        return i, f, d2

    def nearest(self, position: Sequence[float], hint: int | None = None,
                prev_distance: float | None = None) -> Nearest:
        """Nearest path point to ``position``.

        With ``hint`` (the previous segment index) the search is local: a descent through a
        window of +-``window`` segments around the hint (O(1) per call for a robot that moves
        less than a few samples per step).  If the distance then exceeds ``prev_distance +
        jump_tol`` (impossible for a continuously moving point, so the local minimum is stale)
        the window is widened until the result is consistent or covers the whole path.  Without a
        hint the whole path is searched.
        """
        px, py = float(position[0]), float(position[1])
        i, f, d2 = self._nearest_raw(px, py, hint, prev_distance)
        cx = self._x[i] + f * self._dx[i]
        cy = self._y[i] + f * self._dy[i]
        s = self._sl[i] + f * (self._sl[i + 1] - self._sl[i])
        return Nearest(i, f, np.array([cx, cy]), self._tangent(i, f), s, math.sqrt(d2))


# ---------------------------------------------------------------------------------------------
# Vector field
# ---------------------------------------------------------------------------------------------
def _field(path: SampledPath, px: float, py: float, hint: int | None,
           prev_distance: float | None, k_f: float, v: float, brake: float):
    """Scalar core. Returns (ux, uy, i, f, D, s, cx, cy, nx, ny, tx, ty)."""
    i, f, d2 = path._nearest_raw(px, py, hint, prev_distance)
    cx = path._x[i] + f * path._dx[i]
    cy = path._y[i] + f * path._dy[i]
    s = path._sl[i] + f * (path._sl[i + 1] - path._sl[i])
    tx, ty = path._tangent_xy(i, f)
    D = math.sqrt(d2)
    if D > 1e-12:
        nx = (cx - px) / D
        ny = (cy - py) / D
    else:
        nx = ny = 0.0
    G = _TWO_OVER_PI * math.atan(k_f * D)
    H = math.sqrt(max(0.0, 1.0 - G * G))
    r = path.length - s
    if path.degenerate or r <= 0.0:
        sigma = 0.0
    elif r >= brake:
        sigma = 1.0
    else:
        sigma = math.sqrt(r / brake)
    ux = v * (G * nx + sigma * H * tx)
    uy = v * (G * ny + sigma * H * ty)
    return ux, uy, i, f, D, s, cx, cy, nx, ny, tx, ty


def vector_field(path: SampledPath, position: Sequence[float], hint_index: int | None,
                 k_f: float = DEFAULT_KF, v: float = 0.1,
                 brake_distance: float = DEFAULT_BRAKE_DISTANCE,
                 prev_distance: float | None = None) -> tuple[np.ndarray, int, float]:
    """Robust field ``u = v (G N + sigma H T)`` at ``position``: ``(u (2,), new_hint, D)``.

    ``sigma = 1`` except over the last ``brake_distance`` of arc length, where it falls as
    ``sqrt(remaining / brake_distance)`` to 0 at the end (constant deceleration to a stop at the
    goal); beyond the end only the convergence term ``v G N`` (towards the end point) remains.
    """
    ux, uy, i, _f, D, *_ = _field(path, float(position[0]), float(position[1]), hint_index,
                                  prev_distance, k_f, v, brake_distance)
    return np.array([ux, uy]), i, D


# ---------------------------------------------------------------------------------------------
# Robot models
# ---------------------------------------------------------------------------------------------
@runtime_checkable
class RobotModel(Protocol):
    """A robot driven by a linear and an angular speed command, perturbed by a velocity ``du``."""

    @property
    def pose(self) -> tuple[float, float, float]: ...

    def apply(self, v_cmd: float, w_cmd: float, dt: float, disturbance: Sequence[float]) -> None:
        ...


class Unicycle:
    """``x' = v cos psi + du_x``, ``y' = v sin psi + du_y``, ``psi' = w``, ``|w| <= omega_max``.

    Integrated exactly for inputs held constant over the step (zero-order hold).
    """

    def __init__(self, x: float = 0.0, y: float = 0.0, psi: float = 0.0,
                 omega_max: float = math.inf, v_max: float = math.inf):
        self.x = float(x)
        self.y = float(y)
        self.psi = float(psi)
        self.omega_max = float(omega_max)
        self.v_max = float(v_max)
        self.last_v = 0.0
        self.last_w = 0.0

    @property
    def pose(self) -> tuple[float, float, float]:
        return (self.x, self.y, self.psi)

    def apply(self, v_cmd: float, w_cmd: float, dt: float, disturbance: Sequence[float]) -> None:
        vm, wm = self.v_max, self.omega_max
        v = -vm if v_cmd < -vm else (vm if v_cmd > vm else v_cmd)
        w = -wm if w_cmd < -wm else (wm if w_cmd > wm else w_cmd)
        psi = self.psi
        if abs(w * dt) < 1e-9:
            c, s_ = math.cos(psi + 0.5 * w * dt), math.sin(psi + 0.5 * w * dt)
            self.x += v * c * dt
            self.y += v * s_ * dt
        else:
            p2 = psi + w * dt
            self.x += v / w * (math.sin(p2) - math.sin(psi))
            self.y -= v / w * (math.cos(p2) - math.cos(psi))
        self.x += disturbance[0] * dt
        self.y += disturbance[1] * dt
        p = psi + w * dt
        if p > math.pi or p <= -math.pi:
            p = (p + math.pi) % (2.0 * math.pi) - math.pi
        self.psi = p
        self.last_v = v
        self.last_w = w


# ---------------------------------------------------------------------------------------------
# Disturbances
# ---------------------------------------------------------------------------------------------
@dataclass
class DisturbanceContext:
    """What a disturbance model may look at (all at the start of the step)."""
    t: float
    dt: float
    position: tuple[float, float]      # body centre
    reference: tuple[float, float]     # reference point q
    nearest: tuple[float, float]       # p*, nearest path point to q
    normal: tuple[float, float]        # N, unit from q towards p* (0 when on the path)
    tangent: tuple[float, float]       # T at p*
    distance: float                    # D


class Disturbance(Protocol):
    du: float  # bound on |du|

    def __call__(self, ctx: DisturbanceContext) -> tuple[float, float]: ...


class NoDisturbance:
    du = 0.0

    def __call__(self, ctx: DisturbanceContext) -> tuple[float, float]:
        return (0.0, 0.0)


class RandomDisturbance:
    """Bounded random velocity disturbance, ``|du| <= Du``.

    Key values are drawn every ``hold`` seconds (key ``k`` at ``t = k hold``), uniformly in the
    disk of radius ``Du`` (``mode="disk"``) or on its circle (``mode="circle"``: magnitude always
    ``Du``, random direction).  ``smooth=False``: piecewise constant (key ``k`` held over
    ``[k hold, (k+1) hold)``); ``smooth=True``: linear interpolation between consecutive keys (still
    ``|du| <= Du``: the disk is convex).  Deterministic for a given ``rng`` (a
    ``numpy.random.Generator`` or a seed) and independent of ``dt``.
    """

    def __init__(self, du: float, rng: Any = None, hold: float = 0.5, smooth: bool = False,
                 mode: str = "disk"):
        if du < 0 or hold <= 0:
            raise ValueError("du must be >= 0 and hold > 0")
        if mode not in ("disk", "circle"):
            raise ValueError("mode must be 'disk' or 'circle'")
        self.du = float(du)
        self.hold = float(hold)
        self.smooth = bool(smooth)
        self.mode = mode
        self.rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
        self._keys: list[tuple[float, float]] = []

    def _key(self, k: int) -> tuple[float, float]:
        while len(self._keys) <= k:
            ang = float(self.rng.uniform(0.0, 2.0 * math.pi))
            mag = self.du * (math.sqrt(float(self.rng.uniform())) if self.mode == "disk" else 1.0)
            self._keys.append((mag * math.cos(ang), mag * math.sin(ang)))
        return self._keys[k]

    def at(self, t: float) -> tuple[float, float]:
        x = max(t, 0.0) / self.hold
        k = int(math.floor(x))
        a = self._key(k)
        if not self.smooth:
            return a
        b = self._key(k + 1)
        f = x - k
        return ((1 - f) * a[0] + f * b[0], (1 - f) * a[1] + f * b[1])

    def __call__(self, ctx: DisturbanceContext) -> tuple[float, float]:
        return self.at(ctx.t)


class WorstCaseDisturbance:
    """Always pushes the reference point straight away from the path: ``du = -Du N``.

    This is the disturbance that makes ``D' = -v G + Du`` exactly, so ``D`` creeps up to the tube
    radius ``r_control``.  On the path (``D = 0``) it pushes towards the side it pushed last
    (initially ``side``: +1 left of the tangent, -1 right).
    """

    def __init__(self, du: float, side: int = 1):
        self.du = float(du)
        self._side = 1.0 if side >= 0 else -1.0

    def __call__(self, ctx: DisturbanceContext) -> tuple[float, float]:
        nx, ny = ctx.normal
        tx, ty = ctx.tangent
        if ctx.distance > 1e-9:
            self._side = 1.0 if (-tx * ny + ty * nx) >= 0 else -1.0  # side of q: -N vs left
            return (-self.du * nx, -self.du * ny)
        return (-ty * self.du * self._side, tx * self.du * self._side)


class ConstantDisturbance:
    """A constant world-frame velocity ``(du_x, du_y)``."""

    def __init__(self, vector: Sequence[float]):
        self.vector = (float(vector[0]), float(vector[1]))
        self.du = math.hypot(*self.vector)

    def __call__(self, ctx: DisturbanceContext) -> tuple[float, float]:
        return self.vector


class PathFrameDisturbance:
    """Constant in the path frame: ``along`` along ``T`` (+ pushes forward) and ``outward``
    along ``-N`` (away from the path; on it, towards ``side`` as in :class:`WorstCaseDisturbance`).
    """

    def __init__(self, along: float = 0.0, outward: float = 0.0, side: int = 1):
        self.along = float(along)
        self.outward = float(outward)
        self.du = math.hypot(self.along, self.outward)
        self._wc = WorstCaseDisturbance(self.outward, side)

    def __call__(self, ctx: DisturbanceContext) -> tuple[float, float]:
        ox, oy = self._wc(ctx) if self.outward else (0.0, 0.0)
        return (self.along * ctx.tangent[0] + ox, self.along * ctx.tangent[1] + oy)


# ---------------------------------------------------------------------------------------------
# Tracker
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Observation:
    """State of one tracker at time ``t`` (before the step from ``t``)."""
    t: float
    pose: tuple[float, float, float]
    reference: tuple[float, float]
    dev_ref: float       # distance of the reference point to the (extended) reference path
    dev_body: float      # distance of the body centre to the planned path
    s_body: float        # arc length of the body centre's nearest point on the planned path
    s_plan: float        # planned arc length at the plan time (min(v t, L) without a clock)
    parked: bool
    v_now: float         # speed scale used by the field for the step from t
    saturated: bool = False  # |w_cmd| > omega_max for the step from t
    held: bool = False   # zero command for the step from t (the clock, or before departure)


class PathTracker:
    """One robot following one planned path with the robust vector field.

    ``path``: a :class:`SampledPath` or points (M, 2) (then ``s`` may give the arc lengths).
    The robot (``model``, default a :class:`Unicycle` with ``omega_max``) starts with its centre at
    the path start, heading along the start tangent (or ``start_pose``).  See the module docstring
    for the reference point, the path end, parking and schedule keeping.
    """

    def __init__(self, path: SampledPath | Any, v: float, *, k_f: float = DEFAULT_KF,
                 d: float = DEFAULT_LOOKAHEAD, omega_max: float = 0.8,
                 model: RobotModel | None = None, disturbance: Disturbance | None = None,
                 s: Any = None, radius: float = 0.055, safety_radius: float | None = None,
                 name: str | None = None, schedule_keeping: bool = False,
                 v_min: float | None = None, v_max: float | None = None, k_s: float = DEFAULT_KS,
                 brake_distance: float = DEFAULT_BRAKE_DISTANCE,
                 goal_tol: float = DEFAULT_GOAL_TOL, park: bool = True,
                 park_radius: float | None = None,
                 start_pose: Sequence[float] | None = None, departure: float = 0.0):
        if v <= 0 or k_f <= 0 or d <= 0:
            raise ValueError(f"v, k_f and d must be positive (v={v}, k_f={k_f}, d={d})")
        self.path = path if isinstance(path, SampledPath) else SampledPath(path, s)
        self.ref_path = self.path.extended(d)
        self.v = float(v)
        self.k_f = float(k_f)
        self.d = float(d)
        self.omega_max = float(omega_max)
        self.disturbance = disturbance if disturbance is not None else NoDisturbance()
        self.radius = float(radius)
        self.safety_radius = safety_radius
        self.name = name
        self.schedule_keeping = bool(schedule_keeping)
        du = float(getattr(self.disturbance, "du", 0.0))
        if v_min is None:
            v_min = 0.5 * self.v
            if safety_radius is not None and du > 0:
                v_min = max(v_min, min(self.v, min_speed_for_margin(k_f, du, radius,
                                                                    safety_radius)))
        self.v_min = float(v_min)
        self.v_max = float(self.v if v_max is None else v_max)
        if self.v_min > self.v_max:
            raise ValueError(f"v_min {self.v_min} > v_max {self.v_max}")
        self.k_s = float(k_s)
        self.brake = float(brake_distance)
        self.goal_tol = float(goal_tol)
        self.park = bool(park)
        if model is None:
            if start_pose is None:
                x0, y0 = self.path.points[0]
                psi0 = self.path.start_heading
            else:
                x0, y0, psi0 = start_pose
            model = Unicycle(x0, y0, psi0, omega_max=self.omega_max)
        self.model = model
        self.departure = float(departure)   # plan time at which the robot leaves its start
        self.planned_time = self.departure + self.path.length / self.v
        self.parked = False
        self.saturated_steps = 0
        self.steps = 0
        self._hint_ref = 0
        self._hint_body = 0
        self._prev_ref: float | None = None
        self._goal_ref = (float(self.ref_path.points[-1, 0]), float(self.ref_path.points[-1, 1]))
        self.last: Observation | None = None
        self.last_command: tuple[float, float, float] = (0.0, 0.0, 0.0)  # (t, v, w) sent last
        self.park_radius = (self.goal_tol + self.tube_radius if park_radius is None
                            else float(park_radius))

    def _body_nearest(self, x: float, y: float) -> tuple[int, float, float]:
        # The body centre is within d of the reference point, so its nearest point is a short
        # descent from the reference point's (the two paths share indices up to the goal).  This
        # keeps the two searches on the same branch of the path.
        hint = min(self._hint_ref, self.path.nseg - 1)
        ib, fb, d2b = self.path._nearest_raw(x, y, hint, None)
        self._hint_body = ib
        return ib, fb, d2b

    def _check_park(self, qx: float, qy: float, s_ref: float) -> None:
        if (self.park and not self.parked and s_ref >= self.ref_path.length - self.goal_tol
                and math.hypot(qx - self._goal_ref[0], qy - self._goal_ref[1])
                <= self.park_radius):
            self.parked = True

    @property
    def tube_radius(self) -> float:
        """``r_control`` at the slowest speed the field may use (``v``, or ``v_min`` with
        schedule keeping) and the disturbance bound."""
        du = float(getattr(self.disturbance, "du", 0.0))
        vv = min(self.v, self.v_min) if self.schedule_keeping else self.v
        return r_control(self.k_f, du, vv)

    def s_plan(self, plan_time: float) -> float:
        """Planned arc length at plan time ``plan_time`` (at the start until the departure)."""
        return min(max(self.v * (plan_time - self.departure), 0.0), self.path.length)

    def progress(self) -> float:
        """The plan time the robot's position corresponds to: departure + s_body / v (``inf``
        once parked: the plan keeps it at its goal for every later plan time)."""
        if self.parked:
            return math.inf
        x, y, _psi = self.model.pose
        ib, fb, _d2 = self._body_nearest(x, y)
        sl = self.path._sl
        return self.departure + (sl[ib] + fb * (sl[ib + 1] - sl[ib])) / self.v

    def _hold(self, t, dt, pose, q, dev_ref, dev_body, s_body, s_plan):
        """Zero command for one step; stopped wheels do not drift (no disturbance)."""
        self.last = Observation(t, pose, q, dev_ref, dev_body, s_body, s_plan, self.parked,
                                0.0, False, True)
        self.last_command = (t, 0.0, 0.0)
        self.model.apply(0.0, 0.0, dt, (0.0, 0.0))
        return self.model.pose

    def step(self, t: float, dt: float, plan_time: float | None = None,
             hold: bool = False) -> tuple[float, float, float]:
        """Observe at ``t``, command, advance the model by ``dt``; returns the new pose.

        ``plan_time`` (default ``t``) is where the plan stands (the shared clock); ``hold``
        commands zero speeds for this step (the clock holds the robot); before its departure
        the robot holds too."""
        plan_time = t if plan_time is None else plan_time
        x, y, psi = self.model.pose
        c, sn = math.cos(psi), math.sin(psi)
        d = self.d
        qx, qy = x + d * c, y + d * sn
        # body centre on the planned path (metrics, schedule keeping)
        ib, fb, d2b = self._body_nearest(x, y)
        dev_body = math.sqrt(d2b)
        sl = self.path._sl
        s_body = sl[ib] + fb * (sl[ib + 1] - sl[ib])
        s_plan = self.s_plan(plan_time)
        if hold or plan_time < self.departure:
            self.steps += 1
            ir, fr, d2r = self.ref_path._nearest_raw(qx, qy, self._hint_ref, self._prev_ref)
            self._hint_ref, self._prev_ref = ir, math.sqrt(d2r)
            return self._hold(t, dt, (x, y, psi), (qx, qy), math.sqrt(d2r), dev_body, s_body,
                              s_plan)
        if self.schedule_keeping:
            v_now = self.v + self.k_s * (s_plan - s_body)
            v_now = self.v_min if v_now < self.v_min else (self.v_max if v_now > self.v_max
                                                            else v_now)
        else:
            v_now = self.v
        (ux, uy, i, _f, D, s_ref, cx, cy, nx, ny, tx, ty) = _field(
            self.ref_path, qx, qy, self._hint_ref, self._prev_ref, self.k_f, v_now, self.brake)
        self._hint_ref = i
        self._prev_ref = D
        self._check_park(qx, qy, s_ref)
        self.steps += 1
        if self.parked:
            self.last = Observation(t, (x, y, psi), (qx, qy), D, dev_body, s_body, s_plan,
                                    True, v_now, False)
            self.last_command = (t, 0.0, 0.0)
            self.model.apply(0.0, 0.0, dt, (0.0, 0.0))
            return self.model.pose
        v_cmd = c * ux + sn * uy
        w_cmd = (-sn * ux + c * uy) / d
        sat = abs(w_cmd) > self.omega_max
        if sat:
            self.saturated_steps += 1
            w_cmd = self.omega_max if w_cmd > 0 else -self.omega_max
        self.last = Observation(t, (x, y, psi), (qx, qy), D, dev_body, s_body, s_plan,
                                False, v_now, sat)
        du = self.disturbance(DisturbanceContext(t, dt, (x, y), (qx, qy), (cx, cy), (nx, ny),
                                                 (tx, ty), D))
        self.last_command = (t, v_cmd, w_cmd)
        self.model.apply(v_cmd, w_cmd, dt, du)
        return self.model.pose

    def observe(self, t: float, plan_time: float | None = None) -> Observation:
        """Observation at ``t`` without moving (used for the last instant of a simulation)."""
        plan_time = t if plan_time is None else plan_time
        x, y, psi = self.model.pose
        qx, qy = x + self.d * math.cos(psi), y + self.d * math.sin(psi)
        ib, fb, d2b = self._body_nearest(x, y)
        i, f, d2 = self.ref_path._nearest_raw(qx, qy, self._hint_ref, self._prev_ref)
        sl = self.path._sl
        s_body = sl[ib] + fb * (sl[ib + 1] - sl[ib])
        rl = self.ref_path._sl
        self._check_park(qx, qy, rl[i] + f * (rl[i + 1] - rl[i]))
        v_now = self.last.v_now if self.last is not None else self.v
        return Observation(t, (x, y, psi), (qx, qy), math.sqrt(d2), math.sqrt(d2b), s_body,
                           self.s_plan(plan_time), self.parked, v_now)


# ---------------------------------------------------------------------------------------------
# Simulation
# ---------------------------------------------------------------------------------------------
class ExecutionStop(RuntimeError):
    """Every robot must stop now: ``fault`` says which robot caused it and why."""

    def __init__(self, robot: str | None, reason: str):
        super().__init__(reason)
        self.fault = {"robot": robot, "reason": reason}


@dataclass
class Execution:
    """Recorded lockstep execution of several trackers.

    Arrays are indexed ``[robot, time]``.  ``dev_ref``: reference point to the reference path
    (what the tube bound ``r_control`` applies to); ``dev_body``: body centre to the planned path.
    """
    names: list[str]
    times: np.ndarray          # (T,)
    poses: np.ndarray          # (N, T, 3) body centre x, y, heading
    references: np.ndarray     # (N, T, 2) reference points
    dev_ref: np.ndarray        # (N, T)
    dev_body: np.ndarray       # (N, T)
    s_actual: np.ndarray       # (N, T) arc length of the body centre's nearest path point
    s_plan: np.ndarray         # (N, T)
    v_now: np.ndarray          # (N, T)
    parked: np.ndarray         # (N, T) bool
    saturated: np.ndarray      # (N, T) bool: turn rate clipped for the step from that instant
    radii: np.ndarray          # (N,)
    planned_time: np.ndarray   # (N,)
    tube_radius: np.ndarray    # (N,) r_control of each tracker
    saturated_fraction: np.ndarray  # (N,) share of steps with |w_cmd| > omega_max
    plan_time: np.ndarray | None = None   # (N, T) the clock s each tracker followed (None: s = t)
    held: np.ndarray | None = None        # (N, T) bool: zero command for the step from that instant
    progress: np.ndarray | None = None    # (N, T) plan time of each position (inf parked; nan: no clock)
    fault: dict | None = None             # why the execution stopped early (None: it did not)
    _sep: tuple | None = field(default=None, repr=False)

    def __post_init__(self):
        if self.plan_time is None:
            self.plan_time = np.tile(self.times, (self.n, 1))
        if self.held is None:
            self.held = np.zeros(self.poses.shape[:2], dtype=bool)
        if self.progress is None:
            self.progress = np.full(self.poses.shape[:2], np.nan)

    def progress_spread(self) -> float:
        """Largest plan-time gap between two robots' positions over the run (nan without a
        clock). A robot at its start is where the plan has it for any plan time up to its
        progress, a parked one for any after its planned arrival: the gap is taken between those
        intervals."""
        if self.n < 2 or np.isnan(self.progress).all():
            return 0.0 if self.n < 2 else float("nan")
        p = self.progress
        at_start = self.s_actual <= 1e-9
        # a parked robot stands where the plan has it from the progress it parked at
        last_finite = np.where(np.isfinite(p), p, -np.inf)
        np.maximum.accumulate(last_finite, axis=1, out=last_finite)
        lo = np.where(at_start, 0.0, np.where(np.isinf(p), last_finite, p))
        hi = np.where(np.isinf(p), np.inf, p)
        gap = 0.0
        for i in range(self.n):
            for j in range(i + 1, self.n):
                g = np.maximum(np.maximum(lo[j] - hi[i], lo[i] - hi[j]), 0.0)
                gap = max(gap, float(np.nanmax(g)))
        return gap

    @property
    def n(self) -> int:
        return len(self.names)

    def max_deviation_ref(self, t_from: float = 0.0) -> np.ndarray:
        m = self.times >= t_from
        return self.dev_ref[:, m].max(axis=1) if m.any() else np.zeros(self.n)

    def max_deviation_body(self, t_from: float = 0.0) -> np.ndarray:
        m = self.times >= t_from
        return self.dev_body[:, m].max(axis=1) if m.any() else np.zeros(self.n)

    @property
    def arrival_time(self) -> np.ndarray:
        """First time each robot was parked at its goal (within goal_tol, stopped); nan if never."""
        out = np.full(self.n, np.nan)
        for i in range(self.n):
            k = np.flatnonzero(self.parked[i])
            if len(k):
                out[i] = self.times[k[0]]
        return out

    @property
    def arrival_error(self) -> np.ndarray:
        return self.arrival_time - self.planned_time

    @property
    def timing_drift(self) -> np.ndarray:
        """Per robot max |s_actual - s_plan| (metres of along-track error)."""
        return np.abs(self.s_actual - self.s_plan).max(axis=1)

    def _separations(self):
        if self._sep is None:
            n = self.n
            xy = self.poses[:, :, :2]
            best = (math.inf, None, None)
            events = []
            instants = 0
            per_t = np.full(len(self.times), np.inf)
            for i in range(n):
                for j in range(i + 1, n):
                    dist = np.hypot(*(xy[i] - xy[j]).T)
                    np.minimum(per_t, dist, out=per_t)
                    k = int(np.argmin(dist))
                    if dist[k] < best[0]:
                        best = (float(dist[k]), (i, j), float(self.times[k]))
                    hit = dist < self.radii[i] + self.radii[j]
                    if hit.any():
                        instants += int(hit.sum())
                        edges = np.flatnonzero(np.diff(np.concatenate([[0], hit.astype(int),
                                                                       [0]])))
                        for a, b in zip(edges[::2], edges[1::2]):
                            events.append({
                                "robots": (self.names[i], self.names[j]), "pair": (i, j),
                                "t_start": float(self.times[a]), "t_end": float(self.times[b - 1]),
                                "instants": int(b - a),
                                "min_distance_m": float(dist[a:b].min()),
                            })
            self._sep = (best, events, instants, per_t)
        return self._sep

    @property
    def min_separation(self) -> float:
        """Smallest body-centre distance between any two robots over the run (inf if N < 2)."""
        return self._separations()[0][0]

    @property
    def min_separation_pair(self) -> tuple[int, int] | None:
        return self._separations()[0][1]

    @property
    def min_separation_time(self) -> float | None:
        return self._separations()[0][2]

    @property
    def separation(self) -> np.ndarray:
        """(T,) smallest pairwise body-centre distance at each instant."""
        return self._separations()[3]

    @property
    def collisions(self) -> list[dict]:
        """Contiguous intervals where two centres were closer than r_i + r_j."""
        return self._separations()[1]

    @property
    def collision_instants(self) -> int:
        """Number of (pair, instant) samples in collision."""
        return self._separations()[2]

    def summary(self) -> dict:
        """JSON-friendly metrics (the report's ``execution`` block)."""
        at = self.arrival_time
        dr, db, drift = self.max_deviation_ref(), self.max_deviation_body(), self.timing_drift
        ms = self.min_separation
        return {
            "min_separation_m": None if math.isinf(ms) else ms,
            "collisions": len(self.collisions),
            "collision_instants": self.collision_instants,
            "collision_events": [{k: (list(v) if isinstance(v, tuple) else v)
                                  for k, v in e.items()} for e in self.collisions],
            "dt_s": float(self.times[1] - self.times[0]) if len(self.times) > 1 else None,
            "robots": [{
                "id": self.names[i],
                "max_tube_deviation_m": float(dr[i]),
                "max_body_deviation_m": float(db[i]),
                "tube_radius_m": float(self.tube_radius[i]),
                "arrival_time_s": None if np.isnan(at[i]) else float(at[i]),
                "planned_time_s": float(self.planned_time[i]),
                "timing_drift_m": float(drift[i]),
                "saturated_fraction": float(self.saturated_fraction[i]),
            } for i in range(self.n)],
        }


def simulate(trackers: Sequence[PathTracker], dt: float = DEFAULT_DT,
             t_max: float | None = None,
             on_step: Callable[[int, float, np.ndarray], None] | None = None,
             clock: "Callable[[int, float, list], tuple[float, list[float]]] | None" = None
             ) -> Execution:
    """Run all trackers in lockstep from t = 0 to ``t_max`` (default: the longest planned time
    plus 5 s) with step ``dt``, recording every instant ``k dt``.

    ``clock(k, t, trackers) -> (s, progress)`` gives the plan time of step ``k`` and every
    robot's progress (common.clock); a robot moves in that step only if its progress is below s.
    It may raise :class:`ExecutionStop`: every robot then holds, the instant is recorded and
    the execution ends there with ``fault`` set.  Without a clock s = t and nobody is held.

    ``on_step(k, t, poses)`` runs after every recorded instant (poses (N, 3)): a tracker process
    paces real time and streams poses there."""
    if dt <= 0:
        raise ValueError("dt must be positive")
    trackers = list(trackers)
    n = len(trackers)
    if t_max is None:
        t_max = max((tr.planned_time for tr in trackers), default=0.0) + 5.0
    K = int(math.ceil(t_max / dt - 1e-9))
    times = np.round(np.arange(K + 1) * dt, 12)
    poses = np.zeros((n, K + 1, 3))
    refs = np.zeros((n, K + 1, 2))
    rec = np.zeros((n, K + 1, 7))  # dev_ref, dev_body, s_body, s_plan, v_now, plan time, progress
    rec[:, :, 6] = np.nan
    parked = np.zeros((n, K + 1), dtype=bool)
    saturated = np.zeros((n, K + 1), dtype=bool)
    held = np.zeros((n, K + 1), dtype=bool)
    fault = None
    last = K
    s_last = 0.0
    for k in range(K + 1):
        t = k * dt
        s = t if clock is None else s_last
        progress = None
        stop = k == K
        if clock is not None:
            try:
                s, progress = clock(k, t, trackers)
                s_last = s
            except ExecutionStop as exc:
                fault = dict(exc.fault, t=t)
                stop = True
        for i, tr in enumerate(trackers):
            if not stop:
                tr.step(t, dt, plan_time=s, hold=clock is not None and not progress[i] < s)
                o = tr.last
            else:
                o = tr.observe(t, plan_time=s)
                if k and not all(math.isfinite(c) for c in o.pose):
                    # a robot whose pose went bad stands where it was last seen
                    o = Observation(t, tuple(poses[i, k - 1]), tuple(refs[i, k - 1]),
                                    *rec[i, k - 1, :4], o.parked, 0.0, False, True)
            poses[i, k] = o.pose
            refs[i, k] = o.reference
            rec[i, k, :6] = (o.dev_ref, o.dev_body, o.s_body, o.s_plan,
                             0.0 if fault is not None else o.v_now, s)
            if progress is not None:
                rec[i, k, 6] = progress[i]
            parked[i, k] = o.parked
            saturated[i, k] = o.saturated
            held[i, k] = o.held or (stop and fault is not None)
        if on_step is not None:
            on_step(k, t, poses[:, k])
        if stop:
            last = k
            break
    keep = slice(0, last + 1)
    names = [tr.name if tr.name is not None else str(i) for i, tr in enumerate(trackers)]
    return Execution(
        names=names, times=times[keep], poses=poses[:, keep], references=refs[:, keep],
        dev_ref=rec[:, keep, 0], dev_body=rec[:, keep, 1], s_actual=rec[:, keep, 2],
        s_plan=rec[:, keep, 3], v_now=rec[:, keep, 4], parked=parked[:, keep],
        saturated=saturated[:, keep],
        radii=np.array([tr.radius for tr in trackers]),
        planned_time=np.array([tr.planned_time for tr in trackers]),
        tube_radius=np.array([tr.tube_radius for tr in trackers]),
        saturated_fraction=np.array([tr.saturated_steps / max(tr.steps, 1) for tr in trackers]),
        plan_time=rec[:, keep, 5], held=held[:, keep], progress=rec[:, keep, 6], fault=fault,
    )
