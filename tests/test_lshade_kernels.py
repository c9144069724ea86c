"""LSHADE-COP's compiled generation steps (common.planner.search.lshade_kernels) against the numpy
expressions they replaced: bit for bit, since a run's plans must not change with them."""
from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from common.planner.search.lshade import deb_better, deb_order


def _numpy_trials(pop, archive, f, cr, pbest, r1, r2, rand, forced, lower, upper):
    """The numpy expressions common.planner.search.lshade_kernels.trial_vectors replaced."""
    m = len(f)
    n = len(pop)
    idx = np.arange(m)
    r1 = r1 + (r1 >= idx)
    lo, hi = np.minimum(idx, r1), np.maximum(idx, r1)
    r2 = r2 + (r2 >= lo)
    r2 = r2 + (r2 >= hi)
    union = np.concatenate((pop, archive)) if len(archive) else pop
    x = pop[:m]
    fc = f[:, None]
    v = x + fc * (pop[pbest] - x) + fc * (pop[r1] - union[r2])
    take = rand < cr[:, None]
    take[idx, forced] = True
    u = np.where(take, v, x)
    u = np.where(u < lower, 0.5 * (lower + x), u)
    return np.where(u > upper, 0.5 * (upper + x), u), n


@settings(max_examples=150, deadline=None)
@given(st.integers(4, 40), st.integers(0, 60), st.integers(1, 9), st.integers(0, 2**32 - 1),
       st.floats(0.0, 1.0))
def test_compiled_trials_and_selection_equal_the_numpy_steps_exactly(n, n_arc, d, seed, cut):
    """Bit for bit: a run's plans must not change with the compiled steps."""
    from common.planner.search.lshade_kernels import select, trial_vectors

    rng = np.random.default_rng(seed)
    lower, upper = -rng.random(d) * 3, rng.random(d) * 3
    pop = lower + rng.random((n, d)) * (upper - lower)
    archive = lower + rng.random((n_arc, d)) * (upper - lower)
    m = max(1, int(round(cut * n)))
    f, cr = rng.random(m) * 1.2, rng.random(m)
    pbest = rng.integers(0, n, m)
    r1, r2 = rng.integers(0, n - 1, m), rng.integers(0, n + n_arc - 2, m)
    rand, forced = rng.random((m, d)), rng.integers(0, d, m)
    got = trial_vectors(pop, archive, f, cr, pbest, r1, r2, rand, forced, lower, upper)
    want, _ = _numpy_trials(pop, archive, f, cr, pbest, r1, r2, rand, forced, lower, upper)
    assert np.array_equal(got, want)
    # selection, with ties, infinities and zero violations among parents and children
    choices = np.array([0.0, 0.0, 0.5, 1.0, np.inf])
    pc, pv = rng.choice(choices, n) + rng.integers(0, 2, n), rng.choice(choices, n)
    c, v = rng.choice(choices, m) + rng.integers(0, 2, m), rng.choice(choices, m)
    X = rng.random((m, d))
    ref_pop, ref_pc, ref_pv = pop.copy(), pc.copy(), pv.copy()
    success = deb_better(c, v, pc[:m], pv[:m])
    replace = ~deb_better(pc[:m], pv[:m], c, v)
    s = np.flatnonzero(success)
    with np.errstate(invalid="ignore"):          # inf - inf, as in a run
        dv, dc = np.abs(pv[:m][s] - v[s]), np.abs(pc[:m][s] - c[s])
    parents = ref_pop[s].copy()
    rep = np.flatnonzero(replace)
    ref_pop[rep], ref_pc[rep], ref_pv[rep] = X[rep], c[rep], v[rep]
    got_s, got_imp, got_parents = select(pop, pc, pv, X, c, v)
    assert np.array_equal(got_s, s) and np.array_equal(got_parents, parents)
    assert np.array_equal(got_imp, np.where(dv > 0, dv, dc), equal_nan=True)
    assert np.array_equal(pop, ref_pop) and np.array_equal(pc, ref_pc)
    assert np.array_equal(pv, ref_pv)


@settings(max_examples=150, deadline=None)
@given(st.integers(1, 60), st.integers(0, 2**32 - 1))
def test_compiled_deb_order_pick_equals_numpys_lexsort(n, seed):
    """The best by Deb's order, ties to the lower index, as lexsort's first."""
    from common.planner.search.lshade_kernels import best_index

    rng = np.random.default_rng(seed)
    choices = np.array([0.0, 0.0, 0.25, 1.0, np.inf])
    cost = rng.choice(choices, n) + rng.integers(0, 3, n)
    viol = rng.choice(choices, n)
    assert best_index(cost, viol) == deb_order(cost, viol)[0]


def _numpy_generation_trials(rng, pop, archive, memory_f, memory_cr, cost, viol, m, p_num,
                             lower, upper):
    """The numpy draws and expressions common.planner.search.lshade_kernels.generation_trials
    replaced (LshadeCop._trials before it was compiled)."""
    from common.planner.search.lshade import TERMINAL_CR
    n = len(pop)
    r = rng.integers(0, len(memory_f), m)
    mu_f, mu_cr = memory_f[r], memory_cr[r]
    cr = np.clip(rng.normal(mu_cr, 0.1), 0.0, 1.0)
    cr[mu_cr == TERMINAL_CR] = 0.0
    f = mu_f + 0.1 * rng.standard_cauchy(m)
    bad = np.flatnonzero(f <= 0.0)
    while bad.size:
        f[bad] = mu_f[bad] + 0.1 * rng.standard_cauchy(bad.size)
        bad = bad[f[bad] <= 0.0]
    np.minimum(f, 1.0, out=f)
    pbest = deb_order(cost, viol)[rng.integers(0, p_num, m)]
    r1 = rng.integers(0, n - 1, m)
    r2 = rng.integers(0, n + len(archive) - 2, m)
    rand = rng.random((m, pop.shape[1]))
    forced = rng.integers(0, pop.shape[1], m)
    u, _ = _numpy_trials(pop, archive, f, cr, pbest, r1, r2, rand, forced, lower, upper)
    return u, f, cr


@settings(max_examples=120, deadline=None)
@given(st.integers(4, 150), st.integers(0, 300), st.integers(1, 12), st.integers(1, 8),
       st.integers(0, 2**32 - 1), st.floats(0.0, 1.0))
def test_compiled_generation_draws_what_numpy_drew(n, n_arc, d, memory, seed, cut):
    """The trial vectors, F and CR of a generation, and the generator's state after it, are
    those of the numpy draws: numba's Generator shares the stream and its algorithms."""
    from common.planner.search.lshade import TERMINAL_CR
    from common.planner.search.lshade_kernels import generation_trials

    setup = np.random.default_rng(seed)
    lower, upper = -setup.random(d) * 3, setup.random(d) * 3
    pop = lower + setup.random((n, d)) * (upper - lower)
    archive = lower + setup.random((n_arc, d)) * (upper - lower)
    memory_f = setup.choice([0.5, 0.05, 0.9, 1e-3], memory)   # small M_F: F redrawn often
    memory_cr = setup.choice([0.5, TERMINAL_CR, 0.0, 1.0], memory)
    choices = np.array([0.0, 0.0, 0.5, 1.0, np.inf])
    cost, viol = setup.choice(choices, n) + setup.integers(0, 2, n), setup.choice(choices, n)
    m = max(1, int(round(cut * n)))
    p_num = min(n, max(2, int(np.floor(0.11 * n + 0.5))))
    a, b = np.random.default_rng(seed + 1), np.random.default_rng(seed + 1)
    got = generation_trials(a, pop, archive, memory_f, memory_cr, cost, viol, m, p_num,
                            TERMINAL_CR, lower, upper)
    want = _numpy_generation_trials(b, pop, archive, memory_f, memory_cr, cost, viol, m, p_num,
                                    lower, upper)
    for g, w in zip(got, want):
        assert np.array_equal(g, w)
    assert a.bit_generator.state == b.bit_generator.state


@settings(max_examples=150, deadline=None)
@given(st.integers(1, 400), st.integers(0, 2**32 - 1))
def test_compiled_deb_order_equals_numpys_lexsort(n, seed):
    """Stable, ties in order of index: the whole order, not only its first."""
    from common.planner.search.lshade_kernels import deb_order as compiled_order

    rng = np.random.default_rng(seed)
    choices = np.array([0.0, -0.0, 0.25, 1.0, np.inf])
    cost = rng.choice(choices, n) + rng.integers(0, 3, n)
    viol = rng.choice(choices, n)
    assert np.array_equal(compiled_order(cost, viol), deb_order(cost, viol))


@settings(max_examples=200, deadline=None)
@given(st.integers(1, 10_000), st.floats(0.0, 1.0), st.integers(0, 2**32 - 1))
def test_sorted_sample_draws_what_numpys_choice_draws(n, fraction, seed):
    """np.sort(rng.choice(n, k, replace=False)), and the same generator state after."""
    from common.planner.search.lshade_kernels import sorted_sample

    k = int(round(fraction * n))
    a, b = np.random.default_rng(seed), np.random.default_rng(seed)
    assert np.array_equal(np.flatnonzero(sorted_sample(a, n, k)),
                          np.sort(b.choice(n, k, replace=False)))
    assert a.bit_generator.state == b.bit_generator.state


@settings(max_examples=150, deadline=None)
@given(st.integers(4, 120), st.integers(0, 200), st.integers(0, 60), st.integers(0, 300),
       st.integers(0, 2**32 - 1))
def test_end_of_generation_equals_the_numpy_archive_and_reduction(n, n_arc, n_parents, cap,
                                                                 seed):
    """Archive insertion (append, then random slots), population reduction and the archive's
    random cut, as the numpy code before end_generation did them."""
    from common.planner.search.lshade_kernels import end_generation

    setup = np.random.default_rng(seed)
    d = 3
    pop, archive = setup.random((n, d)), setup.random((n_arc, d))
    parents = setup.random((n_parents, d))
    choices = np.array([0.0, 0.0, 0.5, 1.0, np.inf])
    cost, viol = setup.choice(choices, n) + setup.integers(0, 2, n), setup.choice(choices, n)
    target = int(setup.integers(1, n + 1))
    cap_after = int(setup.integers(0, cap + 1))
    a, b = np.random.default_rng(seed + 1), np.random.default_rng(seed + 1)
    got = end_generation(a, archive.copy(), parents, cap, pop, cost, viol, target, cap_after)
    want_archive = archive.copy()
    if cap > 0:
        room = max(0, cap - len(want_archive))
        head, tail = parents[:room], parents[room:]
        if len(head):
            want_archive = np.concatenate((want_archive, head))
        if len(tail):
            want_archive[b.integers(0, cap, len(tail))] = tail
    keep = np.sort(deb_order(cost, viol)[:target]) if n > target else np.arange(n)
    if len(want_archive) > cap_after:
        want_archive = want_archive[np.sort(b.choice(len(want_archive), cap_after,
                                                     replace=False))]
    for g, w in zip(got, (want_archive, pop[keep], cost[keep], viol[keep])):
        assert np.array_equal(g, w)
    assert a.bit_generator.state == b.bit_generator.state


@settings(max_examples=150, deadline=None)
@given(st.integers(1, 60), st.integers(0, 5), st.integers(0, 2**32 - 1), st.booleans(),
       st.sampled_from([0.0, 0.3, 2.0]))
def test_compiled_epsilon_rank_equals_the_numpy_expressions(n, j, seed, pairwise, total):
    """The epsilon epochs' ranking (common.planner.search.ranking.epsilon_rank), bit for bit."""
    from common.planner.search.ranking import epsilon_rank

    rng = np.random.default_rng(seed)
    choices = np.array([0.0, 0.0, 0.1, 0.5, 3.0])
    pairs = rng.choice(choices, (n, j))
    temporal = pairs.sum(axis=1)
    ranked = temporal + rng.choice(choices, n)
    cost = 10 + rng.random(n) * 4
    cost[rng.random(n) < 0.1] = np.nan
    own, cap, levels = float(rng.choice(choices)), 12.0, rng.choice(choices, j)
    penalised = ranked + 100.0 * np.maximum(0.0, cost - cap)
    want = penalised
    if total > 0.0:
        within = penalised <= total
        if pairwise:
            within &= ((ranked - temporal <= own + 1e-12)
                       & np.all(pairs <= levels + 1e-12, axis=1))
        want = np.where(within, 0.0, penalised)
    got = epsilon_rank(ranked, cost, temporal, pairs, total, own, levels, cap, pairwise, 100.0)
    assert np.array_equal(got, want, equal_nan=True)
