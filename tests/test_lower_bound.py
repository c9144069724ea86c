"""Lower bounds on arrival times (common/bounds): Dubins lengths against known facts and an
independent construction, the speed scan against a dense one, the free-path bound against
free paths built around obstacles, and plans that never beat their bounds."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import assume, example, given, settings, strategies as st

from common.bounds.arrival import LENGTH_SLACK, SPEED_TOLERANCE, plan_gap, robot_bounds, time_bound
from common.bounds.dubins import WORDS, shortest, word_lengths
from common.bounds.free_path import OCTILE, free_path_bound
from common.planner.coevolution import Coevolution, InProcessPool, run_coevolution
from common.planner.scenario_geometry import geometry_of
from common.plans.validate import validate_plan
from common.world.model import Workspace
from common.world.obstacle_field import ObstacleField
from common.world.scenario import load_scenario
from coordinator.outputs import build_plan
from tests.helpers import mapp, read_json

coordinate = st.floats(-3.0, 3.0, allow_nan=False)
heading = st.floats(-math.pi, math.pi, allow_nan=False)
poses = st.tuples(coordinate, coordinate, heading)
radii = st.floats(0.05, 2.0, allow_nan=False)


# --- an independent construction: circles, tangents, and the words driven to their end ------
def _drive(pose, turns):
    """The pose after driving `turns`: (kind 'L' / 'R' / 'S', angle or length), at radius r
    given with each turn as (kind, amount, r)."""
    x, y, th = pose
    for kind, amount, r in turns:
        if kind == "S":
            x, y = x + amount * math.cos(th), y + amount * math.sin(th)
            continue
        side = 1.0 if kind == "L" else -1.0
        cx, cy = x - side * r * math.sin(th), y + side * r * math.cos(th)
        th = th + side * amount
        x, y = cx + side * r * math.sin(th), cy - side * r * math.cos(th)
    return x, y, th


def _centre(pose, side, r):
    x, y, th = pose
    return np.array([x - side * r * math.sin(th), y + side * r * math.cos(th)])


def _arc(a):
    """A turn in [0, 2 pi), none where rounding leaves it a hair short of a full circle."""
    m = a % (2 * math.pi)
    return 0.0 if m > 2 * math.pi - 1e-9 else m


def brute_force(start, goal, r) -> float:
    """The shortest of the candidate words built from the turning circles' geometry (tangent
    lines, a third circle touching both), each kept only if driving it ends on the goal."""
    found = []
    for s1, k1 in ((1.0, "L"), (-1.0, "R")):
        for s2, k2 in ((1.0, "L"), (-1.0, "R")):
            c0, c1 = _centre(start, s1, r), _centre(goal, s2, r)
            delta = c1 - c0
            dist = float(np.hypot(*delta))
            psi = math.atan2(delta[1], delta[0])
            if s1 == s2 and dist < 1e-12:   # one circle: a single arc
                a0 = _arc(s1 * (goal[2] - start[2]))
                found.append(([(k1, a0, r)], r * a0))
                options = []
            elif s1 == s2:   # outer tangent: parallel to the centres' line
                options = [(psi, dist)]
            elif dist >= 2 * r:   # inner tangent
                phi = psi + s1 * math.asin(min(1.0, 2 * r / dist))
                options = [(phi, math.sqrt(max(0.0, dist * dist - 4 * r * r)))]
            else:
                options = []
            for phi, straight in options:
                a0, a1 = _arc(s1 * (phi - start[2])), _arc(s2 * (goal[2] - phi))
                found.append(([(k1, a0, r), ("S", straight, r), (k2, a1, r)],
                              r * (a0 + a1) + straight))
            if s1 == s2 and dist <= 4 * r:   # a middle circle of the other turn touching both
                half = dist / 2
                up = math.sqrt(max(0.0, 4 * r * r - half * half))
                mid = (c0 + c1) / 2
                normal = np.array([-delta[1], delta[0]]) / max(dist, 1e-300)
                for cm in (mid + up * normal, mid - up * normal):
                    t1, t2 = (c0 + cm) / 2, (cm + c1) / 2
                    # the heading on circle c of turn s at point p
                    h1 = math.atan2(t1[1] - c0[1], t1[0] - c0[0]) + s1 * math.pi / 2
                    h2 = math.atan2(t2[1] - c1[1], t2[0] - c1[0]) + s1 * math.pi / 2
                    a0, am, a1 = (_arc(s1 * (h1 - start[2])), _arc(-s1 * (h2 - h1)),
                                  _arc(s1 * (goal[2] - h2)))
                    km = "R" if k1 == "L" else "L"
                    found.append(([(k1, a0, r), (km, am, r), (k1, a1, r)], r * (a0 + am + a1)))
    best = math.inf
    for turns, length in found:
        x, y, th = _drive(start, turns)
        if (math.hypot(x - goal[0], y - goal[1]) < 1e-7 * max(1.0, r)
                and abs(math.remainder(th - goal[2], 2 * math.pi)) < 1e-7):
            best = min(best, length)
    return best


def _scale(r):
    return max(1.0, r)


# --- Dubins lengths ----------------------------------------------------------------------------
@pytest.mark.parametrize("start, goal, r, expected", [
    ((0, 0, 0), (5, 0, 0), 1.0, 5.0),                                    # straight ahead
    ((0, 0, 0), (1, 1, math.pi / 2), 1.0, math.pi / 2),                  # a quarter turn left
    ((0, 0, 0), (1, -1, -math.pi / 2), 1.0, math.pi / 2),                # a quarter turn right
    ((0, 0, 0), (0, 2, math.pi), 1.0, math.pi),                          # a half turn
    ((0, 0, 0), (3, 1, math.pi / 2), 1.0, 2 + math.pi / 2),              # straight, then a turn
    ((0, 0, 0), (0, 0, 0), 1.0, 0.0),                                    # already there
    ((0, 0, 0), (0, 0, math.pi), 1.0, 7 * math.pi / 3),                  # turn on the spot: LRL
    ((0, 0, 0), (1, 0, 0), 0.0, 1.0),                                    # radius 0: Euclidean
])
def test_hand_checked_lengths(start, goal, r, expected):
    assert float(shortest(start, goal, r)) == pytest.approx(expected, abs=1e-9)


@settings(max_examples=300, deadline=None)
@given(poses, poses, radii)
def test_shortest_equals_the_brute_force_construction(start, goal, r):
    expected = brute_force(start, goal, r)
    assert math.isfinite(expected)
    got = float(shortest(start, goal, r))
    tol = 1e-7 * expected + 1e-7 * _scale(r)
    assert got <= expected + tol
    if not _circles_coincide(start, goal, r):
        assert got == pytest.approx(expected, abs=tol)


def _circles_coincide(start, goal, r) -> bool:
    """Whether two circles of the same turn (nearly) coincide: there a word is a turn, or a
    full circle more, by a rounding error, and shortest takes the turn (a lower bound)."""
    return min(float(np.hypot(*(_centre(goal, side, r) - _centre(start, side, r))))
               for side in (1.0, -1.0)) <= 2e-6 * r


@settings(max_examples=300, deadline=None)
@given(poses, poses, radii)
def test_no_word_is_shorter_than_the_shortest_real_path(start, goal, r):
    """Every word's length from the formulas is >= 0 or inf (no such word), some word
    exists, and none is shorter than the brute force's shortest path (driven to the goal)."""
    lengths = word_lengths(start, goal, r)
    assert lengths.shape == (len(WORDS),)
    assert np.all((lengths >= 0) | np.isinf(lengths))
    assert np.isfinite(lengths).any()
    if not _circles_coincide(start, goal, r):
        assert lengths.min() >= brute_force(start, goal, r) - 1e-7 * _scale(r)


@settings(max_examples=200, deadline=None)
@given(poses, st.floats(0.0, 5.0), radii)
def test_straight_aligned_poses_give_the_euclidean_distance(start, distance, r):
    x, y, th = start
    goal = (x + distance * math.cos(th), y + distance * math.sin(th), th)
    # good to a square root of rounding where the turns vanish (arrival.LENGTH_SLACK)
    assert float(shortest(start, goal, r)) == pytest.approx(distance, abs=3e-8 * (r + distance))


@settings(max_examples=300, deadline=None)
@given(poses, poses, radii)
def test_never_shorter_than_the_straight_line(start, goal, r):
    euclid = math.hypot(goal[0] - start[0], goal[1] - start[1])
    assert float(shortest(start, goal, r)) >= euclid - 1e-9 * (1 + euclid)


@settings(max_examples=300, deadline=None)
@given(poses, poses, radii)
def test_symmetric_under_mirror_reversal_and_scale(start, goal, r):
    length = float(shortest(start, goal, r))
    tol = 1e-7 * _scale(r) + 1e-7 * length
    mirror = (lambda p: (p[0], -p[1], -p[2]))
    assert float(shortest(mirror(start), mirror(goal), r)) == pytest.approx(length, abs=tol)
    # driven backwards: from the goal turned round to the start turned round
    back = (lambda p: (p[0], p[1], p[2] + math.pi))
    assert float(shortest(back(goal), back(start), r)) == pytest.approx(length, abs=tol)
    scaled = (lambda p: (2.5 * p[0], 2.5 * p[1], p[2]))
    assert float(shortest(scaled(start), scaled(goal), 2.5 * r)) == pytest.approx(
        2.5 * length, abs=2.5 * tol)


@settings(max_examples=200, deadline=None)
@given(poses, poses, radii, st.floats(1.0, 3.0))
@example((0.0, 0.0, 0.0), (0.0, 5.960464477539063e-08, 0.0), 2.0, 2.0)   # found on CI
def test_never_shorter_at_a_larger_radius(start, goal, r, factor):
    # up to the module's rounding rule: circles within 1e-6 r count as one (common.bounds.dubins)
    tol = 1e-9 + 1e-6 * factor * r
    assert float(shortest(start, goal, factor * r)) >= float(shortest(start, goal, r)) - tol


@settings(max_examples=200, deadline=None)
@given(poses, poses, radii, st.floats(0.0, 1.0), poses)
def test_continuous_in_the_one_sided_sense(start, goal, r, eps, middle):
    """A straight piece of eps before the start or after the goal costs at most eps, and a
    path through any pose is no shorter (the triangle inequality)."""
    length = float(shortest(start, goal, r))
    x, y, th = start
    earlier = (x - eps * math.cos(th), y - eps * math.sin(th), th)
    x, y, th = goal
    later = (x + eps * math.cos(th), y + eps * math.sin(th), th)
    tol = 1e-7 * _scale(r) + 1e-9 * length
    assert float(shortest(earlier, goal, r)) <= length + eps + tol
    assert float(shortest(start, later, r)) <= length + eps + tol
    assert length <= float(shortest(start, middle, r)) + float(shortest(middle, goal, r)) + tol


# --- the speed scan ----------------------------------------------------------------------------
@settings(max_examples=60, deadline=None)
@given(poses, poses, st.floats(0.2, 2.0), st.floats(0.02, 0.3), st.floats(1.0, 6.0),
       st.floats(0.0, 8.0))
def test_time_bound_is_below_the_model_minimum_and_within_its_tolerance(
        start, goal, omega, v_min, spread, floor):
    v_max = v_min * spread
    bound = time_bound(start, goal, omega, v_min, v_max, floor)
    # the model's travel time at many speeds, the extremes included
    speeds = np.concatenate([np.geomspace(v_min, v_max, 4001), [v_min, v_max]])
    times = np.maximum(shortest(np.array(start)[None], np.array(goal)[None], speeds / omega),
                       floor) / speeds
    assert bound <= times.min()
    # and within its tolerance of the minimum on a scan far finer than its own (which is
    # within a factor 1 + ~1e-5 of the true minimum: the Dubins length never falls with
    # the radius, so the times approach any jump from below)
    fine = np.geomspace(v_min, v_max, 200_001)
    finest = (np.maximum(shortest(np.array(start)[None], np.array(goal)[None], fine / omega),
                         floor) / fine).min()
    slack = LENGTH_SLACK * (v_max / omega + math.dist(start[:2], goal[:2])) / v_min
    assert bound >= finest / ((1 + SPEED_TOLERANCE) * (1 + 2e-5)) - slack


def test_time_bound_at_one_speed_and_on_a_straight_line():
    assert time_bound((0, 0, 0), (2, 0, 0), 0.8, 0.1, 0.1) == pytest.approx(20.0, rel=1e-6)
    # a straight line is fastest at v_max
    assert time_bound((0, 0, 0), (2, 0, 0), 0.8, 0.05, 0.1) == pytest.approx(20.0, rel=1e-6)
    assert time_bound((0, 0, 0), (2, 0, 0), 0.8, 0.05, 0.1) <= 20.0
    # a U-turn in a tight space: slower is shorter (radius v / omega), and the bound knows it
    slow = time_bound((0, 0, 0), (0, 0.1, math.pi), 0.8, 0.04, 0.4)
    assert slow < float(shortest((0, 0, 0), (0, 0.1, math.pi), 0.4 / 0.8)) / 0.4
    with pytest.raises(ValueError):
        time_bound((0, 0, 0), (1, 0, 0), 0.8, 0.0, 0.1)


# --- the free-path bound ------------------------------------------------------------------------
ARENA = Workspace(0.0, 0.0, 3.0, 2.0)
RHO = 0.1
STEP = 0.02


def _grid(obstacles, step=STEP):
    field = ObstacleField(ARENA, tuple(obstacles))
    xs = np.arange(ARENA.xmin, ARENA.xmax + 1e-9, step)
    ys = np.arange(ARENA.ymin, ARENA.ymax + 1e-9, step)
    gx, gy = np.meshgrid(xs, ys)
    clearance = field.clearance(np.stack([gx, gy], -1).reshape(1, -1, 2))[0].reshape(gx.shape)
    return field, xs, ys, clearance


def visibility_path(obstacles, start, goal, rho=RHO) -> float:
    """The length of a path that keeps clearance >= rho for sure: the shortest polyline
    between the corners of the obstacles grown by a little more than rho (a polygon that
    holds the true rho-neighbourhood), inside the arena shrunk by rho."""
    import shapely
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import dijkstra
    from shapely.geometry import LineString, Point, Polygon, box

    segs = 16
    grown = shapely.unary_union([Polygon(p).buffer(rho / math.cos(math.pi / (4 * segs)) * 1.001,
                                                   quad_segs=segs) for p in obstacles])
    inner = box(ARENA.xmin + rho, ARENA.ymin + rho, ARENA.xmax - rho, ARENA.ymax - rho)
    blocked = grown.buffer(-1e-9)
    corners = [tuple(c) for g in getattr(grown, "geoms", [grown]) for c in g.exterior.coords[:-1]]
    nodes = [tuple(start), tuple(goal)] + [
        c for c in corners if inner.covers(Point(c)) and not blocked.covers(Point(c))]
    n = len(nodes)
    rows, cols, vals = [], [], []
    for i in range(n):
        for j in range(i + 1, n):
            line = LineString([nodes[i], nodes[j]])
            if not line.intersects(blocked):
                rows.append(i), cols.append(j), vals.append(line.length)
    graph = csr_matrix((vals, (rows, cols)), shape=(n, n))
    return float(dijkstra(graph, directed=False, indices=0)[1])


rectangles = st.tuples(st.floats(0.3, 2.5), st.floats(0.2, 1.6), st.floats(0.05, 0.8),
                       st.floats(0.05, 0.8)).map(
    lambda t: ((t[0], t[1]), (t[0] + t[2], t[1]), (t[0] + t[2], t[1] + t[3]), (t[0], t[1] + t[3])))
points = st.tuples(st.floats(0.15, 2.85), st.floats(0.15, 1.85))


@settings(max_examples=40, deadline=None)
@given(st.lists(rectangles, min_size=1, max_size=4), points, points)
def test_free_path_bound_is_below_a_free_path_around_the_obstacles(obstacles, start, goal):
    field, xs, ys, clearance = _grid(obstacles)
    ends = np.array([start, goal], float)[None]
    assume(np.all(field.clearance(ends) >= RHO + 0.01))
    path = visibility_path(obstacles, start, goal)
    bound = free_path_bound(xs, ys, clearance, RHO, start, goal)
    if math.isfinite(path):
        assert bound is not None and bound <= path


def test_free_path_bound_around_a_wall_with_a_gap():
    """A wall across the arena with a gap at its top: the bound sees the detour through it,
    stays below the true shortest path and within the grid's factor of it."""
    wall = ((1.45, 0.0), (1.55, 0.0), (1.55, 1.5), (1.45, 1.5))
    start, goal = (0.5, 0.5), (2.5, 0.5)
    field, xs, ys, clearance = _grid([wall])
    bound = free_path_bound(xs, ys, clearance, RHO, start, goal)
    # the true shortest path: straight to the rho-circle round the wall's corners, round it,
    # and down (corner arcs of radius rho at (1.45, 1.5) and (1.55, 1.5))
    exact = _around_corners(start, goal, (1.45, 1.5), (1.55, 1.5), RHO)
    assert exact > 1.4 * math.dist(start, goal)
    assert exact / OCTILE - 0.1 <= bound <= exact
    # a gap narrower than 2 rho (here: none) leaves the free space cut: no path, no bound
    closed = ((1.45, 0.0), (1.55, 0.0), (1.55, 2.0), (1.45, 2.0))
    assert free_path_bound(*_grid([closed])[1:], RHO, start, goal) is None


def _around_corners(start, goal, c1, c2, rho):
    """Length of start -> tangent to the circle at c1 -> arc -> straight to the circle at c2
    -> arc -> tangent -> goal, both circles above the path's wall (a convex hull)."""
    def tangent(p, c):
        d = math.dist(p, c)
        return (math.sqrt(d * d - rho * rho), math.atan2(c[1] - p[1], c[0] - p[0]),
                math.asin(rho / d))
    l1, a1, b1 = tangent(start, c1)
    l2, a2, b2 = tangent(goal, c2)
    # headings: up the left tangent (turning right round c1), along the top, down to the goal
    h_in = a1 + b1
    h_out = a2 - b2 + math.pi
    arc1 = (h_in - 0.0) % (2 * math.pi)
    arc2 = (0.0 - h_out) % (2 * math.pi)
    return l1 + rho * arc1 + math.dist(c1, c2) + rho * arc2 + l2


def test_free_path_bound_without_obstacles_is_below_the_straight_line():
    _, xs, ys, clearance = _grid([])
    bound = free_path_bound(xs, ys, clearance, RHO, (0.5, 0.5), (2.5, 1.5))
    assert bound <= math.dist((0.5, 0.5), (2.5, 1.5))


# --- plans never beat their bounds -------------------------------------------------------------
@pytest.mark.parametrize("name", ["scenario1-2", "scenario3"])
def test_a_plan_never_beats_its_bound(name):
    scenario = load_scenario(name).with_planner(epochs=2, evaluations=400, seed=1)
    plan = build_plan(run_coevolution(Coevolution(scenario), InProcessPool(scenario)))
    assert validate_plan(plan, scenario).feasible
    geometry = geometry_of(scenario)
    bounds = robot_bounds(scenario, geometry)
    gap = plan_gap(plan, scenario, geometry)
    for bound, entry, robot in zip(bounds, gap["robots"], scenario.robots):
        assert entry["arrival_s"] >= bound.bound_s > 0
        assert bound.bound_s >= bound.dubins_s * (1 - 1e-12)
        if bound.free_path_m is not None:
            assert bound.bound_s >= bound.free_path_m / robot.v_max * (1 - 1e-8)
    assert gap["ratio"] >= 1.0
    if name == "scenario3":   # obstacles: the free-path bound is computed where they block
        assert any(b.free_path_m for b in bounds)


def test_mapp_run_reports_the_ratio(tmp_path):
    out = tmp_path / "run"
    r = mapp("run", "scenario1-2", "--epochs", "2", "--evaluations", "200", "--no-track",
             "--transport", "inprocess", "--no-figures", "--out", str(out))
    assert r.returncode == 0, r.stderr
    block = read_json(out / "report.json")["lower_bound"]
    assert [e["id"] for e in block["robots"]] == ["r1", "r2"]
    for e in block["robots"]:
        assert e["arrival_s"] >= e["bound_s"] > 0
    assert block["sum_bound_s"] == pytest.approx(sum(e["bound_s"] for e in block["robots"]))
    assert block["sum_arrival_s"] == pytest.approx(sum(e["arrival_s"] for e in block["robots"]))
    assert block["ratio"] >= 1.0
    assert block["ratio"] == pytest.approx(block["sum_arrival_s"] / block["sum_bound_s"])
    plan = json.loads((out / "plan.json").read_text())
    assert block["sum_arrival_s"] == pytest.approx(
        sum(e.get("departure", 0.0) + e["travel_time"] for e in plan["robots"]))
    final = [line for line in r.stderr.splitlines() if line.startswith("feasible")][-1]
    assert f"arrival {block['ratio']:.3f} x its lower bound" in final


# --- the benchmarks' families ------------------------------------------------------------------
def test_benchmark_families_report_median_p90_and_worst_of_the_solved():
    from benchmarks import report
    from benchmarks.suites.config import arrival_gap, gap_stats
    from benchmarks.suites.generality_runs import generality_summary

    ratios = [1.0, 1.2, 1.5, 3.0]
    rows = [{"name": f"boxes-0{k}", "family": "boxes", "robots": 2, "obstacles": 3,
             "arena_m": [3.0, 2.0], "returncode": 0, "feasible": True, "valid": True,
             "solved": True, "method": "coevolution", "epochs": 20, "evaluations": 1,
             "epochs_to_feasible": 1, "cost": 30.0, "violation": 0.0, "sum_length_m": 3.0,
             "cpu_s": 5.0, "wall_s": 9.0, "violations": [], "error": None,
             **arrival_gap({"lower_bound": {"ratio": q, "sum_arrival_s": 10.0 * q,
                                            "sum_bound_s": 10.0}})}
            for k, q in enumerate(ratios)]
    # an unsolved instance's plan says nothing about how close plans come
    rows.append(dict(rows[0], name="boxes-09", solved=False, valid=False,
                     arrival_over_bound=9.0))
    summary = generality_summary(rows)["boxes"]["arrival_over_bound"]
    assert summary == {"median": 1.35, "p90": pytest.approx(2.55), "worst": 3.0, "n": 4}
    assert gap_stats([None, float("nan")]) == {"median": None, "p90": None, "worst": None,
                                               "n": 0}
    assert arrival_gap({})["arrival_over_bound"] is None
    text = report.render({"machine": {"commit": "abc"}, "generality": {
        "command": "c", "budget": "default settings", "instances": "quick", "manifest": [],
        "rows": rows, "summary": generality_summary(rows), "meta": {}}})
    assert "arrival / bound: median / p90 / worst" in text
    assert "| 1.35 / 2.55 / 3.00 |" in text
