"""Disturbances only the tests use: constant in the world frame, and constant in the path frame."""
from __future__ import annotations

import math
from typing import Sequence

from common.tracking.disturbances import DisturbanceContext, WorstCaseDisturbance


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
