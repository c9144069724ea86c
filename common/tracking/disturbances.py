"""Bounded velocity disturbances ``|du| <= Du`` a tracker applies (the low-level controller's
velocity-tracking error). A new one is a callable with a bound ``du`` that maps a
`DisturbanceContext` to a world-frame velocity (x, y), and an entry in MODES, which names it
for `--disturbance-mode` and builds it for each robot."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, Protocol

import numpy as np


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


_DISTURBANCE_STREAM = 0x7AC  # keeps the trackers' random streams apart from the planner's


def _random_mode(du: float, seed: int, index: int) -> Disturbance:
    return RandomDisturbance(du, np.random.default_rng([seed, _DISTURBANCE_STREAM, index]))


def _worst_mode(du: float, seed: int, index: int) -> Disturbance:
    return WorstCaseDisturbance(du)


# --disturbance-mode NAME -> (Du, the run's seed, the robot's index) -> its disturbance
MODES: dict[str, Callable[[float, int, int], Disturbance]] = {
    "random": _random_mode,
    "worst": _worst_mode,
}


def make_disturbance(mode: str, du: float, seed: int, index: int) -> Disturbance | None:
    """Robot `index`'s disturbance of bound `du` (None for 0: undisturbed)."""
    return MODES[mode](du, seed, index) if du > 0 else None
