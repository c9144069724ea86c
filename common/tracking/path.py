"""A sampled planar path: arc lengths, tangents and a windowed nearest-point search."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from common.tracking.nearest_segment import descend


@dataclass(frozen=True)
class Nearest:
    """Nearest point of a :class:`SampledPath` to a query position."""
    index: int          # segment index (also the hint for the next query)
    frac: float         # position along the segment, 0..1
    point: np.ndarray   # (2,)
    tangent: np.ndarray  # (2,) unit
    s: float            # arc length of the point
    distance: float


def _vertex_tangents(seg: np.ndarray, seglen: np.ndarray) -> np.ndarray:
    """Unit tangents at the vertices of a polyline of segments `seg` (lengths `seglen` > 0)."""
    udir = seg / seglen[:, None]
    tang = np.empty((len(seg) + 1, 2))
    tang[0] = udir[0]
    tang[-1] = udir[-1]
    if len(seg) > 1:
        # derivative estimate at an uneven vertex: weight each side's direction by the *other*
        # side's length
        t = udir[:-1] * seglen[1:, None] + udir[1:] * seglen[:-1, None]
        nrm = np.hypot(t[:, 0], t[:, 1])
        bad = nrm < 1e-15
        t[bad] = udir[1:][bad]
        nrm[bad] = 1.0
        tang[1:-1] = t / nrm[:, None]
    return tang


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
        if self.degenerate:
            h = 0.0 if heading is None else float(heading)
            tang = np.tile([math.cos(h), math.sin(h)], (len(pts), 1))
        else:
            tang = _vertex_tangents(seg, seglen)
        self.tangents = tang
        self._seg = seg
        self._len2 = seglen ** 2
        # python lists for the scalar per-query lookups (the nearest point, its tangent)
        self._x = pts[:, 0].tolist()
        self._y = pts[:, 1].tolist()
        self._dx = seg[:, 0].tolist()
        self._dy = seg[:, 1].tolist()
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
