"""LSHADE-COP: L-SHADE (Tanabe & Fukunaga 2014) with Deb's feasibility rules, as an ask/tell object.

Reference semantics: Tanabe and Fukunaga's L-SHADE, and the constraint handling of LSHADE-COP
summarised in docs/method.md. Everything is vectorised over the population; the only
randomness is the ``numpy.random.Generator`` passed in, so one seed gives one run.

Usage::

    opt = LshadeCop(lower, upper, max_nfe=1000, rng=np.random.default_rng(1))
    while not opt.done:
        X = opt.ask()                 # (n, D)
        cost, violation = fun(X)      # (n,), (n,); feasible <=> violation == 0 exactly
        opt.tell(cost, violation)
    opt.best_x, opt.best_cost, opt.best_violation

One generation, as in Tanabe's reference code (L-SHADE 1.0.1):

* per individual a memory slot r is drawn; CR ~ N(M_CR[r], 0.1) clipped to [0, 1] (CR = 0 when the
  slot holds the terminal value); F ~ Cauchy(M_F[r], 0.1), redrawn while F <= 0, 1 if F > 1;
* current-to-pbest/1/bin with archive: v = x_i + F (x_pbest - x_i) + F (x_r1 - x~_r2), p-best drawn
  among the best max(2, round(p n)) by Deb's order, r1 != i from the population, r2 != i, r1 from
  population + archive; binomial crossover with one forced component; a component outside the box
  goes halfway between the violated bound and the parent;
* selection by Deb's rules: the child replaces its parent unless the parent is strictly better
  (ties replace, as the reference's ``child <= parent``); only strictly better children record
  (F, CR, improvement) and send their parent to the archive (appended while there is room, else it
  overwrites a random slot);
* memory slot k (cycling mod H) gets the improvement-weighted Lehmer means of S_F and S_CR; M_CR
  becomes terminal when max(S_CR) = 0 and then stays terminal;
* linear population size reduction: N = round(N_init + (N_min - N_init) nfe / max_nfe), the worst by
  Deb's order are dropped, the archive is cut at random to round(archive_rate N).

Choices where the references are silent (LSHADE-COP):

* Deb's order is the lexicographic order of (violation, cost): since feasible means violation == 0
  and violations are >= 0, this is "feasible beats infeasible, two feasible by cost, two infeasible
  by violation", with cost breaking ties between equally infeasible points.
* Improvement used as the Lehmer weight: |violation difference| when the violations differ (a
  feasible child of an infeasible parent, or two infeasible), else |cost difference| (two feasible,
  or equal violation decided by cost). Infinite improvements (a child of a parent with infinite
  cost or violation) share the whole weight equally.
* p-best "among the feasible sorted by cost, else all by (violation, cost), filled from Deb's order
  when fewer feasible than p n" is exactly "the top max(2, round(p n)) of Deb's order".
* NaN cost or violation counts as +inf. Negative violations are rejected.
* ``round`` is round-half-up (C's ``round`` for positive numbers), as in the reference code.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from common.planner.search.lshade_kernels import (best_index, clean_fitness, end_generation,
                                           generation_trials, select, survivors)

TERMINAL_CR = -1.0  # the terminal value of M_CR (the paper's "bottom"): individuals then use CR = 0

__all__ = [
    "TERMINAL_CR",
    "LshadeCop",
    "LshadeResult",
    "deb_better",
    "deb_order",
    "minimize",
    "update_memory",
]


def _round(x: float) -> int:
    """Round half up, as C's round() on the non-negative numbers used here."""
    return int(math.floor(x + 0.5))


def deb_better(cost_a, viol_a, cost_b, viol_b) -> np.ndarray:
    """Elementwise: is a strictly better than b by Deb's feasibility rules?

    Feasible (violation == 0) beats infeasible; two feasible compare by cost; two infeasible by
    violation, with cost breaking a tie in violation.
    """
    ca, va, cb, vb = (np.asarray(a, dtype=float) for a in (cost_a, viol_a, cost_b, viol_b))
    return (va < vb) | ((va == vb) & (ca < cb))


def deb_order(cost, viol) -> np.ndarray:
    """Indices best-first: feasible by cost, then infeasible by violation, then cost (stable)."""
    return np.lexsort((np.asarray(cost, dtype=float), np.asarray(viol, dtype=float)))


def update_memory(memory_f: np.ndarray, memory_cr: np.ndarray, pos: int,
                  s_f: np.ndarray, s_cr: np.ndarray, improvement: np.ndarray) -> None:
    """Write the improvement-weighted Lehmer means of S_F and S_CR into slot ``pos`` (in place).

    M_CR[pos] becomes (and, once terminal, stays) TERMINAL_CR when max(S_CR) = 0.
    """
    imp = np.asarray(improvement, dtype=float)
    if not np.isfinite(imp).all():
        imp = np.isinf(imp).astype(float)
    w = imp / imp.sum()
    memory_f[pos] = np.dot(w, s_f * s_f) / np.dot(w, s_f)
    den_cr = np.dot(w, s_cr)
    if memory_cr[pos] == TERMINAL_CR or den_cr == 0.0:
        memory_cr[pos] = TERMINAL_CR
    else:
        memory_cr[pos] = np.dot(w, s_cr * s_cr) / den_cr



def _bounds(lower, upper) -> tuple[np.ndarray, np.ndarray]:
    """The bounds as 1-D float arrays, checked (finite, same length, lower <= upper)."""
    lower = np.atleast_1d(np.asarray(lower, dtype=float)).copy()
    upper = np.atleast_1d(np.asarray(upper, dtype=float)).copy()
    if lower.ndim != 1 or lower.shape != upper.shape:
        raise ValueError("lower and upper must be 1-D arrays of the same length")
    if not (np.all(np.isfinite(lower)) and np.all(np.isfinite(upper))):
        raise ValueError("bounds must be finite")
    if np.any(lower > upper):
        raise ValueError("lower must be <= upper")
    if lower.size == 0:
        raise ValueError("need at least one variable")
    return lower, upper


def _initial_rows(initial_population, dim: int) -> np.ndarray | None:
    """The given initial population as a finite (n, dim) array (None: none given)."""
    if initial_population is None:
        return None
    init = np.asarray(initial_population, dtype=float)
    if init.ndim == 1:
        init = init[None, :]
    if init.ndim != 2 or init.shape[1] != dim:
        raise ValueError(f"initial_population must have shape (n, {dim})")
    if not np.all(np.isfinite(init)):
        raise ValueError("initial_population must be finite")
    return init

class LshadeCop:
    """L-SHADE with Deb's rules, ask/tell.

    ``ask()`` returns the points to evaluate (first the initial population, then the trial vectors of
    one generation); ``tell(cost, violation)`` takes their fitness in the same order. ``done`` is True
    once ``nfe >= max_nfe``; the last generation is cut so that ``nfe`` ends exactly at ``max_nfe``.
    """

    def __init__(self, lower, upper, *, max_nfe: int, rng: np.random.Generator,
                 pop_init: int | None = None, pop_min: int = 4, memory_size: int = 6,
                 archive_rate: float = 2.6, p_best: float = 0.11,
                 initial_population: np.ndarray | None = None):
        self.lower, self.upper = _bounds(lower, upper)
        self.dim = int(self.lower.size)
        if not isinstance(rng, np.random.Generator):
            raise TypeError("rng must be a numpy.random.Generator")
        self.rng = rng
        self.max_nfe = int(max_nfe)
        if self.max_nfe < 1:
            raise ValueError("max_nfe must be >= 1")
        init = _initial_rows(initial_population, self.dim)
        if pop_init is None:
            pop_init = len(init) if init is not None and len(init) > 0 else 18 * self.dim
        self.pop_init = int(pop_init)
        self.pop_min = int(pop_min)
        if self.pop_min < 3:
            raise ValueError("pop_min must be >= 3 (current-to-pbest/1 needs r1 != r2 != i)")
        if self.pop_init < self.pop_min:
            raise ValueError("pop_init must be >= pop_min")
        if init is not None and len(init) > self.pop_init:
            raise ValueError("initial_population has more rows than pop_init")
        self._initial_rows = init
        self.memory_size = int(memory_size)
        if self.memory_size < 1:
            raise ValueError("memory_size must be >= 1")
        self.archive_rate = float(archive_rate)
        if self.archive_rate < 0:
            raise ValueError("archive_rate must be >= 0")
        self.p_best = float(p_best)
        if not 0 <= self.p_best <= 1:
            raise ValueError("p_best must be in [0, 1]")

        self._reset()

    def _reset(self) -> None:
        """The state before the first ask(): memories at 0.5, nothing evaluated."""
        self.memory_f = np.full(self.memory_size, 0.5)
        self.memory_cr = np.full(self.memory_size, 0.5)
        self.memory_pos = 0

        self.nfe = 0
        self.generation = 0  # completed generations of trial vectors
        self.population: np.ndarray | None = None
        self.population_cost: np.ndarray | None = None
        self.population_violation: np.ndarray | None = None
        self.archive = np.empty((0, self.dim))
        self.best_x: np.ndarray | None = None
        self.best_cost = math.inf
        self.best_violation = math.inf
        self._pending: np.ndarray | None = None
        self._trial_f: np.ndarray | None = None
        self._trial_cr: np.ndarray | None = None

    # ------------------------------------------------------------------ properties
    @property
    def done(self) -> bool:
        return self.nfe >= self.max_nfe

    @property
    def pop_size(self) -> int:
        return 0 if self.population is None else len(self.population)

    @property
    def archive_capacity(self) -> int:
        return _round(self.archive_rate * self.pop_size)

    @property
    def feasible(self) -> bool:
        return self.best_violation == 0.0

    def planned_pop_size(self, nfe: int | None = None) -> int:
        """LPSR target: round(N_init + (N_min - N_init) * nfe / max_nfe), at least N_min."""
        nfe = self.nfe if nfe is None else nfe
        n = _round(self.pop_init + (self.pop_min - self.pop_init) * nfe / self.max_nfe)
        return max(n, self.pop_min)

    # ------------------------------------------------------------------ ask
    def ask(self) -> np.ndarray:
        if self._pending is not None:
            raise RuntimeError("tell() the fitness of the last ask() first")
        if self.done:
            raise RuntimeError("the evaluation budget is spent (done)")
        if self.population is None:
            X = self._initial_population()
        else:
            X = self._trials()
        self._pending = X
        return X.copy()

    def _initial_population(self) -> np.ndarray:
        n = min(self.pop_init, self.max_nfe)
        rows = self._initial_rows
        k = 0 if rows is None else len(rows)
        X = np.empty((self.pop_init, self.dim))
        if k:
            X[:k] = np.clip(rows, self.lower, self.upper)
        if k < self.pop_init:
            X[k:] = self.lower + self.rng.random((self.pop_init - k, self.dim)) * (self.upper - self.lower)
        return X[:n]

    def _trials(self) -> np.ndarray:
        n = len(self.population)
        m = min(n, self.max_nfe - self.nfe)  # the last generation asks for what the budget allows
        p_num = min(n, max(2, _round(self.p_best * n)))
        u, self._trial_f, self._trial_cr = generation_trials(
            self.rng, self.population, self.archive, self.memory_f, self.memory_cr,
            self.population_cost, self.population_violation, m, p_num, TERMINAL_CR,
            self.lower, self.upper)
        return u

    # ------------------------------------------------------------------ tell
    def tell(self, cost, violation) -> None:
        X = self._pending
        if X is None:
            raise RuntimeError("tell() without a pending ask()")
        m = len(X)
        c = np.array(cost, dtype=float).reshape(-1)
        vio = np.array(violation, dtype=float).reshape(-1)
        if c.shape != (m,) or vio.shape != (m,):
            raise ValueError(f"expected {m} costs and {m} violations, got {c.shape} and {vio.shape}")
        if clean_fitness(c, vio):      # NaN -> inf
            raise ValueError("violations must be >= 0")
        self._pending = None
        self.nfe += m
        self._update_best(X, c, vio)

        if self.population is None:
            self.population = X
            self.population_cost = c
            self.population_violation = vio
            return

        s, improvement, parents = select(self.population, self.population_cost,
                                         self.population_violation, X, c, vio)
        if s.size:
            update_memory(self.memory_f, self.memory_cr, self.memory_pos,
                          self._trial_f[s], self._trial_cr[s], improvement)
            self.memory_pos = (self.memory_pos + 1) % self.memory_size
        self.generation += 1
        self._trial_f = self._trial_cr = None
        # the parents to the archive, then linear population size reduction
        if len(self.archive) + len(parents) > 10_000:   # past sorted_sample's match of numpy
            self._archive_insert(parents)
            self._reduce_population()
            return
        size = min(self.pop_size, self.planned_pop_size())
        self.archive, self.population, self.population_cost, self.population_violation = \
            end_generation(self.rng, self.archive, parents, self.archive_capacity,
                           self.population, self.population_cost, self.population_violation,
                           size, _round(self.archive_rate * size))

    def _update_best(self, X: np.ndarray, c: np.ndarray, vio: np.ndarray) -> None:
        i = int(best_index(c, vio))
        cost, violation = float(c[i]), float(vio[i])
        if self.best_x is None or (violation < self.best_violation or (
                violation == self.best_violation and cost < self.best_cost)):   # Deb's rules
            self.best_x = X[i].copy()
            self.best_cost = cost
            self.best_violation = violation

    def _archive_insert(self, parents: np.ndarray) -> None:
        """Append while there is room, then each further parent overwrites a random slot."""
        cap = self.archive_capacity
        if cap <= 0:
            return
        room = max(0, cap - len(self.archive))
        head, tail = parents[:room], parents[room:]
        if len(head):
            self.archive = np.concatenate((self.archive, head))
        if len(tail):
            slots = self.rng.integers(0, cap, len(tail))
            self.archive[slots] = tail  # duplicate slots: the last write wins, as in sequence

    def _reduce_population(self) -> None:
        target = self.planned_pop_size()
        if self.pop_size > target:
            self.population, self.population_cost, self.population_violation = survivors(
                self.population, self.population_cost, self.population_violation, target)
        cap = self.archive_capacity
        if len(self.archive) > cap:
            keep = np.sort(self.rng.choice(len(self.archive), cap, replace=False))
            self.archive = self.archive[keep]


@dataclass
class LshadeResult:
    x: np.ndarray
    cost: float
    violation: float
    nfe: int
    generations: int
    optimizer: LshadeCop

    @property
    def feasible(self) -> bool:
        return self.violation == 0.0


def minimize(fun: Callable[[np.ndarray], tuple[Any, Any]], lower, upper, *, max_nfe: int,
             rng: np.random.Generator, callback: Callable[[LshadeCop], Any] | None = None,
             **kw) -> LshadeResult:
    """Run LSHADE-COP on ``fun(X) -> (cost, violation)`` (vectorised over the rows of X).

    ``callback(opt)`` is called after every tell; a truthy return stops the run early.
    Other keywords go to ``LshadeCop``.
    """
    opt = LshadeCop(lower, upper, max_nfe=max_nfe, rng=rng, **kw)
    while not opt.done:
        X = opt.ask()
        cost, violation = fun(X)
        opt.tell(cost, violation)
        if callback is not None and callback(opt):
            break
    return LshadeResult(x=opt.best_x, cost=opt.best_cost, violation=opt.best_violation,
                        nfe=opt.nfe, generations=opt.generation, optimizer=opt)
