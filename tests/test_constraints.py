"""A constraint is one entry of `constraints.CONSTRAINTS`: adding one there (its name, weight
and measure) is all it takes for the problem, the ranking, the coordinator's complete
solutions and a run to honour it."""
import dataclasses

import numpy as np
import pytest

from common.planner import constraints
from common.planner.coevolution import Coevolution, InProcessPool, run_coevolution
from common.planner.constraints import CONSTRAINTS, Constraint, ranking_weights
from common.planner.search.ranking import DebRules, EpsilonLevels
from common.planner.problem import Evaluation, RobotProblem, evaluate_solution
from common.planner.scenario_geometry import ScenarioGeometry
from common.planner.solution import SolutionEvaluator
from common.world.scenario import load_scenario
from test_solution import _random_solution

CAP = 0.07   # m/s, under the paper robots' v_pref = v_max = 0.1


def _speed_cap(sample) -> np.ndarray:
    return np.maximum(0.0, sample.speed - CAP)


def _arrival_order(sample) -> np.ndarray:
    """(P, J): how much less than 1 s after each lower-numbered robot a candidate arrives (a
    term only the higher-numbered robot of a pair sees)."""
    problem = sample.problem
    others = np.array([o.arrival for o in problem.others])
    before = np.array([j < problem.index for j in problem.others_index], dtype=bool)
    return np.where(before, np.maximum(0.0, others + 1.0 - sample.arrival[:, None]), 0.0)


SPEED_CAP = Constraint("speed_cap", "h3", False, f"speed at most {CAP} m/s", _speed_cap,
                       lambda scenario: 3.0)
ARRIVAL_ORDER = Constraint("arrival_order", "h4", True,
                           "arrive at least 1 s after every lower-numbered robot", _arrival_order)


def _plan(scenario) -> tuple[Coevolution, dict]:
    co = Coevolution(scenario)
    run_coevolution(co, InProcessPool(scenario))
    return co, co.plan()


def test_the_built_in_constraints_are_the_paper_s_three():
    assert [(c.field, c.symbol, c.pairwise) for c in CONSTRAINTS] == [
        ("clearance", "h0", False), ("curvature", "h1", False), ("temporal", "h2", True)]


def test_an_added_own_constraint_is_measured_summed_and_weighted(monkeypatch):
    monkeypatch.setattr(constraints, "CONSTRAINTS", CONSTRAINTS + (SPEED_CAP,))
    scenario = load_scenario("scenario1-2")
    geometry = ScenarioGeometry(scenario)
    enc = geometry.encodings[0]
    ref = enc.straight_reference()
    problem = RobotProblem(geometry, 0, ref, {1: geometry.encodings[1].straight_reference()})
    x = np.tile(enc.encode_at_reference(ref), (3, 1))
    x[:, enc.speed_index] = [0.05, 0.07, 0.1]
    ev = problem.evaluate(x)
    np.testing.assert_allclose(ev.terms["speed_cap"], [0.0, 0.0, 0.03], atol=1e-12)
    np.testing.assert_allclose(
        ev.violation, ev.clearance + ev.curvature + ev.temporal + ev.terms["speed_cap"])
    np.testing.assert_allclose(ev.own, ev.clearance + ev.curvature + ev.terms["speed_cap"])
    assert ranking_weights(scenario)["speed_cap"] == 3.0
    np.testing.assert_allclose(DebRules(ranking_weights(scenario))(ev),
                               ev.violation + 2.0 * ev.terms["speed_cap"])


def test_a_run_honours_an_added_constraint(monkeypatch):
    scenario = load_scenario("scenario1-2").with_planner(seed=1, epochs=4)
    co, plan = _plan(scenario)
    assert co.violation == 0.0 and max(r["speed"] for r in plan["robots"]) > CAP + 0.01
    monkeypatch.setattr(constraints, "CONSTRAINTS", CONSTRAINTS + (SPEED_CAP,))
    co, plan = _plan(scenario)
    assert co.violation == 0.0
    assert max(r["speed"] for r in plan["robots"]) <= CAP


def test_an_added_pairwise_constraint_reaches_the_coordinator(monkeypatch):
    """The coordinator's incremental complete solution charges it as the problems do, to each
    robot its own side of the pair."""
    monkeypatch.setattr(constraints, "CONSTRAINTS", CONSTRAINTS + (ARRIVAL_ORDER,))
    geometry = ScenarioGeometry(load_scenario("scenario1-4"))
    evaluator = SolutionEvaluator(geometry)
    rng = np.random.default_rng(3)
    curves = [e.straight_reference() for e in geometry.encodings]   # symmetric: same arrivals
    gaps = 0.0
    for trial in range(8):
        if trial:   # then one robot at a time, as the acceptance rule changes them
            curves[trial % len(curves)] = _random_solution(geometry, rng)[trial % len(curves)]
        scratch = evaluate_solution(geometry, curves)
        np.testing.assert_allclose(evaluator.evaluate(curves).violations,
                                   [float(e.violation[0]) for e in scratch], rtol=1e-9)
        gaps += sum(float(e.terms["arrival_order"][0]) for e in scratch)
        assert float(scratch[0].terms["arrival_order"][0]) == 0.0   # robot 0 follows no one
        for e in scratch:
            np.testing.assert_allclose(e.pairs.sum(axis=1), e.pairwise)
            np.testing.assert_allclose(e.pairwise, e.temporal + e.terms["arrival_order"])
    assert gaps > 0.0   # the added term was charged, not only zeros compared


@pytest.mark.parametrize("pairwise", [False, True])
def test_a_problem_without_other_robots_measures_zero_pairwise(pairwise, monkeypatch):
    added = ARRIVAL_ORDER if pairwise else SPEED_CAP
    monkeypatch.setattr(constraints, "CONSTRAINTS", CONSTRAINTS + (added,))
    geometry = ScenarioGeometry(load_scenario("scenario1-2"))
    ref = geometry.encodings[1].straight_reference()
    ev = RobotProblem(geometry, 1, ref, {}).evaluate(geometry.encodings[1].encode_at_reference(ref))
    assert ev.pairs.shape == (1, 0) and ev.pairwise[0] == 0.0
    assert ev.terms[added.field].shape == (1,) and ev.violation[0] == ev.own[0]
    assert (ev.terms[added.field][0] > 0.0) == (not pairwise)   # at v_pref 0.1 > CAP


def test_a_removed_constraint_is_charged_nowhere(monkeypatch):
    """Two robots swapping along one line collide; without h2 in CONSTRAINTS neither the
    problems nor the coordinator charge it."""
    geometry = ScenarioGeometry(load_scenario("scenario1-2"))
    curves = [e.straight_reference() for e in geometry.encodings]
    assert SolutionEvaluator(geometry).evaluate(curves).violation > 0.0
    monkeypatch.setattr(constraints, "CONSTRAINTS",
                        tuple(c for c in CONSTRAINTS if c.field != "temporal"))
    scratch = evaluate_solution(geometry, curves)
    assert [float(e.violation[0]) for e in scratch] == [0.0, 0.0]
    assert "temporal" not in scratch[0].terms and scratch[0].pairs.shape == (1, 1)
    assert SolutionEvaluator(geometry).evaluate(curves).violation == 0.0


def test_an_epsilon_level_splits_own_and_weighted_pairwise_terms(monkeypatch):
    """With h2 weighted 2, the accepted curve's own part is its clearance alone (1.0), not
    what is left of the ranked violation after the unweighted h2."""
    h2 = dataclasses.replace(CONSTRAINTS[2], weight=lambda scenario: 2.0)
    monkeypatch.setattr(constraints, "CONSTRAINTS", CONSTRAINTS[:2] + (h2,))
    scenario = load_scenario("scenario1-2").with_planner(epsilon_cost_cap=100.0,
                                                         epsilon_pairwise=True)
    pairs = np.array([[2.0], [0.4], [0.4]])
    ev = Evaluation.of(np.array([10.0, 10.0, 10.0]),
                       {"clearance": np.array([1.0, 0.4, 0.8]), "curvature": np.zeros(3),
                        "temporal": pairs[:, 0]},
                       length=np.zeros(3), travel_time=np.zeros(3), pairs=pairs)
    levels = EpsilonLevels(DebRules(ranking_weights(scenario)), 0.5, scenario.planner)
    ranked = levels(ev)
    assert levels.level.own == pytest.approx(0.5)      # 0.5 x h0 of the accepted curve
    assert levels.level.total == pytest.approx(2.5)    # 0.5 x (h0 + 2 h2)
    # row 1 keeps 0.4 of h0 and 0.4 of h2: within; row 2 keeps 0.8 of h0: not within
    assert ranked[1] == 0.0 and ranked[2] > 0.0
