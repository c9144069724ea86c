"""The arithmetic of one LSHADE-COP generation, compiled (common.planner.lshade draws the random
numbers in numpy, in the same order and shapes as before, and hands them here).

Each kernel computes exactly what the numpy expressions it replaced computed, operation by
operation in the same order (no fused multiply-add: numba does not contract without fastmath),
so runs are bit-identical; tests/test_lshade.py compares them with those expressions. In numpy
a generation cost about 20 small array operations, each a few microseconds of overhead on a
population of about a hundred rows: as much as evaluating the candidates.
"""
from __future__ import annotations

import numpy as np

from common.compiled import njit


@njit(cache=True, nogil=True)
def trial_vectors(pop, archive, f, cr, pbest, r1, r2, rand, forced, lower, upper):
    """current-to-pbest/1/bin with archive for the first m = len(f) rows of `pop`:
    v = x + F (x_pbest - x) + F (x_r1 - x~_r2) with r1 != i (r1 drawn from n - 1) and r2 !=
    i, r1 (drawn from n + archive - 2, from population + archive); binomial crossover
    (rand < CR) with component `forced` always from v; a component outside the box goes
    halfway between the bound and the parent."""
    m = f.shape[0]
    n, d = pop.shape
    u = np.empty((m, d))
    for i in range(m):
        a = r1[i] + (1 if r1[i] >= i else 0)
        lo_i, hi_i = min(i, a), max(i, a)
        b = r2[i]
        b += 1 if b >= lo_i else 0
        b += 1 if b >= hi_i else 0
        p = pbest[i]
        fi = f[i]
        for j in range(d):
            x = pop[i, j]
            other = pop[b, j] if b < n else archive[b - n, j]
            if rand[i, j] < cr[i] or j == forced[i]:
                value = x + fi * (pop[p, j] - x) + fi * (pop[a, j] - other)
            else:
                value = x
            if value < lower[j]:
                value = 0.5 * (lower[j] + x)
            if value > upper[j]:
                value = 0.5 * (upper[j] + x)
            u[i, j] = value
    return u


@njit(cache=True, nogil=True)
def select(pop, pop_cost, pop_viol, X, cost, viol):
    """Deb's selection of the children X against their parents (the first len(X) rows of the
    population), in place: a child replaces its parent unless the parent is strictly better.
    Returns the indices of the strictly better children and their improvements (|violation
    difference| when the violations differ, else |cost difference|), and copies of their
    parents taken before the replacement."""
    m, d = X.shape
    success = np.empty(m, np.int64)
    improvement = np.empty(m)
    parents = np.empty((m, d))
    k = 0
    for i in range(m):
        cp, vp, cc, vc = pop_cost[i], pop_viol[i], cost[i], viol[i]
        child_better = (vc < vp) or (vc == vp and cc < cp)
        parent_better = (vp < vc) or (vp == vc and cp < cc)
        if child_better:
            success[k] = i
            dv = abs(vp - vc)
            improvement[k] = dv if dv > 0 else abs(cp - cc)
            for j in range(d):
                parents[k, j] = pop[i, j]
            k += 1
        if not parent_better:
            for j in range(d):
                pop[i, j] = X[i, j]
            pop_cost[i] = cc
            pop_viol[i] = vc
    return success[:k], improvement[:k], parents[:k]


@njit(cache=True, nogil=True)
def best_index(cost, viol):
    """The first index of the best by Deb's order (lexicographic (violation, cost)): what
    np.lexsort((cost, viol))[0] gives."""
    best = 0
    for i in range(1, cost.shape[0]):
        if viol[i] < viol[best] or (viol[i] == viol[best] and cost[i] < cost[best]):
            best = i
    return best


@njit(cache=True, nogil=True)
def clean_fitness(cost, viol):
    """NaN cost or violation counts as +inf (in place); whether any violation is negative."""
    negative = False
    for i in range(cost.shape[0]):
        if np.isnan(cost[i]):
            cost[i] = np.inf
        if np.isnan(viol[i]):
            viol[i] = np.inf
        elif viol[i] < 0:
            negative = True
    return negative
