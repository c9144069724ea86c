"""The execution's verdict, produced for real: a tracked `mapp run` over zenoh whose robot is
pushed past every margin (tests/fault_models.py: it slides sideways while it drives, which
neither the plan nor the trackers know of) really overlaps another robot or really leaves its
tube. The run exits 4, saying why on its last line, and report.json holds what happened."""
from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from helpers import SMALL, mapp, read_json

pytestmark = pytest.mark.timeout(300)
TESTS = Path(__file__).resolve().parent

# Two paper robots on parallel lanes 0.25 m apart (0.215 m needed, 0.11 m for the bodies).
LANES = {"name": "lanes", "workspace": {"xmin": -1.6, "ymin": -1.0, "xmax": 1.6, "ymax": 1.0},
         "robots": [{"id": "low", "start": [-1.2, -0.125, 0.0], "goal": [1.2, -0.125, 0.0]},
                    {"id": "high", "start": [-1.2, 0.125, 0.0], "goal": [1.2, 0.125, 0.0]}]}


def run_with_drift(tmp_path, drift: str) -> tuple[int, str, dict, dict]:
    """`mapp run` of LANES with robot `high` sliding as `drift` says ("AFTER_S:VX:VY")."""
    scenario = tmp_path / "lanes.json"
    scenario.write_text(json.dumps(LANES))
    out = tmp_path / "o"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(TESTS.parent), str(TESTS)]),
           "MAPP_TRACKER_MODEL": "fault_models:from_env", "MAPP_TEST_FAULT": f"high:drift:{drift}"}
    proc = mapp("run", str(scenario), "--out", str(out), "--no-figures", *SMALL, env=env)
    return proc.returncode, proc.stderr, read_json(out / "plan.json"), \
        read_json(out / "report.json")


def test_a_robot_pushed_into_its_neighbour_overlaps_it_and_the_run_exits_4(tmp_path):
    """`high` slides towards `low` at 0.07 m/s from t = 2 s: the field pulls it back at up to
    v G(D), which balances the slide about 0.2 m off its lane, so the bodies overlap."""
    code, stderr, plan, report = run_with_drift(tmp_path, "2:0.0:-0.07")
    assert plan["feasible"] is True and report["feasible"] is True   # the plan was safe
    assert code == 4, stderr
    last = stderr.strip().splitlines()[-1]
    assert "execution failed: bodies overlapped: low and high" in last, last
    ex = report["execution"]
    assert ex["success"] is False and ex["fault"] is None
    assert ex["collisions"] >= 1 and ex["collision_instants"] > 0
    event = ex["collision_events"][0]
    assert event["robots"] == ["low", "high"] and event["t_start"] > 2.0
    assert event["min_distance_m"] < 2 * 0.055 and ex["min_separation_m"] < 2 * 0.055
    high = next(r for r in ex["robots"] if r["id"] == "high")
    assert high["within_tube"] is False and high["body_within_bound"] is False


def test_a_robot_pushed_off_its_path_leaves_its_tube_and_the_run_exits_4(tmp_path):
    """`high` slides away from `low` (0.05 m/s): no overlap, but outside its tube."""
    code, stderr, plan, report = run_with_drift(tmp_path, "2:0.0:0.05")
    assert plan["feasible"] is True
    assert code == 4, stderr
    last = stderr.strip().splitlines()[-1]
    assert "execution failed: robot high left its tube" in last, last
    ex = report["execution"]
    assert ex["success"] is False and ex["fault"] is None and ex["collisions"] == 0
    high, low = (next(r for r in ex["robots"] if r["id"] == name) for name in ("high", "low"))
    assert high["within_tube"] is False
    assert high["max_tube_deviation_m"] > high["tube_radius_m"] + 0.01
    assert low["within_tube"] is True and low["arrival_time_s"] is not None
