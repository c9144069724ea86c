"""Occupancy grids as obstacles: the distance to the blocked cells is exact wherever it is
measured, the planner never trusts more clearance than there is, the three scenario forms
read to the same grid (and bad ones are refused by field), and a robot whose route is long
gets the free points it needs."""
from __future__ import annotations

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import box

from benchmarks.numpy_evaluator import NumpyEvaluator
from common.planner.agent import AgentCore
from common.planner.problem import RobotProblem
from common.planner.scenario_geometry import ScenarioGeometry
from common.planner.seeding.free_points import with_enough_free_points
from common.world.model import PlannerConfig, Robot, Scenario, Workspace
from common.world.obstacle_field import ObstacleField
from common.world.occupancy import (FREE, OCCUPIED, UNKNOWN, BlockedCells, OccupancyGrid,
                                    corner_distances)
from common.world.scenario import ScenarioError, scenario_from_dict


def blocked_union(grid: OccupancyGrid):
    """The blocked squares as one shapely geometry (the brute-force reference)."""
    r, (x0, y0) = grid.resolution, grid.origin
    rows, cols = np.nonzero(grid.blocked)            # row 0 at the bottom
    return shapely.union_all([box(x0 + i * r, y0 + j * r, x0 + (i + 1) * r, y0 + (j + 1) * r)
                              for j, i in zip(rows, cols)])


def free_union(grid: OccupancyGrid):
    r, (x0, y0) = grid.resolution, grid.origin
    rows, cols = np.nonzero(~grid.blocked)
    return shapely.union_all([box(x0 + i * r, y0 + j * r, x0 + (i + 1) * r, y0 + (j + 1) * r)
                              for j, i in zip(rows, cols)])


@st.composite
def grids(draw, most: int = 10):
    h, w = draw(st.integers(1, most)), draw(st.integers(1, most))
    codes = draw(st.lists(st.sampled_from([FREE, FREE, FREE, OCCUPIED, UNKNOWN]),
                          min_size=h * w, max_size=h * w))
    cells = np.array(codes, np.int8).reshape(h, w)
    res = draw(st.sampled_from([0.03, 0.05, 0.1, 0.25]))
    origin = (draw(st.floats(-5, 5)), draw(st.floats(-5, 5)))
    unknown = draw(st.sampled_from(["obstacle", "free"]))
    return OccupancyGrid(cells, res, origin, unknown)


@settings(max_examples=60, deadline=None)
@given(grids(), st.integers(0, 2**32 - 1))
def test_distance_to_the_blocked_cells_is_exact_anywhere(grid, seed):
    """BlockedCells (k-d tree of the border squares) against shapely's distance to the union of
    every blocked square, at random points on and around the map (0 inside)."""
    union = blocked_union(grid)
    if union.is_empty:
        assert np.all(np.isinf(BlockedCells(grid).distance(np.zeros((3, 2)))))
        return
    x0, y0, x1, y1 = grid.extent
    rng = np.random.default_rng(seed)
    pts = rng.uniform([x0 - 1, y0 - 1], [x1 + 1, y1 + 1], size=(200, 2))
    got = BlockedCells(grid).distance(pts)
    outside = np.array([union.distance(shapely.Point(p)) for p in pts])
    free = free_union(grid)
    # inside a blocked square: minus the depth to the map's free squares (0 without any)
    depth = np.array([free.distance(shapely.Point(p)) if not free.is_empty else 0.0
                      for p in pts])
    want = np.where(outside > 0, outside, -depth)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)


@settings(max_examples=60, deadline=None)
@given(grids())
def test_the_distance_transform_is_exact_at_the_cell_corners(grid):
    """corner_distances: the distance outside the blocked squares, minus the depth inside,
    equal to the brute force at every cell corner."""
    union = blocked_union(grid)
    d = corner_distances(grid.blocked, grid.resolution)
    h, w = grid.shape
    assert d.shape == (h + 1, w + 1)
    if union.is_empty:
        assert np.all(np.isinf(d))
        return
    x0, y0 = grid.origin
    free = free_union(grid)
    for j in range(h + 1):
        for i in range(w + 1):
            p = shapely.Point(x0 + i * grid.resolution, y0 + j * grid.resolution)
            outside = union.distance(p)
            want = outside if outside > 0 else -(free.distance(p) if not free.is_empty else 0.0)
            if outside == 0 and free.is_empty:
                continue   # inside a fully blocked map: the depth has no free square to reach
            assert d[j, i] == pytest.approx(want, abs=1e-9), (i, j)


def test_the_trusted_clearance_never_exceeds_the_true_one():
    """ObstacleField.shortfall (the planner's proof by the corner lattice, the exact value
    where it proves nothing) against the brute force: zero only where the point really is
    clear, and never less than the true shortfall."""
    rng = np.random.default_rng(4)
    cells = np.where(rng.random((40, 60)) < 0.08, OCCUPIED, FREE).astype(np.int8)
    grid = OccupancyGrid(cells, 0.05, (0.0, 0.0))
    ws = Workspace(0.0, 0.0, 3.0, 2.0)
    field = ObstacleField(ws, (), grid)
    union, free = blocked_union(grid), free_union(grid)
    pts = rng.uniform([0, 0], [3, 2], size=(4000, 2))

    def signed(p):   # negative inside a blocked square, by its depth
        q = shapely.Point(p)
        return union.distance(q) if not union.contains(q) else -free.distance(q)
    true = np.array([min(signed(p), p[0], p[1], 3 - p[0], 2 - p[1]) for p in pts])
    needed = rng.uniform(0.0, 0.2, size=len(pts))
    short = field.shortfall(pts, needed)
    np.testing.assert_allclose(short, np.maximum(0.0, needed - true), atol=1e-9)
    np.testing.assert_allclose(field.clearance(pts), true, atol=1e-9)


def test_the_compiled_evaluator_on_a_grid_equals_the_numpy_reference():
    """Own terms on an occupancy grid (the kernel's window scan of blocked cells) as the numpy
    evaluator computes them through the exact field."""
    cells = np.full((30, 50), FREE, np.int8)
    cells[16:30, 20:26] = OCCUPIED         # a block rising from the bottom wall to y = 0.7
    cells[0:3, :] = UNKNOWN                # unknown rows at the top count as blocked
    grid = OccupancyGrid(cells, 0.05, (0.0, 0.0))
    robots = (Robot("a", (0.3, 0.95, 0.0), (2.2, 0.9, 0.0)),)
    scenario = Scenario("pillar", Workspace(0.0, 0.0, 2.5, 1.5), (), robots,
                        PlannerConfig(samples=80), grid)
    geometry = ScenarioGeometry(scenario)
    ref = geometry.encodings[0].straight_reference()
    problem = RobotProblem(geometry, 0, ref, {})
    core = AgentCore(scenario, 0, geometry)
    lo, hi = core._bounds(1)
    rng = np.random.default_rng(2)
    x = np.vstack([rng.uniform(lo, hi, size=(120, len(lo))),
                   core.explicit_memory(ref, rng, 120, epoch=1)])
    a, b = problem.evaluate(x), NumpyEvaluator(problem).evaluate(x)
    # a candidate with a sample inside a blocked square: the kernel ranks it by the lattice's
    # depth there, not the exact depth; both call it infeasible
    points, weights, _ = problem.encoding.decode(x, ref)
    samples = geometry.basis.evaluate(points, weights).points
    inside = (BlockedCells(grid).distance(samples) < 0).any(axis=1)
    assert 20 < inside.sum() < len(x) - 50
    assert np.all(a.clearance[inside] > 0) and np.all(b.clearance[inside] > 0)
    keep = ~inside
    for name in ("cost", "curvature", "temporal", "length", "travel_time"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=1e-9, atol=1e-11)
    np.testing.assert_allclose(a.clearance[keep], b.clearance[keep], rtol=1e-9, atol=1e-11)
    np.testing.assert_allclose(a.violation[keep], b.violation[keep], rtol=1e-9, atol=1e-11)
    assert np.array_equal(a.clearance == 0, b.clearance == 0)
    assert np.any(a.clearance[keep] > 0) and np.any(a.clearance == 0)


MAP_DOC = {
    "workspace": {"xmin": 0, "ymin": 0, "xmax": 0.6, "ymax": 0.3},
    "robots": [{"id": "a", "start": [0.05, 0.25, 0], "goal": [0.55, 0.25, 0],
                "safety_radius": 0.04, "radius": 0.03}],
}


def doc_with(entry: dict) -> dict:
    return {**MAP_DOC, "obstacles": [entry]}


def test_the_three_forms_read_to_the_same_grid(tmp_path):
    rows = ["......", "..##..", "..#?..", "......"]   # 6 x 4 cells of 0.1 m, top row first
    inline = scenario_from_dict(doc_with(
        {"grid": {"origin": [0, -0.1], "resolution": 0.1, "rows": rows}}), file="t.toml")
    compact = scenario_from_dict(doc_with(inline.grid.to_document()), file="t.toml")
    assert compact.grid == inline.grid
    assert np.array_equal(inline.grid.blocked[::-1],
                          np.array([[c in "#?" for c in row] for row in rows]))
    # and the scenario round-trips (plan files carry the compact form)
    again = scenario_from_dict(inline.to_dict(), file="t.toml")
    assert again.grid == inline.grid and again == inline


@pytest.mark.parametrize("entry, field, words", [
    ({"grid": {"origin": [0, 0], "resolution": 0.1, "rows": ["..", "..."]}},
     "obstacles[0].grid.rows[1]", "the first row has 2"),
    ({"grid": {"origin": [0, 0], "resolution": 0.1, "rows": [".x"]}},
     "obstacles[0].grid.rows[0]", "'x'"),
    ({"grid": {"origin": [0, 0], "resolution": -0.1, "rows": [".."]}},
     "obstacles[0].grid.resolution", ""),
    ({"grid": {"origin": [0, 0], "resolution": 0.1, "width": 3, "height": 2,
               "encoding": "zlib+base64", "data": "bm90IHpsaWI="}},
     "obstacles[0].grid.data", "cannot decode"),
    ({"grid": {"origin": [0, 0], "resolution": 0.1, "width": 6000, "height": 6000,
               "encoding": "zlib+base64", "data": ""}},
     "obstacles[0].grid", "limit"),
    ({"map": "nowhere.yaml"}, "", "nowhere.yaml"),
    ({"grid": {"origin": [0, 0], "resolution": 0.1, "rows": [".."]}, "polygon": [[0, 0]]},
     "obstacles[0]", ""),
])
def test_a_bad_grid_entry_is_refused_by_field(tmp_path, entry, field, words):
    with pytest.raises(ScenarioError) as err:
        scenario_from_dict(doc_with(entry), file="bad.toml", base=tmp_path)
    text = str(err.value)
    assert text.startswith("bad.toml: "), text
    assert field in text and words in text, text


def test_a_second_grid_is_refused():
    entry = {"grid": {"origin": [0, 0], "resolution": 0.1, "rows": ["......"]}}
    with pytest.raises(ScenarioError, match=r"obstacles\[1\]"):
        scenario_from_dict({**MAP_DOC, "obstacles": [entry, entry]}, file="t.toml")


def test_a_pose_too_near_a_blocked_cell_is_refused():
    rows = ["......", "#.....", "......"]
    doc = doc_with({"grid": {"origin": [0, 0], "resolution": 0.1, "rows": rows}})
    doc["robots"] = [{"id": "a", "start": [0.15, 0.15, 0], "goal": [0.55, 0.15, 0],
                      "safety_radius": 0.08, "radius": 0.05}]   # 0.05 from the '#' cell
    with pytest.raises(ScenarioError, match=r"robots\[0\]\.start"):
        scenario_from_dict(doc, file="t.toml")


def serpentine(n_walls: int = 4) -> OccupancyGrid:
    """A 4 x 2.4 m map of 0.05 m cells whose walls leave a gap at alternate ends: the only way
    from the left to the right snakes up and down through every bay."""
    h, w = 48, 80
    cells = np.full((h, w), FREE, np.int8)
    for k in range(n_walls):
        col = (k + 1) * w // (n_walls + 1)
        if k % 2 == 0:
            cells[0:h - 12, col:col + 2] = OCCUPIED        # gap at the bottom (rows from top)
        else:
            cells[12:h, col:col + 2] = OCCUPIED            # gap at the top
    return OccupancyGrid(cells, 0.05, (0.0, 0.0))


def test_a_robot_on_a_long_route_gets_more_free_points_and_the_others_keep_theirs():
    grid = serpentine()
    robots = (Robot("snake", (0.3, 2.0, -1.5708), (3.7, 0.4, 0.0), radius=0.05,
                    safety_radius=0.08),
              Robot("short", (0.3, 0.4, 0.0), (0.6, 1.6, 1.5708), radius=0.05,
                    safety_radius=0.08))
    scenario = Scenario("snake", Workspace(0.0, 0.0, 4.0, 2.4), (), robots, PlannerConfig(),
                        grid)
    resolved, grew = with_enough_free_points(scenario)
    cfg = resolved.planner
    assert grew == ["snake"]
    assert cfg.free_points < cfg.free_points_for("snake") <= cfg.free_points_max
    assert cfg.free_points_for("short") == cfg.free_points
    # the choice is recorded, and a resolved scenario is left as it is
    assert dict(cfg.free_points_of) == {"snake": cfg.free_points_for("snake")}
    assert with_enough_free_points(resolved) == (resolved, [])
