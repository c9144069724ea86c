"""Refusing unplannable scenarios before planning (common.world.feasibility, `mapp run` exit 2)."""
from __future__ import annotations

import copy
import json
import math
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from common.world.feasibility import Unplannable, check_plannable, exit_arc  # noqa: E402
from common.world.scenario import builtin_names, load_scenario, scenario_from_dict  # noqa: E402

from helpers import mapp  # noqa: E402

PAPER = {"radius": 0.055, "safety_radius": 0.1075, "omega_max": 0.8, "v_pref": 0.1,
         "v_min": 0.05, "v_max": 0.1}
R = PAPER["v_min"] / PAPER["omega_max"]       # 0.0625 m: the tightest turn at v_min
RHO = PAPER["safety_radius"]


def doc(robots, obstacles=()):
    return {"name": "t", "workspace": {"xmin": -1.6, "ymin": -1.0, "xmax": 1.6, "ymax": 1.0},
            "robot_defaults": dict(PAPER), "obstacles": [{"polygon": p} for p in obstacles],
            "robots": [{"id": f"r{k + 1}", "start": list(s), "goal": list(g)}
                       for k, (s, g) in enumerate(robots)]}


def refusal(d) -> Unplannable | None:
    try:
        check_plannable(scenario_from_dict(d))
    except Unplannable as exc:
        return exc
    return None


@pytest.mark.parametrize("name", builtin_names())
def test_the_papers_scenarios_are_plannable(name):
    check_plannable(load_scenario(name))


@pytest.mark.parametrize("gap, refused", [(0.2 * R, True), (0.5 * R, True), (0.9 * R, True),
                                          (1.1 * R, False), (3 * R, False)])
def test_a_start_facing_a_wall_is_refused_only_without_room_for_a_quarter_turn(gap, refused):
    # the robot's centre is rho + gap from the wall xmax, heading straight at it: a quarter
    # turn at the tightest radius R needs R of room ahead
    x = 1.6 - RHO - gap
    exc = refusal(doc([((x, 0.0, 0.0), (-1.0, 0.0, 0.0))]))
    assert (exc is not None) == refused
    if refused:
        assert exc.field == "robots[0].start"
        assert "'r1'" in exc.reason and "no room to turn" in exc.reason
        assert "wall xmax" in exc.reason and f"({x:g}, 0)" in exc.reason


def test_the_same_place_along_the_wall_or_away_from_it_is_fine():
    x = 1.6 - RHO - 0.2 * R
    for heading in (math.pi / 2, -math.pi / 2, math.pi, 2.5):
        assert refusal(doc([((x, 0.0, heading), (-1.0, 0.0, 0.0))])) is None


def test_a_goal_that_can_only_be_entered_from_the_wall_is_refused():
    x = 1.6 - RHO - 0.3 * R
    # arriving with heading pi means coming from the wall's side
    exc = refusal(doc([((-1.0, 0.0, 0.0), (x, 0.0, math.pi))]))
    assert exc is not None and exc.field == "robots[0].goal" and "into this pose" in exc.reason
    # arriving heading at the wall is fine (the robot came from the room)
    assert refusal(doc([((-1.0, 0.0, 0.0), (x, 0.0, 0.0))])) is None


def test_a_pose_facing_an_obstacle_names_it():
    block = [[0.3, -0.3], [0.6, -0.3], [0.6, 0.3], [0.3, 0.3]]
    x = 0.3 - RHO - 0.3 * R
    exc = refusal(doc([((-1.0, 0.5, 0.0), (1.2, 0.5, 0.0)), ((x, 0.0, 0.0), (-1.2, -0.5, 0.0))],
                      [block]))
    assert exc is not None and exc.field == "robots[1].start"
    assert "'r2'" in exc.reason and "obstacles[0]" in exc.reason


def test_a_pose_in_a_corner_pocket_is_refused_but_a_narrow_corridor_is_not():
    # scenario 2's corridor is narrower than a turning circle, and its robots face along it
    check_plannable(load_scenario("scenario2"))
    # a robot in a dead end facing its closed end, one centimetre of room ahead
    pocket = [[[-1.6, 0.15], [1.6, 0.15], [1.6, 1.0], [-1.6, 1.0]],
              [[-1.6, -1.0], [1.6, -1.0], [1.6, -0.15], [-1.6, -0.15]],
              [[1.0, -0.15], [1.6, -0.15], [1.6, 0.15], [1.0, 0.15]]]
    exc = refusal(doc([((1.0 - RHO - 0.01, 0.0, 0.0), (-1.2, 0.0, math.pi))], pocket))
    assert exc is not None and exc.field == "robots[0].start"


def test_a_goal_behind_a_wall_is_unreachable():
    # a wall across the arena with a 0.2 m gap: narrower than 2 rho = 0.215 m
    wall = [[[-0.05, -1.0], [0.05, -1.0], [0.05, -0.1], [-0.05, -0.1]],
            [[-0.05, 0.1], [0.05, 0.1], [0.05, 1.0], [-0.05, 1.0]]]
    exc = refusal(doc([((-1.0, 0.0, 0.0), (1.0, 0.0, 0.0))], wall))
    assert exc is not None and exc.field == "robots[0].goal"
    assert "'r1'" in exc.reason and "not reachable" in exc.reason
    # a 0.25 m gap is wide enough
    wide = copy.deepcopy(wall)
    wide[0][2][1] = wide[0][3][1] = -0.125
    wide[1][0][1] = wide[1][1][1] = 0.125
    assert refusal(doc([((-1.0, 0.0, 0.0), (1.0, 0.0, 0.0))], wide)) is None


def test_the_exit_arc_is_where_the_tightest_turns_cross_the_circle():
    # a circle of radius R tangent to heading 0 at the origin meets the circle of radius r at
    # bearing asin(r / 2R): the arc's ends lie just beyond it (by the slack)
    r = 1.4 * R
    pts = list(exit_arc(0.0, 0.0, 0.0, R, r).coords)
    end = math.atan2(pts[-1][1], pts[-1][0])
    assert math.asin(r / (2 * R)) < end < math.asin(r / (2 * R)) + 0.05
    assert all(abs(math.hypot(x, y) - r) < 1e-12 for x, y in pts)


def test_mapp_run_refuses_with_exit_2_naming_robot_and_pose(tmp_path):
    d = doc([((-1.0, 0.5, 0.0), (1.0, 0.5, 0.0)),
             ((1.6 - RHO - 0.01, -0.5, 0.0), (-1.0, -0.5, math.pi))])
    path = tmp_path / "facing.json"
    path.write_text(json.dumps(d))
    proc = mapp("run", str(path), "--transport", "inprocess", "--no-track", "--no-figures",
                "--out", str(tmp_path / "out"), timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert "robots[1].start" in proc.stderr and "'r2'" in proc.stderr
    assert "no room to turn" in proc.stderr
    assert not (tmp_path / "out" / "plan.json").exists()


def test_mapp_run_refuses_goals_closer_than_the_safety_radii(tmp_path):
    d = doc([((-1.0, 0.5, 0.0), (1.0, 0.0, 0.0)), ((-1.0, -0.5, 0.0), (1.0, 0.2, 0.0))])
    path = tmp_path / "close.json"
    path.write_text(json.dumps(d))
    proc = mapp("run", str(path), "--transport", "inprocess", "--no-track", "--no-figures",
                "--out", str(tmp_path / "out"), timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert "robots[1].goal" in proc.stderr and "rho_i + rho_j" in proc.stderr


def test_mapp_run_refuses_an_unreachable_goal(tmp_path):
    wall = [[-0.05, -1.0], [0.05, -1.0], [0.05, 1.0], [-0.05, 1.0]]
    path = tmp_path / "split.json"
    path.write_text(json.dumps(doc([((-1.0, 0.0, 0.0), (1.0, 0.0, 0.0))], [wall])))
    proc = mapp("run", str(path), "--transport", "inprocess", "--no-track", "--no-figures",
                "--out", str(tmp_path / "out"), timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert "robots[0].goal" in proc.stderr and "not reachable" in proc.stderr


def test_mapp_coordinator_refuses_before_connecting(tmp_path):
    import subprocess
    d = doc([((1.6 - RHO - 0.01, 0.0, 0.0), (-1.0, 0.0, math.pi))])
    path = tmp_path / "facing.json"
    path.write_text(json.dumps(d))
    proc = subprocess.run([sys.executable, "-m", "coordinator.cluster", str(path), "--run-id",
                           "t", "--out", str(tmp_path / "out")], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert "mapp-coordinator:" in proc.stderr and "robots[0].start" in proc.stderr
    assert "'r1'" in proc.stderr and "no room to turn" in proc.stderr
