"""Departure times (mapp-plan/1 `departure`): a robot waits at its start, then drives its path.

The dense check (common.plans.validate) must model the wait, the planner's three evaluations of it
(compiled kernels, numpy reference, the coordinator's SolutionEvaluator) must agree, and the
planner must use a departure where no route and constant speed can give way.
"""
from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from common.planner.agent import AgentCore
from common.planner.coevolution import Coevolution, InProcessPool, run_coevolution
from common.curves.encoding import Curve
from common.world.model import PlannerConfig, Robot, Scenario, Workspace
from common.plans.plan import make_plan
from common.planner.problem import RobotProblem, evaluate_solution
from benchmarks.numpy_evaluator import NumpyEvaluator
from common.planner.scenario_geometry import ScenarioGeometry
from common.world.scenario import load_scenario, scenario_from_dict
from common.planner.solution import SolutionEvaluator
from common.plans.validate import validate_plan
from coordinator.outputs import build_plan
from helpers import mapp
from test_compiled import assert_same

pytestmark = pytest.mark.timeout(600)


def crossing(b_start: tuple, b_goal: tuple, a_start=(-0.6, 0.0, 0.0)) -> Scenario:
    """Two paper robots on straight lines: a along y = 0 (left to right), b along x = 0."""
    robots = (Robot("a", a_start, (1.5, 0.0, 0.0)), Robot("b", b_start, b_goal))
    return Scenario("crossing", Workspace(-2.0, -1.2, 2.0, 1.2), (), robots, PlannerConfig())


def straight_plan(scenario: Scenario, departures: list[float]) -> dict:
    """Both robots on their straight reference at v_max, leaving at `departures`."""
    geometry = ScenarioGeometry(scenario)
    curves = [dataclasses.replace(enc.straight_reference(), speed=r.v_max, departure=d)
              for enc, r, d in zip(geometry.encodings, scenario.robots, departures)]
    lengths = [geometry.trajectory(i, c).length for i, c in enumerate(curves)]
    return make_plan(scenario, curves, lengths, seed=1, feasible=True, cost=0.0, violation=0.0)


def test_waiting_lets_a_crossing_robot_pass_behind():
    """a reaches the crossing at about t = 6 s; b, leaving at once, is there at the same time.
    Leaving at 10 s it crosses 10 s after a: the dense check must see both."""
    scenario = crossing((0.0, -0.6, math.pi / 2), (0.0, 0.6, math.pi / 2))
    at_once = validate_plan(straight_plan(scenario, [0.0, 0.0]), scenario)
    assert [v.kind for v in at_once.violations] == ["separation"]
    assert 4.0 < at_once.violations[0].time < 8.0
    later = straight_plan(scenario, [0.0, 10.0])
    assert later["robots"][1]["departure"] == 10.0 and "departure" not in later["robots"][0]
    assert validate_plan(later, scenario).feasible


def test_a_waiting_robot_occupies_its_start():
    """b starts 0.15 m beside a's line (0.215 m needed) and drives away: leaving at once it is
    gone when a passes (t ~ 6 s), waiting 20 s it stands in a's way."""
    scenario = crossing((0.0, -0.15, -math.pi / 2), (0.0, -1.0, -math.pi / 2))
    assert validate_plan(straight_plan(scenario, [0.0, 0.0]), scenario).feasible
    waiting = validate_plan(straight_plan(scenario, [0.0, 20.0]), scenario)
    assert [v.kind for v in waiting.violations] == ["separation"]
    v = waiting.violations[0]
    assert 4.0 < v.time < 8.0 and abs(v.where[0]) < 0.3     # at b's start, while b waits there


def test_a_robot_that_has_arrived_stays_at_its_goal():
    """b arrives early at a goal 0.15 m beside a's line; a passes it much later."""
    scenario = crossing((0.0, -1.0, math.pi / 2), (0.0, -0.15, math.pi / 2),
                        a_start=(-1.8, 0.0, 0.0))
    rep = validate_plan(straight_plan(scenario, [0.0, 0.0]), scenario)
    assert [v.kind for v in rep.violations] == ["separation"] and rep.violations[0].time > 12.0


def test_mapp_validate_judges_a_departure(tmp_path):
    scenario = crossing((0.0, -0.6, math.pi / 2), (0.0, 0.6, math.pi / 2))
    path = tmp_path / "plan.json"
    for departures, code in (([0.0, 10.0], 0), ([0.0, 0.0], 1), ([0.0, 20.0], 0)):
        path.write_text(json.dumps(straight_plan(scenario, departures)))
        proc = mapp("validate", str(path))
        assert proc.returncode == code, (departures, proc.stdout + proc.stderr)


def with_departures(name: str) -> Scenario:
    return load_scenario(name).with_planner(departures=True)


@pytest.mark.parametrize("name", ["scenario1-4", "scenario2"])
def test_compiled_numpy_and_solution_evaluator_agree_with_departures(name):
    """Candidates with random departures (the explicit memory's and uniform ones), against
    others that wait too: the three evaluations give the same h2, pair by pair."""
    scenario = with_departures(name)
    geometry = ScenarioGeometry(scenario)
    rng = np.random.default_rng(5)
    n = len(scenario.robots)
    others = {}
    for j, enc in enumerate(geometry.encodings):
        assert enc.departs and enc.dimension == 3 * enc.n_free + 2
        ref = enc.straight_reference()
        others[j] = dataclasses.replace(ref, departure=float(rng.uniform(0, 15)))
    waited = 0
    for robot in range(n):
        core = AgentCore(scenario, robot, geometry)
        ref = others[robot]
        lo, hi = core._bounds(1)
        x = np.vstack([core.explicit_memory(ref, rng, 60, epoch=1),
                       rng.uniform(lo, hi, size=(40, len(lo)))])
        problem = RobotProblem(geometry, robot, ref, others)
        a, b = problem.evaluate(x), NumpyEvaluator(problem).evaluate(x)
        assert_same(a, b)
        np.testing.assert_allclose(a.arrival, b.arrival, rtol=1e-12)
        waited += int(np.sum((x[:, -1] > 1.0) & (a.temporal > 0)))
        # the coordinator's incremental evaluator, on complete solutions with one row each
        evaluator = SolutionEvaluator(geometry)
        for row in range(0, len(x), 9):
            curves = [others[j] for j in range(n)]
            curves[robot] = problem.encoding.curve(x[row], ref)
            terms = evaluator.evaluate(curves)
            scratch = evaluate_solution(geometry, curves)
            np.testing.assert_allclose(terms.violations, [float(e.violation[0]) for e in scratch],
                                       rtol=1e-9, atol=1e-12)
            np.testing.assert_allclose(terms.costs, [float(e.cost[0]) for e in scratch],
                                       rtol=1e-12)
    assert waited > 0   # the comparison covered waiting candidates in conflict


def test_a_departure_of_zero_changes_nothing():
    """Without the variable (the paper's model) no robot waits; with it, a curve with
    departure 0 evaluates bit for bit as without."""
    scenario = load_scenario("scenario1-4").with_planner(departures=False)
    geometry = ScenarioGeometry(scenario)
    assert not any(enc.departs for enc in geometry.encodings)
    on = ScenarioGeometry(with_departures("scenario1-4"))
    refs = [enc.straight_reference() for enc in geometry.encodings]
    plain = RobotProblem(geometry, 0, refs[0], dict(enumerate(refs)))
    waiting = RobotProblem(on, 0, refs[0], dict(enumerate(refs)))
    x = plain.encoding.encode_at_reference(refs[0])[None]
    x_on = on.encodings[0].encode_at_reference(refs[0])[None]
    assert x_on.shape[1] == x.shape[1] + 1 and x_on[0, -1] == 0.0
    a, b = plain.evaluate(x), waiting.evaluate(x_on)
    for name in ("cost", "violation", "temporal", "travel_time"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name


ALCOVE = {
    # a drives the length of a corridor too narrow to pass in; b starts in a dead-end alcove
    # halfway along (too narrow to turn round in) and must drive towards a's start: it can
    # only come out once a has passed the alcove.
    "name": "alcove-wait",
    "workspace": {"xmin": -2.0, "ymin": -0.2, "xmax": 2.0, "ymax": 0.9},
    "obstacles": [{"polygon": [[-2.0, 0.2], [-0.17, 0.2], [-0.17, 0.9], [-2.0, 0.9]]},
                  {"polygon": [[0.17, 0.2], [2.0, 0.2], [2.0, 0.9], [0.17, 0.9]]}],
    "robots": [{"id": "a", "start": [-1.8, 0.0, 0.0], "goal": [1.8, 0.0, 0.0]},
               {"id": "b", "start": [0.0, 0.6, -math.pi / 2], "goal": [-1.5, 0.0, math.pi]}],
}


def test_the_planner_lets_a_robot_wait_where_it_must():
    scenario = scenario_from_dict(ALCOVE, file="<alcove>")
    geometry = ScenarioGeometry(scenario)
    assert all(enc.departs for enc in geometry.encodings)
    coevo = run_coevolution(Coevolution(scenario), InProcessPool(scenario))
    plan = build_plan(coevo)
    assert plan["feasible"] and plan["dense_check"]["passed"]
    a, b = plan["robots"]
    # b waits in the alcove until a has passed it (a leaves at once)
    assert b["departure"] > 5.0 and a.get("departure", 0.0) < b["departure"]
    assert validate_plan(plan, scenario).feasible
