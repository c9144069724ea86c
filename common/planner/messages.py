"""The messages of Algorithm 1 between the coordinator and the agents: shared curves, an
agent's request (`EvolveRequest`, with epoch 0's part of the seed plan) and its result.

Versions: every robot's shared curve carries a version. Version 0 is the straight reference
(known to everyone from the scenario), version 1 the best of the initial population, and every
accepted candidate increments it. A request names the exact versions an agent must use.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from common.curves.encoding import Curve

# A robot's route seeds (ScenarioGeometry.guide): (free points (n, 2), free weights (n,)) each.
Routes = tuple[tuple[np.ndarray, np.ndarray], ...]


@dataclass(frozen=True)
class SharedCurve:
    robot: int
    version: int
    curve: Curve


@dataclass(frozen=True)
class InitialSeed:
    """Epoch 0's part of the seed plan for one robot: its planned curve, and the other robots'
    planned curves it is evaluated against (the pairs the plan resolved)."""

    planned: Curve | None
    others: tuple[tuple[int, Curve], ...]


@dataclass(frozen=True)
class EvolveRequest:
    """Run the subpopulation of `robot` in `epoch` (epoch 0 = initialise and evaluate only)."""

    epoch: int
    robot: int
    reference: SharedCurve          # the accepted best of this robot (version 0 at epoch 0)
    others: tuple[SharedCurve, ...]  # the shared curves to evaluate against
    # Epoch 0: the coordinator's seed plan, computed once for the team (every agent computing
    # it needs every robot's route seeds: N x N route searches). None: the agent computes it.
    seed: InitialSeed | None = None
    # The robot's route seeds where the coordinator has them (the seed plan needs every
    # robot's): an agent given them skips its own route search, the bulk of its start-up.
    # None: the agent computes them if it needs them (the same routes: they are deterministic).
    routes: Routes | None = None


@dataclass(frozen=True)
class EvolveResult:
    epoch: int
    robot: int
    curve: Curve
    cost: float         # this robot's own cost
    violation: float    # this robot's own violation against the requested others
    evaluations: int
    cpu_s: float
    trace: tuple[tuple[float, float], ...] = ()  # best (cost, violation) per generation
