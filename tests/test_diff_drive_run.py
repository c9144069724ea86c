"""A diff-drive robot facing a wall 2 cm beyond its safety radius (issue #30's first "done
when"): the paper's unicycle there is refused, the diff-drive robot plans, its plan passes
`mapp validate`, and its tracked execution under the worst accepted disturbance keeps every
body apart, turning on the spot first."""
from __future__ import annotations

import json
import math

import pytest

from helpers import mapp, read_json

pytestmark = pytest.mark.timeout(300)

RHO = 0.1075
FACING_WALL = {
    "name": "facing-wall",
    "workspace": {"xmin": 0.0, "ymin": 0.0, "xmax": 3.0, "ymax": 2.0},
    "robot_defaults": {"model": "diff-drive"},
    "robots": [
        # its centre 2 cm beyond rho from the wall xmax, heading straight at it
        {"id": "a", "start": [3.0 - RHO - 0.02, 1.0, 0.0], "goal": [0.5, 1.0, 0.0]},
        {"id": "b", "start": [0.5, 0.5, math.pi], "goal": [2.5, 1.5, 0.0]},
    ],
}


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("facing-wall")
    scenario = tmp / "facing-wall.json"
    scenario.write_text(json.dumps(FACING_WALL))
    out = tmp / "run"
    done = mapp("run", str(scenario), "--seed", "1", "--transport", "inprocess",
                "--no-figures", "--disturbance-mode", "worst", "--out", str(out))
    return done, out


def test_the_paper_s_robot_there_is_refused_for_lack_of_turning_room(tmp_path):
    doc = json.loads(json.dumps(FACING_WALL))
    del doc["robot_defaults"]
    (tmp_path / "unicycle.json").write_text(json.dumps(doc))
    done = mapp("run", str(tmp_path / "unicycle.json"), "--transport", "inprocess",
                "--no-track", "--out", str(tmp_path / "out"))
    assert done.returncode == 2 and "no room to turn" in done.stderr


def test_the_diff_drive_robot_plans_and_validates(run):
    done, out = run
    assert done.returncode == 0, done.stderr[-3000:]
    plan = read_json(out / "plan.json")
    assert plan["feasible"] and plan["dense_check"]["passed"]
    check = mapp("validate", str(out / "plan.json"))
    assert check.returncode == 0, check.stdout + check.stderr
    a = next(e for e in plan["robots"] if e["id"] == "a")
    assert a["model"] == "diff-drive"
    first = a["motions"][0]
    # it turns on the spot before it drives, and departs once the turn is done
    assert first["kind"] == "turn" and abs(first["angle"]) > math.pi / 2
    assert first["start"] + first["duration"] <= a["departure"] + 1e-9
    assert first["duration"] >= abs(first["angle"]) / 0.8 * (1 - 1e-9)


def test_its_execution_under_the_worst_accepted_disturbance_keeps_the_bodies_apart(run):
    done, out = run
    assert done.returncode == 0, done.stderr[-3000:]
    ex = read_json(out / "report.json")["execution"]
    assert ex["disturbance_mode"] == "worst" and ex["disturbance_m_s"] > 0
    assert ex["collisions"] == 0 and ex["fault"] is None and ex["success"]
    assert ex["min_separation_m"] >= 2 * 0.055
    for robot in ex["robots"]:
        assert robot["body_within_bound"], robot
