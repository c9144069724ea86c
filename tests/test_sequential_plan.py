"""The fallback plan (common.planner.fallback.sequential_plan): the certificate's witness as a plan that
`mapp validate` accepts, used by a run only when the co-evolution ends without one."""
from __future__ import annotations

import copy
import functools
import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import example, given, settings, strategies as st

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.generality import draw, instances  # noqa: E402
from common.curves.nurbs import NurbsBasis  # noqa: E402
from common.planner.fallback.certificate import certify  # noqa: E402
from common.planner.fallback.arc_path import nurbs, on_circle, robot_pieces, tangent  # noqa: E402
from common.planner.fallback.sequential_plan import plan_cost, plan_sequentially  # noqa: E402
from common.plans.plan import PLAN_FORMAT  # noqa: E402
from common.plans.validate import validate_plan  # noqa: E402
from common.world.scenario import load_scenario, scenario_from_dict  # noqa: E402

# the first instance of every family, and the cluttered ones whose co-evolution failed at
# 56cbaa7 (boxes-02: a start facing a box; boxes-05: 16 robots in 20 x 20 m)
CASES = [i for i in instances(quick=True) if i.index == 0] + [
    i for i in instances() if i.name in ("boxes-02", "boxes-05", "convex-04")]


@functools.lru_cache(maxsize=None)
def _drawn(name: str) -> dict:
    """An instance's scenario document (drawing one certifies every attempt: cached)."""
    return draw(next(i for i in instances() if i.name == name))[0]


def _as_plan(scenario, sequential) -> dict:
    return {"format": PLAN_FORMAT, "scenario": scenario.to_dict(), "seed": 1, "feasible": True,
            "cost": sequential.cost, "violation": 0.0, "robots": sequential.robots}


@pytest.mark.parametrize("inst", CASES, ids=lambda i: i.name)
def test_the_witness_plan_of_a_certified_instance_passes_the_dense_check(inst):
    scenario = scenario_from_dict(_drawn(inst.name), file=inst.name)
    cert = certify(scenario)
    assert cert.ok
    sequential = plan_sequentially(scenario, cert)
    assert sequential is not None
    report = validate_plan(_as_plan(scenario, sequential), scenario)
    assert report.feasible, [v.message for v in report.violations[:3]]
    # one robot at a time: no two robots are ever moving together (the departures say when)
    spans = sorted((e.get("departure", 0.0), e.get("departure", 0.0) + e["travel_time"])
                   for e in sequential.robots)
    if cert.parked == 0:
        assert all(b[0] >= a[1] for a, b in zip(spans, spans[1:]))
    assert all(e["speed"] == r.v_min for e, r in zip(sequential.robots, scenario.robots))
    # earlier departures where they stay clear: the same paths, never later, still feasible
    compacted = sequential.compacted()
    plan = dict(_as_plan(scenario, sequential), robots=compacted)
    report = validate_plan(plan, scenario)
    assert report.feasible, [v.message for v in report.violations[:3]]
    for a, b in zip(sequential.robots, compacted):
        assert a["control_points"] == b["control_points"]
        assert b.get("departure", 0.0) <= a.get("departure", 0.0)
    assert plan_cost(scenario, compacted) <= sequential.cost
    if inst.name == "boxes-05":         # 16 robots far apart: most need not wait
        assert plan_cost(scenario, compacted) < 0.25 * sequential.cost


def test_an_uncertified_scenario_has_no_witness_plan():
    """scenario3's passages are narrower than a turning disk: the certificate cannot prove
    it, so there is no fallback (the co-evolution solves it)."""
    sc = load_scenario("scenario3")
    assert not certify(sc).ok
    assert plan_sequentially(sc) is None


@settings(max_examples=200, deadline=None)
@given(st.floats(-3, 3), st.floats(-3, 3), st.sampled_from([1, -1]), st.sampled_from([1, -1]),
       st.floats(0.05, 0.5), st.floats(-math.pi, math.pi))
@example(3.0, -1e-05, 1, 1, 0.25, -1e-05)   # a 2.5 um start arc: its curvature was noise
def test_common_tangents_touch_both_circles_and_the_arcs_are_exact(x, y, ra, rb, radius, h_in):
    """Every tangent the planner joins circles with is one (both ends on their circles, the
    direction perpendicular to both radii), and the rational quadratic arcs lie on the circle:
    curvature exactly 1/R where the path turns."""
    ca, cb = np.zeros(2), np.array([x, y])
    dist = math.hypot(x, y)
    joint = tangent(ca, ra, cb, rb, radius)
    if dist < 1e-6 or (ra != rb and dist < 2 * radius + 1e-9):
        if ra != rb:
            assert joint is None
        return
    heading, length = joint
    (_, arc_a, line), (_, arc_b, _) = robot_pieces([ca, cb], [ra, rb], radius, h_in, 0.3)
    direction = np.array([math.cos(heading), math.sin(heading)])
    for centre, end in ((ca, line.a), (cb, line.b)):
        assert abs(np.hypot(*(end - centre)) - radius) < 1e-9
        assert abs(np.dot(end - centre, direction)) < 1e-9
    assert abs(np.hypot(*(line.b - line.a)) - length) < 1e-9
    ctrl, weights, knots, total = nurbs([(0, arc_a, line), (1, arc_b, None)], radius, {})
    u = np.linspace(0.0, 1.0, 2001)
    cs = NurbsBasis(len(ctrl), 2, u, knots=np.asarray(knots)).evaluate(
        np.asarray(ctrl)[None], np.asarray(weights)[None])
    pts = cs.points[0]
    on_a = np.abs(np.hypot(*(pts - ca).T) - radius) < 1e-9
    on_b = np.abs(np.hypot(*(pts - cb).T) - radius) < 1e-9
    kappa = cs.curvature()[0]
    assert np.all(kappa <= 1.0 / radius * (1 + 1e-6))
    assert np.allclose(pts[0], on_circle(ca, ra, radius, h_in))
    assert on_a[0] and on_b[-1]
    chord = np.hypot(*np.diff(pts, axis=0).T).sum()
    assert abs(chord - total) < 1e-4 * total + 1e-6


def _failing_run_file(tmp_path, **planner) -> Path:
    """boxes-02 (r3 starts facing a box) with a budget far too small for the co-evolution."""
    doc = copy.deepcopy(_drawn("boxes-02"))
    doc["planner"] = dict(doc.get("planner", {}), epochs=1, evaluations=60, extra_epochs=0,
                          **planner)
    path = tmp_path / "boxes-02.json"
    path.write_text(json.dumps(doc))
    return path


def test_mapp_run_falls_back_to_the_witness_plan_and_says_so(tmp_path):
    from helpers import mapp
    path = _failing_run_file(tmp_path)
    out = tmp_path / "o"
    proc = mapp("run", str(path), "--transport", "inprocess", "--no-track", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    assert "the solvability certificate's witness instead, one at a time at v_min" \
        in proc.stderr
    plan = json.loads((out / "plan.json").read_text())
    report = json.loads((out / "report.json").read_text())
    assert plan["method"] == "sequential" and plan["feasible"]
    assert plan["sequential"]["departures_compacted"] is True
    # the robots the dense check named are replanned (more if needed); the others keep their
    # co-evolved curves (degree 3, the planner's), the replanned get the witness's (degree 2)
    failing = {r for f in report["coevolution"]["failures"] for r in f["robots"]}
    replanned = set(plan["sequential"]["replanned"])
    assert failing <= replanned
    for entry in plan["robots"]:
        assert entry["degree"] == (2 if entry["id"] in replanned else 3)
    assert report["method"] == "sequential" and report["cost"] == plan["cost"]
    # what the co-evolution had is kept, with where it failed
    assert report["coevolution"]["violation"] > 0 and report["coevolution"]["failures"]
    assert not report.get("failures")
    check = mapp("validate", str(out / "plan.json"))
    assert check.returncode == 0, check.stdout + check.stderr
    assert (out / "paths.png").stat().st_size > 0


def test_without_the_fallback_the_run_ends_infeasible(tmp_path):
    from helpers import mapp
    path = _failing_run_file(tmp_path, fallback=False)
    out = tmp_path / "o"
    proc = mapp("run", str(path), "--transport", "inprocess", "--no-track", "--no-figures",
                "--out", str(out))
    assert proc.returncode == 3, proc.stderr
    plan = json.loads((out / "plan.json").read_text())
    assert "method" not in plan and not plan["feasible"]


@pytest.mark.parametrize("keep_first", [True, False])
def test_kept_robots_keep_their_paths_and_the_replanned_ones_wait_for_them(keep_first):
    """The fallback's partial plan: kept robots' curves unchanged, and strictly one group
    after the other (before the departures are compacted)."""
    scenario = scenario_from_dict(_drawn("boxes-02"), file="boxes-02")
    full = plan_sequentially(scenario)
    kept = (0, 1, 2)                      # r4 replanned: the witness can move it either way
    keep = {i: full.robots[i] for i in kept}
    part = plan_sequentially(scenario, keep=keep, keep_first=keep_first)
    assert part is not None
    shift = {part.robots[i].get("departure", 0.0) - keep[i].get("departure", 0.0) for i in keep}
    assert all(part.robots[i]["control_points"] == keep[i]["control_points"] for i in keep)
    assert len({round(s, 9) for s in shift}) == 1 and (min(shift) == 0) == keep_first
    arrive = {i: e.get("departure", 0.0) + e["travel_time"] for i, e in enumerate(part.robots)}
    leave = {i: e.get("departure", 0.0) for i, e in enumerate(part.robots)}
    first, then = (kept, (3,)) if keep_first else ((3,), kept)
    assert min(leave[i] for i in then) >= max(arrive[i] for i in first)


def _one_robot_doc(start, goal, obstacles=(), workspace=(-2.0, -2.0, 2.0, 2.0), more=()):
    robot = dict(radius=0.055, safety_radius=0.1075, omega_max=0.8, v_pref=0.1, v_min=0.05,
                 v_max=0.1)
    robots = [dict(robot, id="a", start=list(start), goal=list(goal))]
    robots += [dict(robot, id=f"b{k}", start=list(s), goal=list(g)) for k, (s, g) in
               enumerate(more)]
    return {"workspace": dict(zip(("xmin", "ymin", "xmax", "ymax"), workspace)),
            "obstacles": [{"polygon": p} for p in obstacles], "robots": robots}


def _checked(scenario) -> list[dict]:
    sequential = plan_sequentially(scenario)
    assert sequential is not None
    report = validate_plan(_as_plan(scenario, sequential), scenario)
    assert report.feasible, [v.message for v in report.violations[:3]]
    return sequential.robots


def test_a_rotation_the_chain_cannot_reverse_detours_where_there_is_room():
    """Start and goal circles of opposite rotation, a chain too short to reverse on (centres
    closer than 2R): the slide detours through the corridor's wide end, where two circles fit
    side by side (the certificate allowed it for that room)."""
    from common.planner.fallback.certificate import TURN_FACTOR
    R = TURN_FACTOR * 0.05 / 0.8
    D = R + 0.1075 + 0.01
    low, high = R - D - 0.04, R + D + 0.04
    walls = [[[-1.5, -1.5], [1, -1.5], [1, low], [-1.5, low]],
             [[-1.5, high], [1, high], [1, 1.5], [-1.5, 1.5]]]
    sc = scenario_from_dict(_one_robot_doc((0, 0, 0), (0.1, 2 * R, 0), walls, (-1.5, -1.5, 3, 1.5)))
    assert certify(sc).ok
    (entry,) = _checked(sc)
    assert max(p[0] for p in entry["control_points"]) > 1.0     # it went to the wide end


@pytest.mark.parametrize("k", range(0, 200, 7))
def test_driving_straight_on_turns_no_extra_circle(k):
    """A heading difference rounded to just below zero is no turn, not a whole one."""
    h = -math.pi + 2 * math.pi * k / 200
    sc = scenario_from_dict(_one_robot_doc((0, 0, h), (math.cos(h), math.sin(h), h)))
    (entry,) = _checked(sc)
    assert entry["length"] == pytest.approx(1.0, abs=1e-6)


def test_a_goal_on_the_start_takes_one_turn_and_the_next_robot_leaves_after_it():
    sc = scenario_from_dict(_one_robot_doc((0, 0, 0), (0, 0, 0), more=[((-1.5, -1, 0),
                                                                       (1.5, 1, 0))]))
    a, b = plan_sequentially(sc).robots
    assert b["departure"] == pytest.approx(a["travel_time"] + 0.2)   # MOVE_GAP
    _checked(sc)


def test_a_failing_fallback_keeps_the_coevolutions_plan(monkeypatch):
    """An exception in the fallback must not abort the run: the co-evolution's plan stays,
    with `fallback` saying what went wrong."""
    from coordinator import outputs

    class Stub:
        scenario = load_scenario("scenario1-2")

        def plan(self):
            return {"format": PLAN_FORMAT, "robots": [], "cost": 1.0, "violation": 0.5}

        def dense_violations(self, plan):
            return ["r1: clearance"]

    def broken(coevo, plan):
        raise MemoryError("dense check of a very long plan")

    monkeypatch.setattr(outputs, "sequential_fallback", broken)
    plan = outputs.build_plan(Stub())
    assert plan["feasible"] is False and "method" not in plan
    assert plan["fallback"].startswith("the fallback failed: MemoryError")


def test_the_certificate_can_hold_robots_still_at_their_goals_or_starts():
    """certify(finished=...) / (waiting=...): the witness moves only the other robots, the held
    ones standing at their goal (or start) poses, and needs no turning circle of theirs."""
    scenario = scenario_from_dict(_drawn("boxes-02"), file="boxes-02")
    n = len(scenario.robots)
    proved = 0
    for held in ({0}, {1, 3}):
        for kind in ("finished", "waiting"):
            cert = certify(scenario, **{kind: frozenset(held)})
            if not cert.ok:
                continue
            proved += 1
            assert {s.robot for s in cert.steps} <= set(range(n)) - held
            assert {s.robot for s in cert.steps if s.side is not None} == set(range(n)) - held
            for step in cert.steps:
                for k in held:
                    pose = scenario.robots[k].goal if kind == "finished" else \
                        scenario.robots[k].start
                    assert np.allclose(step.others[k].centre, pose[:2])
    assert proved >= 2
    # a start facing a wall has no turning circle, which a held robot does not need
    doc = _one_robot_doc((0, 0, 0), (1.0, 0.5, 0), more=[((-1.87, 0.0, math.pi),
                                                          (0.0, -1.5, 0.0))])
    sc = scenario_from_dict(doc)
    assert not certify(sc).ok
    assert certify(sc, waiting=frozenset({1})).ok
