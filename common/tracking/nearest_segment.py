"""The tracker's hot loop, compiled: local descent to the nearest segment of a polyline.

A tracked robot asks, every control step, for the nearest point of its path to a point that
moved a few millimetres: a descent through a window of segments around the last answer. In
Python that loop was about 85 % of a simulated execution (one scalar call per segment). The
compiled loop does the same IEEE operations in the same order (no fastmath, no FMA
contraction), so its answers are bit-identical to the Python loop it replaced.
"""
from __future__ import annotations

import numpy as np

from common.compiled import njit


@njit(cache=True, nogil=True)
def descend(x, y, dx, dy, l2, px, py, start, window):
    """(segment, fraction, squared distance) of the local minimum reached from `start`: move to
    the closest segment within +-window while one is strictly (1e-18) closer."""
    nseg = x.shape[0]
    i = start
    f, d2 = _segment(x, y, dx, dy, l2, px, py, i)
    while True:
        best_j, best_d2, best_f = i, d2, f
        lo = i - window if i - window > 0 else 0
        hi = i + window + 1 if i + window + 1 < nseg else nseg
        for j in range(lo, hi):
            if j == i:
                continue
            fj, dj = _segment(x, y, dx, dy, l2, px, py, j)
            if dj < best_d2 - 1e-18:
                best_j, best_d2, best_f = j, dj, fj
        if best_j == i:
            return i, f, d2
        i, d2, f = best_j, best_d2, best_f


@njit(cache=True, nogil=True, inline="always")
def _segment(x, y, dx, dy, l2, px, py, i):
    x0 = x[i]
    y0 = y[i]
    if l2[i] <= 0.0:
        f = 0.0
    else:
        f = ((px - x0) * dx[i] + (py - y0) * dy[i]) / l2[i]
        f = 0.0 if f < 0.0 else (1.0 if f > 1.0 else f)
    ex = x0 + f * dx[i] - px
    ey = y0 + f * dy[i] - py
    return f, ex * ex + ey * ey


def warm() -> None:
    """Compile (or load from numba's cache) with the types the tracker uses."""
    a = np.array([0.0, 1.0])
    descend(a, a, a, a, a, 0.5, 0.5, 0, 3)
