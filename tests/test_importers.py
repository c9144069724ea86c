"""`mapp import`: db-CBS instances and nav2 maps become scenarios that load and plan."""
from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from shapely.geometry import Polygon, box

from common.planner.coevolution import Coevolution, InProcessPool, run_coevolution
from common.importers import ImportFormatError
from common.importers.pgm import read_pgm, write_pgm
from common.importers.rosmap import UNKNOWN, blocked_polygons, read_map
from common.world.scenario import load_scenario
from common.plans.validate import validate_plan
from coordinator.cli import main
from coordinator.outputs import build_plan

DBCBS = """\
environment:
  min: [0, 0]
  max: [4, 3]
  obstacles:
    - type: box
      center: [2.0, 1.5]
      size: [0.6, 0.4]
robots:
  - type: unicycle_first_order_0
    start: [0.6, 0.6, 0] # x,y,theta
    goal: [3.4, 0.7, 0]
  - type: unicycle_first_order_0_sphere
    start: [0.6, 2.4, 0]
    goal: [3.4, 2.3, 0]
"""


def plan_is_feasible(scenario) -> bool:
    scenario = scenario.with_planner(epochs=4, evaluations=600, seed=1)
    plan = build_plan(run_coevolution(Coevolution(scenario), InProcessPool(scenario)))
    return validate_plan(plan, scenario).feasible


def test_dbcbs_instance_imports_to_a_scenario_that_plans_feasibly(tmp_path, capsys):
    src = tmp_path / "two.yaml"
    src.write_text(DBCBS)
    out = tmp_path / "two.toml"
    assert main(["import", "dbcbs", str(src), "-o", str(out)]) == 0
    text = out.read_text()
    assert "circumscribed" in text and "v_min = 0.05 m/s" in text   # the assumptions, as comments
    s = load_scenario(out)
    box_robot, disk_robot = s.robots
    assert box_robot.radius >= 0.5 * math.hypot(0.5, 0.25) > box_robot.radius - 1e-6
    assert disk_robot.radius == 0.4
    for r in s.robots:
        assert (r.v_max, r.omega_max) == (0.5, 0.5) and 0 < r.v_min < r.v_max
        assert r.safety_radius == pytest.approx(r.radius + 0.1)
        # db-CBS's first-order unicycles turn on the spot and reverse at their own limits
        assert (r.model, r.reverse, r.v_reverse_max) == ("diff-drive", True, 0.5)
    assert Polygon(s.obstacles[0]).equals(box(1.7, 1.3, 2.3, 1.7))
    assert (s.workspace.xmax, s.workspace.ymax) == (4, 3)
    assert plan_is_feasible(s)


def test_dbcbs_robot_facing_a_wall_turns_on_the_spot_or_backs_off(tmp_path):
    """A db-CBS unicycle turns on the spot and reverses: one parked facing the wall 2 cm
    beyond its safety radius (no room to drive off forward) imports, and its problem
    definition turns it on the spot or drives it backwards instead of refusing it."""
    from common.planner.definition import ProblemDefinition
    from common.world.feasibility import check_plannable

    src = tmp_path / "wall.yaml"
    src.write_text(DBCBS.replace("start: [0.6, 2.4, 0]", "start: [0.52, 2.4, 3.14159]"))
    out = tmp_path / "wall.toml"
    assert main(["import", "dbcbs", str(src), "-o", str(out)]) == 0
    s = load_scenario(out)
    assert all(r.model == "diff-drive" and r.reverse and r.v_reverse_max == 0.5
               for r in s.robots)
    check_plannable(s)   # a forward-only unicycle there would be refused
    wall = ProblemDefinition.of(s).motions[1]
    assert wall.start_turn != 0.0 or wall.direction == "reverse"


@pytest.mark.parametrize("edit, field, words", [
    (("unicycle_first_order_0_sphere", "double_integrator_0"), "robots[1].type",
     "'double_integrator_0' cannot be planned"),
    (("type: box", "type: sphere"), "environment.obstacles[0].type", "not supported"),
    (("start: [0.6, 0.6, 0]", "start: [0.6, 0.6]"), "robots[0].start", "must have 3 numbers"),
    (("max: [4, 3]", "max: [0, 3]"), "environment.min[0]", "must be < environment.max[0]"),
])
def test_dbcbs_refusals_name_file_field_and_reason(tmp_path, capsys, edit, field, words):
    src = tmp_path / "bad.yaml"
    src.write_text(DBCBS.replace(*edit))
    out = tmp_path / "bad.toml"
    assert main(["import", "dbcbs", str(src), "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"{src}: {field}: " in err and words in err
    assert not out.exists()


def test_dbcbs_start_too_close_for_the_assumed_disk_is_refused_with_the_assumption(tmp_path, capsys):
    src = tmp_path / "tight.yaml"   # 0.25 m from a box: enough for the box robot, not its disk
    src.write_text(DBCBS.replace("start: [0.6, 0.6, 0]", "start: [1.45, 1.5, 0]"))
    assert main(["import", "dbcbs", str(src), "-o", str(tmp_path / "t.toml")]) == 2
    err = capsys.readouterr().err
    assert "robots[0].start" in err and "obstacles[0]" in err and "circumscribed" in err


def test_dbcbs_margin_shrinks_to_the_room_the_poses_leave_unless_given(tmp_path, capsys):
    # the disk robot (radius 0.4) starts 0.45 m from the box: 0.05 m of room, less than the
    # default margin of 0.1 m (db-CBS places its robots that close)
    src = tmp_path / "close.yaml"
    src.write_text(DBCBS.replace("start: [0.6, 2.4, 0]", "start: [1.25, 1.5, 0]"))
    out = tmp_path / "close.toml"
    assert main(["import", "dbcbs", str(src), "-o", str(out)]) == 0
    text = " ".join(line.lstrip("# ") for line in out.read_text().splitlines())
    assert "safety margin is 0.049 m, not the default 0.1 m" in text
    assert "r1's start lies 0.050 m beyond its body from obstacles[0]" in text
    s = load_scenario(out)
    assert all(r.safety_radius == pytest.approx(r.radius + 0.049, abs=1e-6) for r in s.robots)
    # a margin asked for is kept, and the pose that does not allow it is named
    assert main(["import", "dbcbs", str(src), "-o", str(tmp_path / "asked.toml"),
                 "--margin", "0.1"]) == 2
    assert "robots[1].start" in capsys.readouterr().err


def test_default_output_never_replaces_an_existing_file(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "two.yaml").write_text(DBCBS)
    assert main(["import", "dbcbs", "two.yaml"]) == 0
    before = (tmp_path / "two.toml").read_text()
    assert main(["import", "dbcbs", "two.yaml"]) == 2
    assert "exists" in capsys.readouterr().err
    assert (tmp_path / "two.toml").read_text() == before


# --------------------------------------------------------------------------- ROS maps

FREE_PX, OCC_PX, UNKNOWN_PX = 254, 0, 205   # what map_saver writes


def saver_map(tmp_path, image: np.ndarray, *, origin=(-1.0, -0.5, 0), res=0.05, plain=False,
              extra: str = ""):
    write_pgm(tmp_path / "map.pgm", image, plain=plain)
    (tmp_path / "map.yaml").write_text(
        f"image: map.pgm\nmode: trinary\nresolution: {res}\norigin: {list(origin)}\nnegate: 0\n"
        f"occupied_thresh: 0.65\nfree_thresh: 0.25\n{extra}")
    return tmp_path / "map.yaml"


def room() -> np.ndarray:
    img = np.full((40, 60), FREE_PX, np.uint8)
    img[:2, :] = img[-2:, :] = img[:, :2] = img[:, -2:] = OCC_PX   # walls all round
    img[8:32, 24:36] = OCC_PX          # a pillar ...
    img[14:26, 28:32] = FREE_PX        # ... with a free pocket inside
    img[4:7, 44:50] = UNKNOWN_PX
    img[30:38, 44] = OCC_PX            # a one-cell-thick wall
    return img


TEAM = """\
[robot_defaults]
radius = 0.055
safety_radius = 0.1075

[[robots]]
id = "a"
start = [-0.6, 0.0, 0.0]
goal = [1.6, 0.3, 0.0]

[[robots]]
id = "b"
start = [-0.6, 1.0, 0.0]
goal = [1.6, 0.9, 0.0]
"""


def cells_of(image: np.ndarray, origin, res, values) -> shapely.Geometry:
    """The exact union of the image's cells with a value in `values`, in world metres."""
    rows, cols = np.nonzero(np.isin(image, values))
    y0 = origin[1] + (image.shape[0] - 1 - rows) * res
    x0 = origin[0] + cols * res
    return shapely.union_all(shapely.box(x0, y0, x0 + res, y0 + res))


def within_one_cell(got, want, res) -> bool:
    """Each area within `res` of the other (their Hausdorff distance as areas <= res)."""
    return (got.difference(want.buffer(res)).area < 1e-9
            and want.difference(got.buffer(res)).area < 1e-9)


@pytest.mark.parametrize("plain", [False, True])
def test_map_saver_map_round_trips_to_obstacles_within_one_cell(tmp_path, plain):
    img, origin, res = room(), (-1.0, -0.5, 0), 0.05
    yaml_path = saver_map(tmp_path, img, origin=origin, res=res, plain=plain)
    (tmp_path / "team.toml").write_text(TEAM)
    out = tmp_path / "map.toml"
    assert main(["import", "rosmap", str(yaml_path), "--robots", str(tmp_path / "team.toml"),
                 "--cells", "polygons", "-o", str(out)]) == 0
    s = load_scenario(out)
    ws = s.workspace
    assert (ws.xmin, ws.ymin, ws.xmax, ws.ymax) == pytest.approx((-1.0, -0.5, 2.0, 1.5))
    got = shapely.union_all([Polygon(p) for p in s.obstacles])
    want = cells_of(img, origin, res, [OCC_PX, UNKNOWN_PX])
    assert within_one_cell(got, want, res)
    assert got.symmetric_difference(want).area < 0.05 * want.area
    pocket = box(origin[0] + 28 * res, origin[1] + 14 * res, origin[0] + 32 * res,
                 origin[1] + 26 * res)
    assert got.intersection(pocket.buffer(-res)).area == 0   # the enclosed free pocket stays free
    assert all(Polygon(p).is_valid and not Polygon(p).interiors for p in s.obstacles)
    assert plan_is_feasible(s)


@pytest.mark.parametrize("cells", ["reference", "inline"])
def test_a_map_imports_as_its_own_cells(tmp_path, cells):
    """By default the scenario names the map (relative to where it is written), or with
    --cells inline holds a copy: either way the planner's blocked cells are exactly the
    image's occupied and unknown pixels, and a plan on them passes the dense check."""
    img, origin, res = room(), (-1.0, -0.5, 0), 0.05
    yaml_path = saver_map(tmp_path, img, origin=origin, res=res)
    (tmp_path / "team.toml").write_text(TEAM)
    out = tmp_path / "scenarios" / "map.toml"
    out.parent.mkdir()
    assert main(["import", "rosmap", str(yaml_path), "--robots", str(tmp_path / "team.toml"),
                 "--cells", cells, "-o", str(out)]) == 0
    text = out.read_text()
    assert ('map = "../map.yaml"' in text) == (cells == "reference")
    s = load_scenario(out)
    assert not s.obstacles and s.grid is not None
    assert s.grid.origin == pytest.approx(origin[:2]) and s.grid.resolution == res
    blocked_px = np.isin(img, [OCC_PX, UNKNOWN_PX])
    assert np.array_equal(s.grid.blocked, blocked_px[::-1])    # row 0 at the bottom
    assert plan_is_feasible(s)


def test_unknown_cells_free_and_exact_thresholds(tmp_path):
    img = room()
    yaml_path = saver_map(tmp_path, img)
    cells, _ = read_map(yaml_path)
    assert (cells == UNKNOWN).sum() == (img == UNKNOWN_PX).sum()
    # map_server itself: 1 - 205/255 = 0.196 < free_thresh 0.25, so 205 reads as free
    cells, _ = read_map(yaml_path, exact_thresholds=True)
    assert (cells == UNKNOWN).sum() == 0
    (tmp_path / "team.toml").write_text(TEAM)
    out = tmp_path / "free.toml"
    assert main(["import", "rosmap", str(yaml_path), "--robots", str(tmp_path / "team.toml"),
                 "--unknown", "free", "--cells", "polygons", "-o", str(out)]) == 0
    got = shapely.union_all([Polygon(p) for p in load_scenario(out).obstacles])
    assert within_one_cell(got, cells_of(img, (-1.0, -0.5), 0.05, [OCC_PX]), 0.05)
    assert not within_one_cell(got, cells_of(img, (-1.0, -0.5), 0.05, [OCC_PX, UNKNOWN_PX]), 0.05)


def test_negate_and_raw_modes_classify_like_map_server(tmp_path):
    img = np.array([[0, 100, 255], [30, 70, 101]], np.uint8)
    saver_map(tmp_path, img)
    path = tmp_path / "map.yaml"
    path.write_text(path.read_text().replace("negate: 0", "negate: 1"))
    cells, _ = read_map(path)   # negate: occ = shade
    assert cells[0].tolist() == [0, 2, 1] and cells[1].tolist() == [0, 2, 2]
    path.write_text(path.read_text().replace("mode: trinary", "mode: raw"))
    cells, _ = read_map(path)   # raw: the pixel is the occupancy in percent, > 100 unknown
    assert cells[0].tolist() == [0, 1, 2] and cells[1].tolist() == [2, 1, 2]


def test_pgm_reader_reads_comments_16_bit_and_plain(tmp_path):
    p = tmp_path / "a.pgm"
    p.write_bytes(b"P5 # c\n3 # width\n2\n65535\n" + np.array([[0, 1, 2], [3, 4, 65535]],
                                                              ">u2").tobytes())
    pixels, maxval = read_pgm(p)
    assert maxval == 65535 and pixels.tolist() == [[0, 1, 2], [3, 4, 65535]]
    p.write_bytes(b"P2\n2 2\n# a comment\n9\n1 2\n3 9\n")
    assert read_pgm(p)[0].tolist() == [[1, 2], [3, 9]]
    p.write_bytes(b"P5\n4 4\n255\n\x00\x01")
    with pytest.raises(ImportFormatError, match="<raster>: 2 bytes, 16 needed"):
        read_pgm(p)
    p.write_bytes(b"\x89PNG....")
    with pytest.raises(ImportFormatError, match="not a PGM"):
        read_pgm(p)


@pytest.mark.parametrize("edit, field", [
    (("origin: [-1.0, -0.5, 0]", "origin: [-1.0, -0.5, 0.3]"), "origin[2]"),
    (("resolution: 0.05", "resolution: 0"), "resolution"),
    (("free_thresh: 0.25", "free_thresh: 0.7"), "free_thresh"),
    (("mode: trinary", "mode: fancy"), "mode"),
    (("image: map.pgm", "image: missing.pgm"), "<file>"),
])
def test_rosmap_refusals(tmp_path, capsys, edit, field):
    path = saver_map(tmp_path, room())
    path.write_text(path.read_text().replace(*edit))
    (tmp_path / "team.toml").write_text(TEAM)
    assert main(["import", "rosmap", str(path), "--robots", str(tmp_path / "team.toml"),
                 "-o", str(tmp_path / "o.toml")]) == 2
    assert f": {field}: " in capsys.readouterr().err


def test_robot_inside_an_obstacle_is_refused_naming_the_robots_file(tmp_path, capsys):
    path = saver_map(tmp_path, room())
    (tmp_path / "team.toml").write_text(TEAM.replace("start = [-0.6, 0.0", "start = [0.5, 0.0"))
    assert main(["import", "rosmap", str(path), "--robots", str(tmp_path / "team.toml"),
                 "-o", str(tmp_path / "o.toml")]) == 2
    err = capsys.readouterr().err
    assert "team.toml" in err and "robots[0].start" in err


def test_nested_holes_become_simple_polygons():
    grid = np.zeros((30, 30), bool)
    grid[2:28, 2:28] = True
    grid[6:24, 6:24] = False     # a ring ...
    grid[10:20, 10:20] = True    # ... around an island ...
    grid[13:17, 13:17] = False   # ... with its own hole
    polys = blocked_polygons(grid)
    assert all(p.is_valid and not p.interiors for p in polys)
    rows, cols = np.nonzero(grid)
    exact = shapely.union_all(shapely.box(cols, 29 - rows, cols + 1, 30 - rows))
    got = shapely.union_all(polys)
    assert got.symmetric_difference(exact).area < 1e-9   # axis-aligned: nothing to simplify
    assert sum(p.area for p in polys) == pytest.approx(exact.area)
