"""How an agent ranks its candidates (common.planner.search.ranking): the epsilon levels of the first
epochs, pairwise or in sum, and their cost cap, on real agents of a head-on pair and on a
scripted batch."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from common.planner.agent import AgentCore
from common.planner.coevolution import Coevolution, InProcessPool, run_coevolution
from common.planner.messages import EvolveRequest
from common.planner.problem import Evaluation, evaluate_solution
from common.planner.search.ranking import EpsilonLevel
from common.world.model import PlannerConfig
from common.world.scenario import load_scenario


def scenario(name="scenario1-4", **planner):
    return load_scenario(name).with_planner(**planner)


def head_on(**planner):
    """Robots 5 and 6 of scenario 1: they swap ends along y = 0, nose to nose."""
    base = load_scenario("scenario1-8")
    pair = dataclasses.replace(base, name="head-on", robots=(base.robots[4], base.robots[5]))
    return pair.with_planner(**planner)


def test_epsilon_level_falls_linearly_to_deb_rules():
    from common.planner.search.ranking import epsilon_fraction
    cfg = scenario(epsilon_level=0.6, epsilon_epochs=3).planner
    assert [epsilon_fraction(cfg, e) for e in range(6)] == pytest.approx([0, 0.6, 0.4, 0.2, 0, 0])
    assert epsilon_fraction(scenario(epsilon_epochs=0).planner, 1) == 0.0
    # a short run keeps more than half of its epochs for Deb's rules alone
    short = [scenario(epsilon_level=0.6, epsilon_epochs=3, epochs=n).planner for n in (2, 3, 5)]
    assert [epsilon_fraction(c, e) for c in short for e in range(1, 4)] == pytest.approx(
        [0, 0, 0] + [0.6, 0, 0] + [0.6, 0.3, 0])


def test_within_epsilon_a_robot_leaves_part_of_a_conflict_and_moves_less():
    """Epoch 1, robot 0 against robot 1 on its straight line: Deb's rules alone remove the whole
    conflict; with an epsilon level the robot keeps a cheaper move that leaves at most that
    fraction of the violation, for robot 1 to remove its share."""
    results = {}
    for level in (0.0, 0.5):
        agents = [AgentCore(head_on(seed=1, epsilon_level=level), i) for i in range(2)]
        refs = [a.initial_reference() for a in agents]
        results[level] = agents[0].run(EvolveRequest(1, 0, refs[0], (refs[1],)))
    straight = evaluate_solution(agents[0].geometry, [r.curve for r in refs])[0]
    conflict = float(straight.violation[0])
    assert conflict > 0.5
    assert results[0.0].violation == 0.0
    assert 0.0 < results[0.5].violation <= 0.5 * conflict     # the reported, plain violation
    assert results[0.5].cost < results[0.0].cost


@pytest.mark.parametrize("pairwise", [False, True])
def test_a_pairwise_epsilon_level_shares_out_every_conflict(pairwise):
    """Epoch 1, robot 1 of scenario 1 against robots 3 (head-on) and 6 (crossing), level 0.5:
    in sum it may keep more than half of one conflict by clearing more of the other; pairwise
    it keeps at most half of each."""
    base = load_scenario("scenario1-8")
    trio = dataclasses.replace(base, name="trio", robots=tuple(base.robots[i] for i in (0, 2, 5)))
    sc = trio.with_planner(seed=1, epsilon_pairwise=pairwise)
    agents = [AgentCore(sc, i) for i in range(3)]
    refs = [a.initial_reference() for a in agents]
    result = agents[0].run(EvolveRequest(1, 0, refs[0], tuple(refs[1:])))

    def conflicts(curve):
        curves = [curve, refs[1].curve, refs[2].curve]
        return evaluate_solution(agents[0].geometry, curves)[0].pairs[0]

    before, after = conflicts(refs[0].curve), conflicts(result.curve)
    assert np.all(before > 2.0)
    assert np.all(after <= 0.5 * before) == pairwise
    assert after.sum() <= 0.5 * before.sum()


def test_an_epsilon_level_ranks_by_each_conflict_and_caps_the_cost():
    """Row 0 is the accepted curve (conflicts 2 and 2, level 0.5, cap 12 s); row 5 trades
    conflict for curvature, which the accepted curve had none of."""
    pairs = np.array([[2.0, 2.0], [1.0, 0.9], [0.2, 1.5], [0.0, 0.0], [0.9, 0.9], [0.5, 0.5]])
    curvature = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.9])
    h2 = pairs.sum(axis=1)
    ev = Evaluation.of(np.array([10.0, 10.5, 10.5, 13.0, 12.5, 10.2]),
                       {"clearance": np.zeros(6), "curvature": curvature, "temporal": h2},
                       length=np.zeros(6), travel_time=np.zeros(6), pairs=pairs)
    cfg = PlannerConfig(epsilon_cost_cap=2.0)
    for pairwise, expected in ((True, [4.0, 0.0, 1.7, 100.0, 51.8, 1.9]),
                               (False, [4.0, 0.0, 0.0, 100.0, 51.8, 0.0])):
        cfg_pairwise = dataclasses.replace(cfg, epsilon_pairwise=pairwise)
        level = EpsilonLevel.of_accepted(0.5, ev, ev.violation, cfg_pairwise, ev.pairwise)
        assert level.rank(ev, ev.violation, ev.pairwise) == pytest.approx(expected)


def test_in_an_epsilon_epoch_a_step_adds_at_most_the_cost_cap():
    """Epoch 1, robot 0 against robot 1 on its straight line: with a cap of 0.01 s the robot
    only edges away from the conflict, where without one it pays more to leave less of it. In
    an epoch of Deb's rules the cap does not apply and the robot clears the conflict."""
    def step(cap: float, epoch: int):
        agents = [AgentCore(head_on(seed=1, epsilon_cost_cap=cap), i) for i in range(2)]
        refs = [a.initial_reference() for a in agents]
        return agents[0].run(EvolveRequest(epoch, 0, refs[0], (refs[1],))), agents, refs

    tight, agents, refs = step(0.01, 1)
    loose, _, _ = step(100.0, 1)
    straight = evaluate_solution(agents[0].geometry, [r.curve for r in refs])[0]
    cost, conflict = float(straight.cost[0]), float(straight.violation[0])
    # the cap is soft by a hair (EpsilonLevel.rank: a penalty per second over it, and the
    # epsilon test sees violation plus penalty), so a step may overshoot it a little
    assert cost < tight.cost <= cost + 0.011 < loose.cost
    assert 0.0 < loose.violation < tight.violation < conflict
    deb, _, _ = step(0.01, 3)
    assert deb.violation == 0.0 and deb.cost > cost + 0.01


@pytest.mark.parametrize("level, shared", [(0.0, False), (0.5, True)])
def test_a_head_on_pair_shares_the_dodge_with_an_epsilon_level(level, shared):
    """Without the epsilon level one robot drives straight and the other takes the whole dodge;
    with it both give way, and the two paths together are shorter. (From the paper's start,
    each robot initialised alone: the default seed plan already resolves this pair at epoch 0,
    test_planning_quality.test_obstacle_free_seed_plan_passes_on_the_right.)"""
    sc = head_on(seed=1, epochs=3, epsilon_level=level, seed_plan=False, departures=False)
    coevo = run_coevolution(Coevolution(sc), InProcessPool(sc))
    assert coevo.feasible
    geo = coevo.geometry
    straight = [geo.trajectory(i, geo.encodings[i].straight_reference()).length for i in range(2)]
    extra = [geo.trajectory(i, s.curve).length - straight[i] for i, s in enumerate(coevo.shared)]
    assert (min(extra) > 0.002) == shared                    # both detour by more than 2 mm
    assert (sum(extra) < 0.03) == shared                     # and 3 cm is enough for both
