"""The diff-drive benchmark family: every layout draws certified instances of diff-drive
robots in tight spots, and its section renders what a run measured."""
from __future__ import annotations

import math

import numpy as np
import pytest

from benchmarks.diff_drive_family import LAYOUTS, ROBOTS, draw, instances
from common.planner.definition import ProblemDefinition
from common.planner.fallback.certificate import certify
from common.world.obstacle_field import ObstacleField
from common.world.scenario import scenario_from_dict

FIRST = {i.layout: i for i in instances(quick=True)}


@pytest.mark.parametrize("layout", LAYOUTS)
def test_each_layout_draws_a_certified_diff_drive_instance(layout):
    doc, record = draw(FIRST[layout])
    scenario = scenario_from_dict(doc, file=record["name"])
    assert all(r.model == "diff-drive" for r in scenario.robots)
    assert certify(ProblemDefinition.of(scenario).planning).ok
    assert record["certificate"].startswith("certified")
    assert record["seed"][-1] == record["attempts"] - 1   # the redraws are counted
    # the same seed draws the same instance
    assert draw(FIRST[layout])[0] == doc


def test_facing_walls_starts_face_a_wall_a_few_cm_beyond_rho():
    doc, record = draw(FIRST["facing-walls"])
    scenario = scenario_from_dict(doc, file=record["name"])
    field = ObstacleField.of(scenario)
    for r in scenario.robots:
        gap = float(field.clearance(np.array([r.start[:2]]))[0]) - r.safety_radius
        ahead = (r.start[0] + gap * math.cos(r.start[2]), r.start[1] + gap * math.sin(r.start[2]))
        assert 0 < gap < 0.06
        # the wall is ahead: a step of `gap` along the heading comes (almost) to rho
        assert float(field.clearance(np.array([ahead]))[0]) < r.safety_radius + 0.25 * gap


def test_the_papers_robots_facing_walls_turn_on_the_spot():
    """Closer to the wall than its turning radius (6.25 cm at v_min), the paper's robot has no
    room to curve away forward: the problem definition turns each on the spot."""
    paper = next(i for i in instances() if i.layout == "facing-walls"
                 and i.params["team"] == "paper")
    _, record = draw(paper)
    assert record["motions"]["start_turns"] == record["robots"]


def test_teams_mix_reverse_and_robot_kinds():
    docs = [draw(i)[0] for i in instances() if i.layout == "window"]
    robots = [r for d in docs for r in d["robots"]]
    assert {r.get("reverse", False) for r in robots} == {True, False}
    assert {r["radius"] for r in robots} == {ROBOTS["turtlebot"]["radius"],
                                             ROBOTS["paper"]["radius"]}


def test_section_reports_each_layout_with_its_failures():
    from benchmarks.report.diff_drive_section import diff_drive_section
    from benchmarks.suites.diff_drive_runs import diff_drive_summary

    _, record = draw(FIRST["alcoves"])
    ok = {"name": record["name"], "layout": "alcoves", "robots": record["robots"],
          "motions": record["motions"], "returncode": 0, "feasible": True, "valid": True,
          "solved": True, "method": "coevolution", "epochs_to_feasible": 1, "cost": 1.0,
          "violation": 0.0, "arrival_over_bound": 1.25, "cpu_s": 3.0, "wall_s": 4.0,
          "reasons": [], "violations": [], "error": None}
    bad = dict(ok, name="other", feasible=False, valid=False, solved=False,
               arrival_over_bound=None, reasons=["r1: start heading off by 180 deg"])
    manifest = [record, dict(record, name="other")]
    text = diff_drive_section({"diff_drive": {
        "manifest": manifest, "rows": [ok, bad], "summary": diff_drive_summary([ok, bad]),
        "command": "mapp run", "budget": "default settings",
        "meta": {"date": "2026-12-22 12:00 UTC", "commit": "abc"}}})
    assert "Measured 2026-12-22 12:00 UTC at commit abc" in text and "1/2 solved" in text
    assert "| alcoves |" in text and "50 %" in text and "1.25 / 1.25 / 1.25" in text
    assert "r1: start heading off by 180 deg" in text
