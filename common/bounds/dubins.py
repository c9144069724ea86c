"""Shortest Dubins paths: forward-only curves of curvature <= 1 / r between two poses.

Dubins (1957): a shortest such curve is one of six words of turns at radius exactly r (L, R)
and straights (S): LSL, RSR, LSR, RSL, RLR, LRL. `word_lengths` gives each word's length (inf
where the word does not exist) for arrays of poses and radii, `shortest` their minimum.
Notation of Shkel & Lumelsky (2001): in the frame of the chord, scaled by r, the start
heading is alpha, the goal heading beta, the distance d; a word is (t, p, q) in units of r.

The set of curves of curvature <= 1 / r shrinks as r grows, so `shortest` never decreases
with r (common.bounds.arrival rests on that). Rounding is resolved towards the shorter word
(a turn a hair short of a full circle is none; a tangent or a middle circle that exists but
for rounding exists), and where the two circles of LSL (RSR) lie within 1e-6 r of each other,
where the straight's direction is rounding noise, that word counts as its total turn alone:
no longer than the word, so the minimum stays a lower bound.
"""
from __future__ import annotations

import numpy as np

WORDS = ("LSL", "RSR", "LSR", "RSL", "RLR", "LRL")
TWO_PI = 2.0 * np.pi


_EPS = 1e-9        # rad (and r^2): rounding is resolved towards the shorter path
_COINCIDE = 1e-6   # r: LSL's (RSR's) circles this near count as one (a lower bound of the word)


def _mod2pi(a):
    """a in [0, 2 pi), where a turn a rounding error short of a full circle is none: every
    rounding of this module errs towards a shorter word, so that the minimum stays a lower
    bound of the true one."""
    m = np.mod(a, TWO_PI)
    return np.where(m > TWO_PI - _EPS, 0.0, m)


def word_lengths(start, goal, radius) -> np.ndarray:
    """Lengths (6, ...) of the six words from `start` to `goal` (each (..., 3): x, y, heading)
    at turning radius `radius` (broadcast against the poses), in the order of WORDS."""
    start = np.asarray(start, dtype=float)
    goal = np.asarray(goal, dtype=float)
    r = np.asarray(radius, dtype=float)
    dx, dy = goal[..., 0] - start[..., 0], goal[..., 1] - start[..., 1]
    chord = np.arctan2(dy, dx)
    d = np.hypot(dx, dy) / r
    a = _mod2pi(start[..., 2] - chord)
    b = _mod2pi(goal[..., 2] - chord)
    sa, ca, sb, cb = np.sin(a), np.cos(a), np.sin(b), np.cos(b)
    cab = np.cos(a - b)
    out = np.full((6, *np.broadcast(d, a, b).shape), np.inf)
    with np.errstate(invalid="ignore"):
        # LSL: left turn t, straight p, left turn q
        p2 = 2.0 + d * d - 2.0 * cab + 2.0 * d * (sa - sb)
        # (p is the distance between the circles' centres; where they (nearly) coincide the
        # straight's direction is rounding noise, and the word no shorter than one arc)
        p = np.sqrt(np.maximum(p2, 0.0))
        th = np.arctan2(cb - ca, d + sa - sb)
        out[0] = np.where(p > _COINCIDE, _mod2pi(th - a) + p + _mod2pi(b - th),
                          _mod2pi(b - a) + p)
        # RSR
        p2 = 2.0 + d * d - 2.0 * cab + 2.0 * d * (sb - sa)
        p = np.sqrt(np.maximum(p2, 0.0))
        th = np.arctan2(ca - cb, d - sa + sb)
        out[1] = np.where(p > _COINCIDE, _mod2pi(a - th) + p + _mod2pi(th - b),
                          _mod2pi(a - b) + p)
        # LSR: the straight is an inner tangent, which exists when the circles are apart
        p2 = -2.0 + d * d + 2.0 * cab + 2.0 * d * (sa + sb)
        p = np.sqrt(np.maximum(p2, 0.0))
        th = np.arctan2(-ca - cb, d + sa + sb) - np.arctan2(-2.0, p)
        out[2] = np.where(p2 >= -_EPS, _mod2pi(th - a) + p + _mod2pi(th - b), np.inf)
        # RSL
        p2 = -2.0 + d * d + 2.0 * cab - 2.0 * d * (sa + sb)
        p = np.sqrt(np.maximum(p2, 0.0))
        th = np.arctan2(ca + cb, d - sa - sb) - np.arctan2(2.0, p)
        out[3] = np.where(p2 >= -_EPS, _mod2pi(a - th) + p + _mod2pi(b - th), np.inf)
        # RLR: the middle circle touches both, which needs the centres within 4 r
        c = (6.0 - d * d + 2.0 * cab + 2.0 * d * (sa - sb)) / 8.0
        p = _mod2pi(TWO_PI - np.arccos(np.clip(c, -1.0, 1.0)))
        th = np.arctan2(ca - cb, d - sa + sb)
        t = _mod2pi(a - th + 0.5 * p)
        out[4] = np.where(np.abs(c) <= 1.0 + _EPS, t + p + _mod2pi(a - b - t + p), np.inf)
        # LRL
        c = (6.0 - d * d + 2.0 * cab + 2.0 * d * (sb - sa)) / 8.0
        p = _mod2pi(TWO_PI - np.arccos(np.clip(c, -1.0, 1.0)))
        th = np.arctan2(ca - cb, d + sa - sb)
        t = _mod2pi(-a - th + 0.5 * p)
        out[5] = np.where(np.abs(c) <= 1.0 + _EPS, t + p + _mod2pi(b - a - t + p), np.inf)
    return out * r


def shortest(start, goal, radius) -> np.ndarray:
    """Length of the shortest Dubins path from `start` to `goal` at turning radius `radius`
    (arrays broadcast as in word_lengths); radius 0 gives the straight-line distance."""
    radius = np.asarray(radius, dtype=float)
    start = np.asarray(start, dtype=float)
    goal = np.asarray(goal, dtype=float)
    euclid = np.hypot(goal[..., 0] - start[..., 0], goal[..., 1] - start[..., 1])
    safe = np.where(radius > 0.0, radius, 1.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        best = word_lengths(start, goal, safe).min(axis=0)
    return np.where(radius > 0.0, best, euclid + 0.0 * best)
