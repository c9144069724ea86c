"""Algorithm 1 as the coordinator runs it: ring order, acceptance rule (line 14), explicit memory,
the parallel schedule's acceptance order, the history, the budget's extra epochs. (The agents'
epsilon levels: test_ranking.py.)

The agents and the complete-solution evaluation are scripted here, so that each test states
exactly which candidate improves what; the real evaluator has tests of its own (test_solution)."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from common.planner.agent import AgentCore, agent_rng
from common.planner.coevolution import Coevolution, run_coevolution, run_epoch
from common.planner.messages import EvolveRequest, EvolveResult
from common.planner.scenario_geometry import ScenarioGeometry
from common.world.scenario import load_scenario
from common.planner.solution import SolutionTerms


class ScriptedPool:
    """Agents whose result for (epoch, robot) is a fresh curve object; records every request."""

    def __init__(self, coevo: Coevolution):
        self.coevo = coevo
        self.requests = []
        self.made: dict[int, tuple[int, int]] = {}   # id(curve) -> (epoch, robot)

    def evolve(self, requests):
        self.requests.extend(requests)
        out = []
        for r in requests:
            curve = self.coevo.geometry.encodings[r.robot].straight_reference()
            self.made[id(curve)] = (r.epoch, r.robot)
            out.append(EvolveResult(r.epoch, r.robot, curve, 0.0, 0.0, 10, 0.0))
        return out

    def decided(self, result, accepted, version):
        pass

    def epoch_done(self, record):
        pass


def scripted(coevo: Coevolution, pool: ScriptedPool, score):
    """coevo.evaluate from `score(tags) -> (cost, violation)`: tags[i] is (epoch, robot) of robot
    i's shared curve, or None for its straight reference."""
    def evaluate(shared):
        tags = [pool.made.get(id(s.curve)) for s in shared]
        cost, violation = score(tags)
        n = len(tags)
        return SolutionTerms([cost / n] * n, [violation / n] * n)
    coevo.evaluate = evaluate


def scenario(name="scenario1-4", **planner):
    return load_scenario(name).with_planner(**planner)


def test_ring_order_is_a_seeded_permutation_per_epoch():
    orders = [Coevolution(scenario(seed=7)).order(e) for e in range(1, 6)]
    assert all(sorted(o) == [0, 1, 2, 3] for o in orders)
    assert len({tuple(o) for o in orders}) > 1                      # a new order every epoch
    assert orders == [Coevolution(scenario(seed=7)).order(e) for e in range(1, 6)]
    assert orders != [Coevolution(scenario(seed=8)).order(e) for e in range(1, 6)]


def test_ring_agents_see_what_was_accepted_before_them_in_the_epoch():
    coevo = Coevolution(scenario(schedule="ring", epochs=2))
    pool = ScriptedPool(coevo)
    scripted(coevo, pool, lambda tags: (100.0 - sum(t is not None for t in tags), 0.0))
    run_coevolution(coevo, pool)
    for epoch in (1, 2):
        order = coevo.order(epoch)
        requests = [r for r in pool.requests if r.epoch == epoch]
        assert [r.robot for r in requests] == order                  # ring order
        for k, request in enumerate(requests):
            seen = {o.robot: o.version for o in request.others}
            for earlier in order[:k]:    # accepted earlier this epoch: one version newer
                assert seen[earlier] == epoch + 1
            for later in order[k + 1:]:
                assert seen[later] == epoch
            assert request.reference.version == epoch                 # its own accepted best


def test_acceptance_rule_feasible_needs_no_higher_cost_infeasible_no_higher_violation():
    coevo = Coevolution(scenario(epochs=1))
    pool = ScriptedPool(coevo)
    table = {}
    scripted(coevo, pool, lambda tags: table[tuple(tags)])
    base = [(0, r) for r in range(4)]
    table[tuple(base)] = (50.0, 2.0)                 # the initial solution: infeasible
    coevo.absorb_initial(pool.evolve([coevo.request(r, 0, coevo.shared) for r in range(4)]))

    def candidate(robot, cost, violation):
        (result,) = pool.evolve([coevo.request(robot, 1, coevo.shared)])
        tags = [pool.made[id(s.curve)] for s in coevo.shared]
        tags[robot] = (1, robot)
        table[tuple(tags)] = (cost, violation)
        return coevo.consider(result)

    assert not candidate(0, 10.0, 2.5)     # infeasible and more violating: rejected, whatever cost
    assert candidate(1, 80.0, 2.0)         # equally violating: accepted even at a higher cost
    assert coevo.shared[1].version == 2 and (coevo.cost, coevo.violation) == (80.0, 2.0)
    assert candidate(2, 90.0, 0.0)         # feasible now
    assert not candidate(3, 90.5, 0.0)     # feasible but dearer: rejected
    assert candidate(0, 90.0, 0.0)         # feasible and not dearer: accepted
    assert not candidate(1, 1.0, 0.1)      # cheaper but infeasible again: rejected
    assert (coevo.cost, coevo.violation) == (90.0, 0.0)
    assert [s.version for s in coevo.shared] == [2, 2, 2, 1]


def test_parallel_considers_the_most_improving_candidate_first():
    """Two candidates that each fix the solution alone but collide together: the better one is
    accepted whatever the random order, the other turned down."""
    coevo = Coevolution(scenario(schedule="parallel", epochs=1, seed=3))
    pool = ScriptedPool(coevo)
    best, weak = 0, 2
    assert coevo.order(1).index(weak) < coevo.order(1).index(best)   # random order: weak first

    def score(tags):
        moved = {t[1] for t in tags if t is not None and t[0] == 1}
        if {best, weak} <= moved:
            return 30.0, 1.0                                          # the two collide
        return 40.0 - 5.0 * (best in moved) - 2.0 * (weak in moved) - 0.1 * len(moved), 0.0

    scripted(coevo, pool, score)
    run_coevolution(coevo, pool)
    record = coevo.history[1]
    assert record.order[0] == best and sorted(record.order) == [0, 1, 2, 3]
    assert best in record.accepted and weak not in record.accepted
    assert coevo.feasible and coevo.cost == pytest.approx(35.0 - 0.1 * (len(record.accepted)))


def test_history_has_every_epoch_and_the_first_feasible_one():
    coevo = Coevolution(scenario(schedule="ring", epochs=4))
    pool = ScriptedPool(coevo)
    # each accepted candidate lowers the violation by one, from 6: feasible during epoch 2
    scripted(coevo, pool, lambda tags: (1.0, float(max(0, 6 - sum(t[0] for t in tags)))))
    run_coevolution(coevo, pool)
    assert [h.epoch for h in coevo.history] == [0, 1, 2, 3, 4]
    assert [h.violation for h in coevo.history] == [6.0, 2.0, 0.0, 0.0, 0.0]
    assert coevo.epochs_to_feasible == 2
    assert coevo.evaluations == 10 * len(pool.requests)


def test_explicit_memory_keeps_the_best_and_stays_in_bounds():
    sc = scenario(seed=2)
    agent = AgentCore(sc, 1)
    enc = agent.encoding
    straight = agent.initial_reference().curve
    shift = np.zeros(enc.dimension)
    shift[: 2 * enc.n_free] = 0.05
    best = enc.curve(enc.encode_at_reference(straight) + shift, straight)   # an accepted best
    size = sc.planner.population
    pop = agent.explicit_memory(best, agent_rng(2, 1, 5), size, epoch=5)
    lo, hi = agent._bounds(5)
    assert pop.shape == (size, len(enc.encode_at_reference(best)))
    np.testing.assert_array_equal(pop[0], enc.encode_at_reference(best))  # around and including
    assert np.all(pop >= lo) and np.all(pop <= hi)
    assert len(np.unique(pop.round(12), axis=0)) == size
    np.testing.assert_array_equal(pop, agent.explicit_memory(best, agent_rng(2, 1, 5), size,
                                                             epoch=5))      # seeded


def test_a_stalled_run_restarts_its_detours_from_the_base_route_in_extra_epochs():
    """After its epochs a still infeasible run has stalled: in the extra epochs every detour
    row (`extra_restart` = 1) bends around the robot's base route (here the straight line)
    instead of around the accepted best; before, a fraction `reinit_restart` = 0.3 does."""
    sc = scenario(seed=2, epochs=5)
    agent = AgentCore(sc, 1)
    enc, cfg = agent.encoding, sc.planner
    straight = agent.initial_reference().curve
    shift = np.zeros(enc.dimension)
    shift[: 2 * enc.n_free] = 0.6                        # the best: far from the straight line
    best = enc.curve(enc.encode_at_reference(straight) + shift, straight)
    size = cfg.population
    rows = size - 1
    n_detour = int(round(cfg.reinit_uniform * rows))
    base = (straight.control_points[enc.free_slice]
            - best.control_points[enc.free_slice]).ravel()    # the straight line, from the best

    def restarted(epoch):
        pop = agent.explicit_memory(best, agent_rng(2, 1, epoch), size, epoch=epoch)
        detour = pop[size - n_detour:, : 2 * enc.n_free]
        return np.mean(np.linalg.norm(detour - base, axis=1) < np.linalg.norm(detour, axis=1))

    assert restarted(5) == pytest.approx(cfg.reinit_restart, abs=0.1)
    assert restarted(6) == 1.0
    assert Coevolution(sc).scenario.planner.extra_restart == 1.0


def test_run_epoch_of_an_unknown_schedule_is_refused():
    with pytest.raises(ValueError):
        Coevolution(scenario(), schedule="random")
    coevo = Coevolution(scenario(schedule="ring", epochs=1))
    pool = ScriptedPool(coevo)
    scripted(coevo, pool, lambda tags: (1.0, 0.0))
    run_coevolution(coevo, pool)
    record = run_epoch(coevo, pool, 2)
    assert record.epoch == 2 and record.order == coevo.order(2)


def test_an_infeasible_run_gets_extra_epochs():
    coevo = Coevolution(scenario(schedule="ring", epochs=4, extra_epochs=3))
    pool = ScriptedPool(coevo)
    # violation 6 - the latest epoch among the shared curves: feasible at epoch 6
    scripted(coevo, pool, lambda tags: (1.0, float(max(0, 6 - max(t[0] for t in tags
                                                                   if t is not None)))))
    run_coevolution(coevo, pool)
    assert [h.epoch for h in coevo.history] == [0, 1, 2, 3, 4, 5, 6]   # stops once feasible
    assert coevo.feasible and coevo.epochs_to_feasible == 6


def test_an_infeasible_run_stops_after_its_extra_epochs():
    coevo = Coevolution(scenario(schedule="ring", epochs=2, extra_epochs=3))
    pool = ScriptedPool(coevo)
    scripted(coevo, pool, lambda tags: (1.0, 1.0))
    run_coevolution(coevo, pool)
    assert [h.epoch for h in coevo.history] == [0, 1, 2, 3, 4, 5] and not coevo.feasible


def test_a_feasible_run_gets_no_extra_epochs():
    coevo = Coevolution(scenario(schedule="ring", epochs=2, extra_epochs=5))
    pool = ScriptedPool(coevo)
    scripted(coevo, pool, lambda tags: (1.0, 0.0))
    run_coevolution(coevo, pool)
    assert [h.epoch for h in coevo.history] == [0, 1, 2]


def test_extra_epochs_stop_once_the_dense_check_passes():
    """The planner's sampled check keeps margins (half a sample gap, the separation margin),
    so a plan it still counts short can pass the dense check that decides `feasible`: then
    no extra epoch runs. Two robots on parallel lanes: their straight lines pass it."""
    from common.world.scenario import scenario_from_dict
    sc = scenario_from_dict({
        "workspace": {"xmin": -1.6, "ymin": -1.0, "xmax": 1.6, "ymax": 1.0},
        "robots": [{"id": "a", "start": [-1.0, -0.5, 0.0], "goal": [1.0, -0.5, 0.0]},
                   {"id": "b", "start": [-1.0, 0.5, 0.0], "goal": [1.0, 0.5, 0.0]}],
        "planner": {"epochs": 2, "extra_epochs": 5}})
    coevo = Coevolution(sc)
    pool = ScriptedPool(coevo)
    scripted(coevo, pool, lambda tags: (1.0, 1.0))      # the planner never counts it feasible
    run_coevolution(coevo, pool)
    assert [h.epoch for h in coevo.history] == [0, 1, 2] and not coevo.feasible
    assert coevo.dense_violations() == []


def test_an_extra_epoch_runs_at_the_grown_budget():
    """Epochs up to `epochs` run `evaluations` per robot, the extra ones `extra_budget` times
    as many (mapp run announces both)."""
    sc = scenario(epochs=2, evaluations=150, extra_budget=3.0)
    agents = [AgentCore(sc, i) for i in range(4)]
    refs = [a.initial_reference() for a in agents]
    for epoch, expected in ((1, 150), (2, 150), (3, 450)):
        result = agents[0].run(EvolveRequest(epoch, 0, refs[0], tuple(refs[1:])))
        assert result.evaluations == expected


def test_epoch_0_seed_plan_comes_from_the_coordinator_over_the_wire(monkeypatch):
    """The coordinator computes the seed plan (and with it every robot's route seeds) once; an
    agent given its part over the wire plans exactly as one that computes both itself, without
    computing either."""
    from common.planner.seeding import route_seed, seed_plan
    from common.wire import protocol as P
    sc = load_scenario("scenario3").with_planner(seed=2)
    coevo = Coevolution(sc)
    request = coevo.request(1, 0, coevo.shared)
    assert request.seed is not None and request.seed.others   # scenario 3 resolves pairs
    body = P.evolve_body(7, request)
    message = P.decode(P.encode("evolve", "run", "coordinator", 1, **body), "run")
    # each agent with a geometry of its own, as in an agent process (this one's is shared)
    agent = AgentCore(sc, 1, ScenarioGeometry(sc))
    seed = P.seed_from_wire(message["seed"], 1, P.n_control_of(sc))
    routes = P.routes_from_wire(message["routes"], agent.encoding.n_free)
    assert len(routes) == len(coevo.geometry.guide(1))
    real_route_seeds = route_seed.route_seeds

    def no_route_search(*args):
        raise AssertionError("the agent searched routes it was given")
    monkeypatch.setattr(route_seed, "route_seeds", no_route_search)
    given = agent.run(dataclasses.replace(request, seed=seed, routes=routes))
    assert agent.geometry not in seed_plan._SEED_PLANS          # it did not plan the team
    monkeypatch.setattr(route_seed, "route_seeds", real_route_seeds)
    lone = AgentCore(sc, 1, ScenarioGeometry(sc))
    alone = lone.run(dataclasses.replace(request, seed=None, routes=None))
    assert lone.geometry in seed_plan._SEED_PLANS                # this one did
    assert given.curve.to_wire() == alone.curve.to_wire() and given.cost == alone.cost
    some = next(iter(message["seed"]["others"].values()))
    with pytest.raises(P.BadMessage):    # a robot the scenario does not have
        P.seed_from_wire({"planned": None, "others": {"9": some}}, 1, P.n_control_of(sc))
    for bad in ([{"free": [[0.0, 0.0]], "weights": [1.0]}],        # too few free points
                [{"free": message["routes"][0]["free"],
                  "weights": [0.0] * agent.encoding.n_free}],      # weights must be > 0
                [{"weights": [1.0]}], 5):
        with pytest.raises(P.BadMessage):
            P.routes_from_wire(bad, agent.encoding.n_free)


def test_an_evolve_message_carries_the_agents_share_of_the_cores_and_a_bad_one_is_refused():
    from common.wire import protocol as P
    sc = load_scenario("scenario1-2")
    coevo = Coevolution(sc)
    request = coevo.request(0, 1, list(coevo.shared))
    plain = P.decode(P.encode("evolve", "run", "coordinator", 1, **P.evolve_body(1, request)),
                     "run")
    assert "share" not in plain and P.evolve_share(plain) == 1     # as before: every core
    shared = P.decode(P.encode("evolve", "run", "coordinator", 2,
                               **P.evolve_body(2, request, share=3)), "run")
    assert P.evolve_share(shared) == 3
    for bad in (0, -1, True, 2.5, "2", 1 << 20):
        with pytest.raises(P.BadMessage):
            P.evolve_share({**shared, "share": bad})
