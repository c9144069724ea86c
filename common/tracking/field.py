"""The robust vector field ``u = v (G N + sigma H T)`` (paper section III-C; Rezende et al.).

A point ``q`` that obeys the single integrator ``q' = u + du`` with ``|du| <= Du < v`` and follows
the field -- ``p*`` the path point nearest to ``q``, ``D = |q - p*|``, ``N = (p* - q) / D``, ``T``
the unit tangent at ``p*``, ``G = (2/pi) atan(k_f D)``, ``H = sqrt(1 - G^2)`` -- satisfies
``D' = -v G(D) - N.du <= -v G(D) + Du``.  So ``D`` decreases whenever ``v G(D) > Du`` and every
trajectory enters (and stays in) the tube ``D <= r_control`` (common.tracking.margins).

Near the end of the path the tangent term is scaled by ``sigma = sqrt(r / l_brake)`` (``r`` the
remaining arc length of the nearest point): a constant deceleration ``v^2 / (2 l_brake)`` that
reaches the end in finite time.  The cross-track term ``v G N`` is left untouched, so the tube
bound still holds there; past the end only the convergence term towards the end point remains.
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from common.tracking.defaults import DEFAULT_BRAKE_DISTANCE, DEFAULT_KF
from common.tracking.path import SampledPath

_TWO_OVER_PI = 2.0 / math.pi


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
