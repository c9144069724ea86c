"""The fallback plan (common.planner.sequential_plan): the certificate's witness as a plan that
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
from hypothesis import given, settings, strategies as st

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.generality import draw, instances  # noqa: E402
from common.curves.nurbs import NurbsBasis  # noqa: E402
from common.planner.certificate import certify  # noqa: E402
from common.planner.sequential_plan import (  # noqa: E402
    _nurbs, _on_circle, _robot_pieces, _tangent, plan_cost, plan_sequentially)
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
def test_common_tangents_touch_both_circles_and_the_arcs_are_exact(x, y, ra, rb, radius, h_in):
    """Every tangent the planner joins circles with is one (both ends on their circles, the
    direction perpendicular to both radii), and the rational quadratic arcs lie on the circle:
    curvature exactly 1/R where the path turns."""
    ca, cb = np.zeros(2), np.array([x, y])
    dist = math.hypot(x, y)
    tangent = _tangent(ca, ra, cb, rb, radius)
    if dist < 1e-6 or (ra != rb and dist < 2 * radius + 1e-9):
        if ra != rb:
            assert tangent is None
        return
    heading, length = tangent
    (_, arc_a, line), (_, arc_b, _) = _robot_pieces([ca, cb], [ra, rb], radius, h_in, 0.3)
    direction = np.array([math.cos(heading), math.sin(heading)])
    for centre, end in ((ca, line.a), (cb, line.b)):
        assert abs(np.hypot(*(end - centre)) - radius) < 1e-9
        assert abs(np.dot(end - centre, direction)) < 1e-9
    assert abs(np.hypot(*(line.b - line.a)) - length) < 1e-9
    ctrl, weights, knots, total = _nurbs([(0, arc_a, line), (1, arc_b, None)], radius, {})
    u = np.linspace(0.0, 1.0, 2001)
    cs = NurbsBasis(len(ctrl), 2, u, knots=np.asarray(knots)).evaluate(
        np.asarray(ctrl)[None], np.asarray(weights)[None])
    pts = cs.points[0]
    on_a = np.abs(np.hypot(*(pts - ca).T) - radius) < 1e-9
    on_b = np.abs(np.hypot(*(pts - cb).T) - radius) < 1e-9
    kappa = cs.curvature()[0]
    assert np.all(kappa <= 1.0 / radius * (1 + 1e-6))
    assert np.allclose(pts[0], _on_circle(ca, ra, radius, h_in))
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
    assert "follow the solvability certificate's witness instead, one robot at a time" \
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
