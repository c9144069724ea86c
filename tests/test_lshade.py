"""Tests of common.planner.search.lshade (LSHADE-COP, ask/tell)."""
from __future__ import annotations

import math
import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from common.planner.search.lshade import (
    TERMINAL_CR,
    LshadeCop,
    deb_better,
    deb_order,
    minimize,
    update_memory,
)


def sphere(center):
    center = np.asarray(center, dtype=float)

    def fun(X):
        return ((X - center) ** 2).sum(axis=1), np.zeros(len(X))

    return fun


def constrained_sphere(X):
    """min |x|^2 s.t. x0 >= 1 (optimum 1 at (1, 0, ...))."""
    return (X ** 2).sum(axis=1), np.maximum(0.0, 1.0 - X[:, 0])


def run_recording(fun, lower, upper, **kw):
    """minimize(), keeping every asked block."""
    asked = []

    def rec(X):
        asked.append(X.copy())
        return fun(X)

    res = minimize(rec, lower, upper, **kw)
    return res, asked


# ---------------------------------------------------------------- Deb's rules
class TestDeb:
    def test_feasible_beats_infeasible_even_with_worse_cost(self):
        assert deb_better(100.0, 0.0, -100.0, 1e-12)
        assert not deb_better(-100.0, 1e-12, 100.0, 0.0)

    def test_two_feasible_compare_by_cost(self):
        assert deb_better(1.0, 0.0, 2.0, 0.0)
        assert not deb_better(2.0, 0.0, 1.0, 0.0)

    def test_two_infeasible_compare_by_violation_not_cost(self):
        assert deb_better(1e9, 0.5, -1e9, 0.6)
        assert not deb_better(-1e9, 0.6, 1e9, 0.5)

    def test_equal_violation_tie_broken_by_cost(self):
        assert deb_better(1.0, 0.3, 2.0, 0.3)
        assert not deb_better(2.0, 0.3, 1.0, 0.3)

    def test_strict_equal_is_not_better(self):
        for c, v in [(1.0, 0.0), (1.0, 2.0), (math.inf, math.inf)]:
            assert not deb_better(c, v, c, v)

    def test_elementwise_and_broadcast(self):
        ca = np.array([1.0, 5.0, 3.0, 0.0])
        va = np.array([0.0, 0.0, 1.0, 2.0])
        cb = np.array([2.0, 1.0, 0.0, 0.0])
        vb = np.array([0.0, 1.0, 2.0, 1.0])
        out = deb_better(ca, va, cb, vb)
        assert out.dtype == bool
        assert out.tolist() == [True, True, True, False]
        assert deb_better(ca, va, 10.0, 0.0).tolist() == [True, True, False, False]

    def test_order(self):
        cost = np.array([5.0, 1.0, -10.0, 3.0, 0.0, 2.0])
        viol = np.array([0.0, 0.0, 2.0, 0.0, 1.0, 1.0])
        # feasible by cost: 1 (1.0), 3 (3.0), 0 (5.0); infeasible by violation then cost: 4, 5, 2
        assert deb_order(cost, viol).tolist() == [1, 3, 0, 4, 5, 2]

    def test_order_consistent_with_better(self):
        rng = np.random.default_rng(3)
        cost = rng.integers(0, 4, 40).astype(float)
        viol = np.where(rng.random(40) < 0.5, 0.0, rng.integers(1, 3, 40).astype(float))
        o = deb_order(cost, viol)
        # no later element is strictly better than an earlier one
        for a in range(len(o)):
            assert not np.any(deb_better(cost[o[a + 1:]], viol[o[a + 1:]], cost[o[a]], viol[o[a]]))


# ---------------------------------------------------------------- memory
class TestMemory:
    def test_weighted_lehmer_means(self):
        mf, mcr = np.full(3, 0.5), np.full(3, 0.5)
        sf, scr, imp = np.array([0.2, 0.8]), np.array([0.1, 0.9]), np.array([1.0, 3.0])
        update_memory(mf, mcr, 1, sf, scr, imp)
        w = imp / imp.sum()
        assert mf[1] == pytest.approx((w * sf ** 2).sum() / (w * sf).sum())
        assert mcr[1] == pytest.approx((w * scr ** 2).sum() / (w * scr).sum())
        assert mf[[0, 2]].tolist() == [0.5, 0.5] and mcr[[0, 2]].tolist() == [0.5, 0.5]

    def test_terminal_cr_when_all_successful_cr_zero_and_sticky(self):
        mf, mcr = np.full(2, 0.5), np.full(2, 0.5)
        update_memory(mf, mcr, 0, np.array([0.5, 0.7]), np.array([0.0, 0.0]), np.array([1.0, 1.0]))
        assert mcr[0] == TERMINAL_CR
        update_memory(mf, mcr, 0, np.array([0.5]), np.array([0.9]), np.array([1.0]))
        assert mcr[0] == TERMINAL_CR  # stays terminal
        assert mcr[1] == 0.5

    def test_infinite_improvements_share_the_weight(self):
        mf, mcr = np.full(1, 0.5), np.full(1, 0.5)
        update_memory(mf, mcr, 0, np.array([0.2, 0.6, 0.9]), np.array([0.3, 0.6, 0.9]),
                      np.array([np.inf, 1.0, np.inf]))
        assert mf[0] == pytest.approx((0.2 ** 2 + 0.9 ** 2) / (0.2 + 0.9))
        assert np.isfinite(mcr[0])

    def test_terminal_memory_gives_cr_zero_one_component_changes(self):
        D = 6
        opt = LshadeCop(-np.ones(D), np.ones(D), max_nfe=10_000, rng=np.random.default_rng(0))
        X = opt.ask()
        opt.tell(*sphere(np.zeros(D))(X))
        opt.memory_cr[:] = TERMINAL_CR
        U = opt.ask()
        changed = (U != opt.population).sum(axis=1)
        assert np.all(changed <= 1) and changed.mean() > 0.9
        assert np.all(opt._trial_cr == 0.0)

    def test_sampled_parameters_in_range(self):
        opt = LshadeCop(-np.ones(4), np.ones(4), max_nfe=10_000, rng=np.random.default_rng(1))
        opt.tell(*sphere(np.zeros(4))(opt.ask()))
        opt.memory_f[:] = 0.05  # many Cauchy draws <= 0 have to be redrawn
        opt.ask()
        assert np.all(opt._trial_f > 0) and np.all(opt._trial_f <= 1)
        assert np.all(opt._trial_cr >= 0) and np.all(opt._trial_cr <= 1)


# ---------------------------------------------------------------- protocol and bookkeeping
def test_determinism_same_seed_same_run():
    lo, hi = -5 * np.ones(5), 5 * np.ones(5)
    runs = [run_recording(constrained_sphere, lo, hi, max_nfe=3000, rng=np.random.default_rng(42))
            for _ in range(2)]
    (r1, a1), (r2, a2) = runs
    np.testing.assert_array_equal(r1.x, r2.x)
    assert r1.cost == r2.cost and r1.violation == r2.violation
    assert len(a1) == len(a2) and all(np.array_equal(x, y) for x, y in zip(a1, a2))
    r3, _ = run_recording(constrained_sphere, lo, hi, max_nfe=3000, rng=np.random.default_rng(43))
    assert not np.array_equal(r1.x, r3.x)


@pytest.mark.parametrize("max_nfe", [1, 50, 117, 118, 234, 1000, 1234, 5001])
def test_respects_max_nfe_exactly(max_nfe):
    D = 13
    lo, hi = -np.ones(D), np.ones(D)
    res, asked = run_recording(constrained_sphere, lo, hi, max_nfe=max_nfe,
                               rng=np.random.default_rng(0), pop_init=117)
    assert sum(len(a) for a in asked) == max_nfe
    assert res.nfe == max_nfe and res.optimizer.done
    assert len(asked[0]) == min(117, max_nfe)
    assert all(len(a) <= len(asked[0]) for a in asked)
    with pytest.raises(RuntimeError):
        res.optimizer.ask()


def test_last_generation_is_cut_to_the_budget():
    opt = LshadeCop(-np.ones(2), np.ones(2), max_nfe=50, rng=np.random.default_rng(0), pop_init=20)
    sizes = []
    while not opt.done:
        X = opt.ask()
        sizes.append(len(X))
        opt.tell(*constrained_sphere(X))
    assert sum(sizes) == 50 and sizes[0] == 20 and sizes[-1] < opt.planned_pop_size(sum(sizes[:-1]))


def test_bounds_never_violated():
    # optimum far outside the box pulls the mutants out of it; one degenerate dimension
    lo = np.array([-1.0, 0.0, 2.0, -3.0])
    hi = np.array([1.0, 1e-9, 2.0, 3.0])
    res, asked = run_recording(sphere([50.0, -50.0, 50.0, 1e6]), lo, hi, max_nfe=4000,
                               rng=np.random.default_rng(5))
    allx = np.concatenate(asked)
    assert np.all(allx >= lo) and np.all(allx <= hi)
    assert np.all(res.optimizer.archive >= lo) and np.all(res.optimizer.archive <= hi)
    np.testing.assert_allclose(res.x, [1.0, 0.0, 2.0, 3.0], atol=1e-6)


def test_population_shrinks_linearly_to_pop_min():
    D, n0, max_nfe = 13, 117, 6000
    opt = LshadeCop(-np.ones(D), np.ones(D), max_nfe=max_nfe, rng=np.random.default_rng(2), pop_init=n0)
    sizes = []
    while not opt.done:
        opt.tell(*constrained_sphere(opt.ask()))
        if opt.generation > 0:
            expected = max(4, math.floor(n0 + (4 - n0) * opt.nfe / max_nfe + 0.5))
            assert opt.pop_size == expected
            assert len(opt.archive) <= math.floor(2.6 * opt.pop_size + 0.5)
            assert len(opt.population_cost) == len(opt.population_violation) == opt.pop_size
        sizes.append(opt.pop_size)
    assert sizes[0] == n0 and sizes[-1] == 4
    assert all(a >= b for a, b in zip(sizes, sizes[1:]))


def test_lpsr_drops_the_worst_by_deb_order():
    D = 3
    opt = LshadeCop(-np.ones(D), np.ones(D), max_nfe=400, rng=np.random.default_rng(0), pop_init=40)
    opt.tell(*constrained_sphere(opt.ask()))
    X = opt.ask()
    c, v = constrained_sphere(X)
    # merged (after selection) population before reduction
    old_c, old_v = opt.population_cost.copy(), opt.population_violation.copy()
    keep_child = ~deb_better(old_c, old_v, c, v)
    merged_c = np.where(keep_child, c, old_c)
    merged_v = np.where(keep_child, v, old_v)
    opt.tell(c, v)
    n = opt.pop_size
    assert n < 40
    best = deb_order(merged_c, merged_v)[:n]
    assert sorted(zip(opt.population_violation, opt.population_cost)) == \
        sorted(zip(merged_v[best], merged_c[best]))


def test_ties_replace_parent_without_success():
    opt = LshadeCop(-np.ones(3), np.ones(3), max_nfe=10_000, rng=np.random.default_rng(0), pop_init=30)
    X = opt.ask()
    opt.tell(np.zeros(len(X)), np.zeros(len(X)))
    U = opt.ask()
    opt.tell(np.zeros(len(U)), np.zeros(len(U)))
    np.testing.assert_array_equal(opt.population, U[: opt.pop_size])  # nothing dropped yet at 30
    assert len(opt.archive) == 0
    assert opt.memory_f.tolist() == [0.5] * 6 and opt.memory_pos == 0


def test_success_archives_parents_and_updates_memory():
    opt = LshadeCop(-np.ones(3), np.ones(3), max_nfe=10_000, rng=np.random.default_rng(0), pop_init=30)
    X = opt.ask()
    opt.tell(np.ones(len(X)), np.full(len(X), 2.0))  # every parent infeasible
    U = opt.ask()
    v = np.where(np.arange(len(U)) < 10, 0.0, 3.0)  # 10 feasible children, 20 worse ones
    opt.tell(np.full(len(U), 7.0), v)
    np.testing.assert_array_equal(opt.archive, X[:10])
    assert opt.memory_pos == 1 and opt.memory_f[0] != 0.5
    np.testing.assert_array_equal(opt.population[:10], U[:10])
    np.testing.assert_array_equal(opt.population[10:], X[10:])
    assert opt.best_violation == 0.0 and opt.best_cost == 7.0


def test_initial_population_is_used_and_filled():
    D = 4
    lo, hi = np.zeros(D), np.ones(D)
    rows = np.array([[0.5] * D, [0.25] * D, [2.0, -1.0, 0.5, 0.5]])
    opt = LshadeCop(lo, hi, max_nfe=1000, rng=np.random.default_rng(0), pop_init=20, initial_population=rows)
    X = opt.ask()
    assert X.shape == (20, D)
    np.testing.assert_array_equal(X[:2], rows[:2])
    np.testing.assert_array_equal(X[2], [1.0, 0.0, 0.5, 0.5])  # clipped into the box
    assert np.all((X >= lo) & (X <= hi))
    # without pop_init the rows are the whole first population
    opt = LshadeCop(lo, hi, max_nfe=1000, rng=np.random.default_rng(0), initial_population=np.full((8, D), 0.3))
    np.testing.assert_array_equal(opt.ask(), np.full((8, D), 0.3))
    with pytest.raises(ValueError):
        LshadeCop(lo, hi, max_nfe=100, rng=np.random.default_rng(0), pop_init=5,
                  initial_population=np.zeros((6, D)))


def test_protocol_errors_and_nan():
    opt = LshadeCop([-1, -1], [1, 1], max_nfe=500, rng=np.random.default_rng(0))
    with pytest.raises(RuntimeError):
        opt.tell([0.0], [0.0])
    X = opt.ask()
    with pytest.raises(RuntimeError):
        opt.ask()
    with pytest.raises(ValueError):
        opt.tell(np.zeros(len(X) - 1), np.zeros(len(X) - 1))
    with pytest.raises(ValueError):
        opt.tell(np.zeros(len(X)), -np.ones(len(X)))
    # NaN counts as +inf and does not break the run
    c = (X ** 2).sum(1)
    c[::3] = np.nan
    opt.tell(c, np.zeros(len(X)))
    while not opt.done:
        U = opt.ask()
        c, v = (U ** 2).sum(1), np.zeros(len(U))
        c[::4] = np.nan
        v[1::4] = np.nan
        opt.tell(c, v)
    assert np.isfinite(opt.best_cost) and opt.best_violation == 0.0


def test_reaches_feasibility_from_infeasible_start():
    D = 6
    lo, hi = -5 * np.ones(D), 5 * np.ones(D)
    init = np.full((60, D), -4.0) + np.random.default_rng(0).random((60, D))  # all infeasible
    res = minimize(constrained_sphere, lo, hi, max_nfe=20_000, rng=np.random.default_rng(0),
                   pop_init=60, initial_population=init)
    assert res.feasible
    assert res.cost == pytest.approx(1.0, rel=1e-6)


def test_callback_can_stop():
    res = minimize(constrained_sphere, -np.ones(2), np.ones(2), max_nfe=10_000,
                   rng=np.random.default_rng(0), callback=lambda opt: opt.generation >= 3)
    assert res.generations == 3 and res.nfe < 10_000


# ---------------------------------------------------------------- property test
@settings(max_examples=30, deadline=None)
@given(
    d=st.integers(1, 5),
    seed=st.integers(0, 2 ** 32 - 1),
    data=st.data(),
)
def test_sphere_in_random_box_improves_and_stays_inside(d, seed, data):
    flt = st.floats(-100, 100, allow_nan=False, allow_infinity=False)
    lo = np.array(data.draw(st.lists(flt, min_size=d, max_size=d)))
    width = np.array(data.draw(st.lists(st.floats(1e-3, 50), min_size=d, max_size=d)))
    hi = lo + width
    center = np.array(data.draw(st.lists(st.floats(-200, 200), min_size=d, max_size=d)))
    max_nfe = data.draw(st.integers(100 * d + 200, 200 * d + 400))
    res, asked = run_recording(sphere(center), lo, hi, max_nfe=max_nfe, rng=np.random.default_rng(seed))
    allx = np.concatenate(asked)
    assert np.all(allx >= lo) and np.all(allx <= hi)
    assert np.all(res.x >= lo) and np.all(res.x <= hi)
    assert sum(len(a) for a in asked) == max_nfe
    init_best = ((asked[0] - center) ** 2).sum(1).min()
    assert res.cost <= init_best
    assert res.cost < init_best or init_best == 0.0
    assert res.cost == pytest.approx(((res.x - center) ** 2).sum())


# ---------------------------------------------------------------- CEC 2006 validation (pymoo)
# published optima (Liang et al. 2006)
CEC = [
    ("g6", -6961.81388, 20_000),
    ("g7", 24.3062091, 100_000),
    ("g9", 680.6300573, 50_000),
    ("g10", 7049.248021, 200_000),
]


@pytest.mark.parametrize("name,f_star,budget", CEC, ids=[c[0] for c in CEC])
def test_cec2006(name, f_star, budget):
    problems = pytest.importorskip("pymoo.problems", reason="pymoo is not installed")
    p = problems.get_problem(name)

    def fun(X):
        F, G = p.evaluate(X, return_values_of=["F", "G"])
        return F[:, 0], np.maximum(0.0, G).sum(axis=1)

    t0 = time.perf_counter()
    res = minimize(fun, p.xl, p.xu, max_nfe=budget, rng=np.random.default_rng(1))
    elapsed = time.perf_counter() - t0
    err = abs(res.cost - f_star) / abs(f_star)
    print(f"{name}: nfe={res.nfe} f={res.cost:.7f} viol={res.violation} rel_err={err:.2e} {elapsed:.2f}s")
    assert res.nfe == budget
    assert res.violation == 0.0
    assert err <= 1e-3
