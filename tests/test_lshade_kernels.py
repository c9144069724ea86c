"""LSHADE-COP's compiled generation steps (common.planner.lshade_kernels) against the numpy
expressions they replaced: bit for bit, since a run's plans must not change with them."""
from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from common.planner.lshade import deb_better, deb_order


def _numpy_trials(pop, archive, f, cr, pbest, r1, r2, rand, forced, lower, upper):
    """The numpy expressions common.planner.lshade_kernels.trial_vectors replaced."""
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
    from common.planner.lshade_kernels import select, trial_vectors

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
    from common.planner.lshade_kernels import best_index

    rng = np.random.default_rng(seed)
    choices = np.array([0.0, 0.0, 0.25, 1.0, np.inf])
    cost = rng.choice(choices, n) + rng.integers(0, 3, n)
    viol = rng.choice(choices, n)
    assert best_index(cost, viol) == deb_order(cost, viol)[0]
