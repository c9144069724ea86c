"""The arithmetic of one LSHADE-COP generation, compiled (common.planner.search.lshade draws the random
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


@njit(cache=True, nogil=True)
def _deb_less(cost, viol, a, b):
    return viol[a] < viol[b] or (viol[a] == viol[b] and cost[a] < cost[b])


@njit(cache=True, nogil=True)
def deb_order(cost, viol):
    """Indices best-first by Deb's order, stable: what np.lexsort((cost, viol)) gives (a
    bottom-up merge sort; cost and violation hold no NaN, clean_fitness saw to that)."""
    n = cost.shape[0]
    order = np.arange(n)
    spare = np.empty(n, np.int64)
    width = 1
    while width < n:
        for lo in range(0, n, 2 * width):
            mid, hi = min(lo + width, n), min(lo + 2 * width, n)
            i, j = lo, mid
            for k in range(lo, hi):
                # the right run's head goes first only if strictly better: equal keys keep order
                if j < hi and (i >= mid or _deb_less(cost, viol, order[j], order[i])):
                    spare[k] = order[j]
                    j += 1
                else:
                    spare[k] = order[i]
                    i += 1
        order, spare = spare, order
        width *= 2
    return order


@njit(cache=True, nogil=True)
def generation_trials(rng, pop, archive, memory_f, memory_cr, cost, viol, m, p_num,
                      terminal_cr, lower, upper):
    """One generation's trial vectors for the first m rows of `pop`, with the random numbers
    drawn from `rng` here, in the order and shapes LSHADE-COP always drew them (numba's
    Generator shares the numpy Generator's stream and produces the same numbers): memory slots,
    CR ~ N(M_CR, 0.1), F ~ Cauchy(M_F, 0.1) redrawn while <= 0, the p-best, r1, r2, the
    crossover uniforms and the forced components. Returns (trials, F, CR).

    Written as scalar loops: numba compiles whole-array expressions and fancy indexing into
    much more code (seconds of compiling on a cold cache)."""
    n, d = pop.shape
    slot = rng.integers(0, memory_f.shape[0], m)
    gauss = rng.standard_normal(m)
    cr = np.empty(m)
    mu_f = np.empty(m)
    for i in range(m):
        mu_cr = memory_cr[slot[i]]
        mu_f[i] = memory_f[slot[i]]
        value = mu_cr + 0.1 * gauss[i]
        cr[i] = 0.0 if mu_cr == terminal_cr else min(max(value, 0.0), 1.0)
    f = np.empty(m)
    first = rng.standard_cauchy(m)
    bad = np.empty(m, np.int64)
    n_bad = 0
    for i in range(m):
        f[i] = mu_f[i] + 0.1 * first[i]
        if f[i] <= 0.0:
            bad[n_bad] = i
            n_bad += 1
    while n_bad:   # redrawn in order of index, all at once, as numpy did
        again = rng.standard_cauchy(n_bad)
        still = 0
        for k in range(n_bad):
            i = bad[k]
            f[i] = mu_f[i] + 0.1 * again[k]
            if f[i] <= 0.0:
                bad[still] = i
                still += 1
        n_bad = still
    for i in range(m):
        if f[i] > 1.0:
            f[i] = 1.0
    order = deb_order(cost, viol)
    pick = rng.integers(0, p_num, m)
    pbest = np.empty(m, np.int64)
    for i in range(m):
        pbest[i] = order[pick[i]]
    r1 = rng.integers(0, n - 1, m)
    r2 = rng.integers(0, n + archive.shape[0] - 2, m)
    rand = rng.random((m, d))
    forced = rng.integers(0, d, m)
    return trial_vectors(pop, archive, f, cr, pbest, r1, r2, rand, forced, lower, upper), f, cr


@njit(cache=True, nogil=True)
def _kept_rows(a, keep):
    """The rows of the 2-D `a` where `keep` is True, in order (loops, as above)."""
    count = 0
    for i in range(keep.shape[0]):
        count += keep[i]
    out = np.empty((count, a.shape[1]))
    k = 0
    for i in range(a.shape[0]):
        if keep[i]:
            for j in range(a.shape[1]):
                out[k, j] = a[i, j]
            k += 1
    return out


@njit(cache=True, nogil=True)
def _kept(a, keep):
    """The entries of the 1-D `a` where `keep` is True, in order."""
    out = np.empty(a.shape[0])
    k = 0
    for i in range(a.shape[0]):
        if keep[i]:
            out[k] = a[i]
            k += 1
    return out[:k]


@njit(cache=True, nogil=True)
def sorted_sample(rng, n, k):
    """Which k of range(n) to keep, without replacement, as a mask: the members of
    rng.choice(n, k, replace=False) for n <= 10000, drawing what numpy draws (Floyd's
    algorithm, then the shuffle numpy applies to its result, whose order a mask discards).
    Draws of size 1: one signature of Generator.integers (the scalar form compiles apart)."""
    chosen = np.zeros(n, np.bool_)
    for j in range(n - k, n):
        value = rng.integers(0, j + 1, 1)[0]
        if chosen[value]:
            value = j
        chosen[value] = True
    for i in range(k - 1, 0, -1):
        rng.integers(0, i + 1, 1)
    return chosen


@njit(cache=True, nogil=True)
def survivors(pop, cost, viol, target):
    """The best `target` rows by Deb's order, in their population order (linear population
    size reduction: np.sort(np.lexsort((cost, viol))[:target]) as rows, costs, violations)."""
    keep = np.zeros(cost.shape[0], np.bool_)
    order = deb_order(cost, viol)
    for k in range(target):
        keep[order[k]] = True
    return _kept_rows(pop, keep), _kept(cost, keep), _kept(viol, keep)


@njit(cache=True, nogil=True)
def end_generation(rng, archive, parents, capacity, pop, cost, viol, target, capacity_after):
    """The end of a generation after selection: the replaced parents go to the archive
    (appended while it holds fewer than `capacity`, then each overwrites a random slot: the
    last write wins), the population shrinks to its `target` best, and the archive is cut at
    random to `capacity_after`. Returns (archive, population, costs, violations)."""
    n_arc, d = archive.shape
    if capacity > 0 and parents.shape[0] > 0:
        room = min(max(0, capacity - n_arc), parents.shape[0])
        if room > 0:
            grown = np.empty((n_arc + room, d))
            for i in range(n_arc + room):
                for j in range(d):
                    grown[i, j] = archive[i, j] if i < n_arc else parents[i - n_arc, j]
            archive = grown
        rest = parents.shape[0] - room
        if rest > 0:
            slots = rng.integers(0, capacity, rest)
            for k in range(rest):
                for j in range(d):
                    archive[slots[k], j] = parents[room + k, j]
    if pop.shape[0] > target:
        pop, cost, viol = survivors(pop, cost, viol, target)
    if archive.shape[0] > capacity_after:
        archive = _kept_rows(archive, sorted_sample(rng, archive.shape[0], capacity_after))
    return archive, pop, cost, viol
