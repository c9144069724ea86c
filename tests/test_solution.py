"""The coordinator's incremental complete-solution evaluation equals the from-scratch one."""
import numpy as np
import pytest

from common.curves.encoding import Curve
from common.planner.scenario_geometry import ScenarioGeometry
from common.planner.problem import evaluate_solution
from common.world.scenario import load_scenario
from common.planner.solution import SolutionEvaluator


def _random_solution(geometry: ScenarioGeometry, rng) -> list[Curve]:
    curves = []
    for enc in geometry.encodings:
        x = rng.uniform(enc.lower, enc.upper)
        x[: 2 * enc.n_free] *= rng.uniform(0.0, 0.5)   # some near the straight line, some not
        curves.append(enc.curve(x, enc.straight_reference()))
    return curves


@pytest.mark.parametrize("name", ["scenario1-4", "scenario2"])
def test_incremental_solution_matches_from_scratch(name):
    geometry = ScenarioGeometry(load_scenario(name))
    evaluator = SolutionEvaluator(geometry)
    rng = np.random.default_rng(7)
    curves = _random_solution(geometry, rng)
    violated = 0
    for trial in range(12):
        # change one robot at a time, as the acceptance rule does, so the caches are exercised
        robot = trial % len(curves)
        curves[robot] = _random_solution(geometry, rng)[robot]
        if trial % 4 == 3:  # and sometimes a robot slower than all others (a new latest arrival)
            c, enc = curves[robot], geometry.encodings[robot]
            curves[robot] = Curve(c.control_points, c.weights,
                                  float(enc.lower[enc.speed_index]), c.departure)
        scratch = evaluate_solution(geometry, curves)
        terms = evaluator.evaluate(curves)
        expected_v = np.array([float(e.violation[0]) for e in scratch])
        expected_c = np.array([float(e.cost[0]) for e in scratch])
        np.testing.assert_allclose(terms.costs, expected_c, rtol=1e-12)
        np.testing.assert_allclose(terms.violations, expected_v, rtol=1e-9, atol=1e-12)
        assert (np.array(terms.violations) == 0.0).tolist() == (expected_v == 0.0).tolist()
        violated += terms.violation > 0
    assert violated  # the comparison covered colliding solutions, not only zeros


def test_head_on_pair_collides_and_violation_is_symmetric():
    geometry = ScenarioGeometry(load_scenario("scenario1-2"))
    # the two robots swap places along the same straight line: they must meet
    curves = [e.straight_reference() for e in geometry.encodings]
    terms = SolutionEvaluator(geometry).evaluate(curves)
    assert terms.violations[0] > 0 and terms.violations[0] == terms.violations[1]
    scratch = evaluate_solution(geometry, curves)
    assert terms.violation == pytest.approx(sum(float(e.violation[0]) for e in scratch), rel=1e-9)


def _pairs_one_at_a_time(evaluator: SolutionEvaluator, curves: list[Curve]) -> list[float]:
    """Every robot's violation with its pair terms summed pair by pair (the N^2 loop)."""
    from common.planner.solution import _key
    import math
    keys = [_key(c) for c in curves]
    own = [evaluator._own_terms(i, keys[i], c) for i, c in enumerate(curves)]
    steps = math.ceil(max(o.arrival for o in own) / evaluator.dt) + 1
    total = np.zeros(len(curves))
    for i in range(len(curves)):
        for j in range(i + 1, len(curves)):
            head, rest, k_both = evaluator._pair(i, keys[i], own[i], j, keys[j], own[j])
            total[i] += head + (steps - k_both) * rest
            total[j] += head + (steps - k_both) * rest
    return [o.violation + float(p) for o, p in zip(own, total)]


def test_row_updates_equal_full_reevaluation_bit_for_bit():
    """The coordinator's pattern: a candidate replaces one robot, is accepted or not (then the
    next trial reverts it), sometimes with a new latest arrival; every result equals a fresh
    evaluator's and the pair-by-pair sum exactly."""
    geometry = ScenarioGeometry(load_scenario("scenario1-8"))
    incremental = SolutionEvaluator(geometry)
    rng = np.random.default_rng(11)
    accepted = _random_solution(geometry, rng)
    incremental.evaluate(accepted)
    for trial in range(24):
        robot = int(rng.integers(len(accepted)))
        candidate = _random_solution(geometry, rng)[robot]
        if trial % 5 == 4:
            enc = geometry.encodings[robot]
            candidate = Curve(candidate.control_points, candidate.weights,
                              float(enc.lower[enc.speed_index]), candidate.departure)
        curves = list(accepted)
        curves[robot] = candidate
        terms = incremental.evaluate(curves)
        fresh = SolutionEvaluator(geometry).evaluate(curves)
        assert terms.violations == fresh.violations and terms.costs == fresh.costs
        assert terms.violations == _pairs_one_at_a_time(SolutionEvaluator(geometry), curves)
        if rng.random() < 0.5:
            accepted = curves
    again = incremental.evaluate(accepted)
    assert again.violations == SolutionEvaluator(geometry).evaluate(accepted).violations


def test_far_apart_robots_pairs_are_skipped_exactly():
    """In a 16-robot arena most pairs never come near each other: their pair terms are left out
    (the boxes of their positions are farther apart than the separation), and every robot's
    violation still equals the from-scratch evaluation's."""
    from benchmarks.scenarios import generated_scenario_dict
    from common.world.scenario import scenario_from_dict
    geometry = ScenarioGeometry(scenario_from_dict(generated_scenario_dict(16), file="<gen>"))
    evaluator = SolutionEvaluator(geometry)
    rng = np.random.default_rng(3)
    curves = _random_solution(geometry, rng)
    for trial in range(6):
        curves[trial] = _random_solution(geometry, rng)[trial]
        scratch = evaluate_solution(geometry, curves)
        terms = evaluator.evaluate(curves)
        np.testing.assert_allclose(terms.violations,
                                   [float(e.violation[0]) for e in scratch], rtol=1e-12,
                                   atol=1e-12)
    skipped = sum(v == (0.0, 0.0, v[2]) for v in evaluator._pairs.values())
    assert skipped > len(evaluator._pairs) // 3
