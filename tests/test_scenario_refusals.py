"""Scenario validation: every kind of bad document is refused, naming the file and the field
(common.world.scenario; the format: docs/formats.md)."""
from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run without installing the package

from common.world.model import ROBOT_DEFAULT_FIELDS  # noqa: E402
from common.world.scenario import ScenarioError, scenario_from_dict  # noqa: E402
from helpers import base_scenario_dict  # noqa: E402


def _set(path, value):
    """A mutation that sets data[path...] = value (path: keys and list indices)."""
    def apply(d):
        for key in path[:-1]:
            d = d[key]
        d[path[-1]] = value
    return apply


def _del(path):
    def apply(d):
        for key in path[:-1]:
            d = d[key]
        del d[path[-1]]
    return apply


def _both(*mutations):
    def apply(d):
        for m in mutations:
            m(d)
    return apply


NAN, INF = float("nan"), float("inf")
BOWTIE = [[-0.2, -0.2], [0.2, 0.2], [0.2, -0.2], [-0.2, 0.2]]

REFUSALS = [
    # unknown keys
    ("unknown-top", _set(["colour"], 1), "colour"),
    ("unknown-workspace", _set(["workspace", "zmin"], 0), "workspace.zmin"),
    ("unknown-defaults", _set(["robot_defaults", "mass"], 1.0), "robot_defaults.mass"),
    ("id-in-defaults", _set(["robot_defaults", "id"], "x"), "robot_defaults.id"),
    ("unknown-robot", _set(["robots", 1, "colour"], "red"), "robots[1].colour"),
    ("unknown-obstacle", _set(["obstacles", 0, "height"], 1.0), "obstacles[0].height"),
    ("unknown-planner", _set(["planner", "generations"], 5), "planner.generations"),
    # missing fields
    ("missing-workspace", _del(["workspace"]), "workspace"),
    ("missing-xmax", _del(["workspace", "xmax"]), "workspace.xmax"),
    ("missing-robots", _del(["robots"]), "robots"),
    ("missing-id", _del(["robots", 1, "id"]), "robots[1].id"),
    ("missing-start", _del(["robots", 0, "start"]), "robots[0].start"),
    ("missing-goal", _del(["robots", 1, "goal"]), "robots[1].goal"),
    ("missing-polygon", _del(["obstacles", 0, "polygon"]), "obstacles[0].polygon"),
    ("empty-robots", _set(["robots"], []), "robots"),
    # wrong types
    ("top-not-table", _set(["workspace"], [1, 2, 3, 4]), "workspace"),
    ("name-not-string", _set(["name"], 3), "name"),
    ("name-empty", _set(["name"], " "), "name"),
    ("xmin-string", _set(["workspace", "xmin"], "-1.6"), "workspace.xmin"),
    ("xmin-bool", _set(["workspace", "xmin"], False), "workspace.xmin"),
    ("radius-bool", _set(["robot_defaults", "radius"], True), "robot_defaults.radius"),
    ("v-max-null", _set(["robots", 0, "v_max"], None), "robots[0].v_max"),
    ("start-bool", _set(["robots", 0, "start", 1], True), "robots[0].start[1]"),
    ("robots-not-list", _set(["robots"], {"id": "a"}), "robots"),
    ("robot-not-table", _set(["robots", 1], "b"), "robots[1]"),
    ("obstacles-not-list", _set(["obstacles"], "box"), "obstacles"),
    ("id-not-string", _set(["robots", 0, "id"], 7), "robots[0].id"),
    ("degree-float", _set(["planner", "degree"], 3.0), "planner.degree"),
    ("degree-bool", _set(["planner", "degree"], True), "planner.degree"),
    ("seed-string", _set(["planner", "seed"], "1"), "planner.seed"),
    ("alpha1-string", _set(["planner", "alpha1"], "x"), "planner.alpha1"),
    ("schedule-int", _set(["planner", "schedule"], 1), "planner.schedule"),
    ("huge-int-as-float", _set(["workspace", "xmax"], 10**400), "workspace.xmax"),
    # NaN / inf
    ("xmin-nan", _set(["workspace", "xmin"], NAN), "workspace.xmin"),
    ("goal-inf", _set(["robots", 0, "goal", 2], INF), "robots[0].goal[2]"),
    ("v-max-nan", _set(["robot_defaults", "v_max"], NAN), "robot_defaults.v_max"),
    ("vertex-nan", _set(["obstacles", 0, "polygon", 1, 0], NAN), "obstacles[0].polygon[1][0]"),
    ("alpha1-inf", _set(["planner", "alpha1"], INF), "planner.alpha1"),
    # workspace bounds
    ("xmin-ge-xmax", _set(["workspace", "xmin"], 1.6), "workspace.xmin"),
    ("ymin-ge-ymax", _set(["workspace", "ymin"], 2.0), "workspace.ymin"),
    # robot parameters
    *[(f"{k}-zero-default", _set(["robot_defaults", k], 0.0), f"robot_defaults.{k}")
      for k in ROBOT_DEFAULT_FIELDS],
    *[(f"{k}-negative-robot", _set(["robots", 1, k], -0.1), f"robots[1].{k}")
      for k in ROBOT_DEFAULT_FIELDS],
    ("vmin-gt-vmax-defaults", _set(["robot_defaults", "v_min"], 0.2), "robot_defaults.v_min"),
    ("vmin-gt-vmax-robot", _both(_set(["robots", 1, "v_min"], 0.09), _set(["robots", 1, "v_max"], 0.08)),
     "robots[1].v_min"),
    ("vpref-above", _set(["robots", 0, "v_pref"], 0.2), "robots[0].v_pref"),
    ("vpref-below", _set(["robot_defaults", "v_pref"], 0.01), "robot_defaults.v_pref"),
    ("safety-lt-radius", _set(["robots", 0, "safety_radius"], 0.05), "robots[0].safety_radius"),
    # ids
    ("id-space", _set(["robots", 0, "id"], "a b"), "robots[0].id"),
    ("id-empty", _set(["robots", 0, "id"], ""), "robots[0].id"),
    ("id-unicode", _set(["robots", 0, "id"], "é"), "robots[0].id"),
    ("id-newline", _set(["robots", 0, "id"], "a\n"), "robots[0].id"),
    ("id-duplicate", _set(["robots", 1, "id"], "a"), "robots[1].id"),
    # poses
    ("start-2", _set(["robots", 0, "start"], [-1.0, -0.5]), "robots[0].start"),
    ("goal-4", _set(["robots", 1, "goal"], [1.0, -0.5, 0.0, 0.0]), "robots[1].goal"),
    ("start-string", _set(["robots", 0, "start"], "origin"), "robots[0].start"),
    # polygons
    ("polygon-2", _set(["obstacles", 0, "polygon"], [[0, 0], [0.1, 0]]), "obstacles[0].polygon"),
    ("polygon-closed-2", _set(["obstacles", 0, "polygon"], [[0, 0], [0.1, 0], [0, 0]]), "obstacles[0].polygon"),
    ("polygon-not-list", _set(["obstacles", 0, "polygon"], 4), "obstacles[0].polygon"),
    ("vertex-3d", _set(["obstacles", 0, "polygon", 2], [0.2, 0.2, 0.0]), "obstacles[0].polygon[2]"),
    ("bowtie", _set(["obstacles", 0, "polygon"], BOWTIE), "obstacles[0].polygon"),
    ("collinear", _set(["obstacles", 0, "polygon"], [[0, 0], [0.1, 0], [0.2, 0]]), "obstacles[0].polygon"),
    ("repeated-vertex", _set(["obstacles", 0, "polygon", 2], [0.2, -0.2]), "obstacles[0].polygon[2]"),
    # clearance from walls and obstacles
    ("start-outside", _set(["robots", 0, "start"], [-2.0, -0.5, 0.0]), "robots[0].start"),
    ("start-near-wall", _set(["robots", 0, "start"], [-1.5, -0.5, 0.0]), "robots[0].start"),
    ("goal-near-top", _set(["robots", 1, "goal"], [1.0, 0.95, 0.0]), "robots[1].goal"),
    ("goal-near-obstacle", _set(["robots", 1, "goal"], [0.3, 0.0, 0.0]), "robots[1].goal"),
    ("start-inside-obstacle", _set(["robots", 0, "start"], [0.0, 0.0, 0.0]), "robots[0].start"),
    ("big-rho-near-wall", _set(["robots", 0, "safety_radius"], 0.7), "robots[0].start"),
    # separation
    ("starts-close", _set(["robots", 1, "start"], [-1.0, -0.3, 0.0]), "robots[1].start"),
    ("goals-close", _set(["robots", 1, "goal"], [1.0, 0.3, 0.0]), "robots[1].goal"),
    # planner
    ("degree-0", _set(["planner", "degree"], 0), "planner.degree"),
    ("free-points-0", _set(["planner", "free_points"], 0), "planner.free_points"),
    ("samples-9", _set(["planner", "samples"], 9), "planner.samples"),
    ("time-step-0", _set(["planner", "time_step"], 0.0), "planner.time_step"),
    ("epochs-0", _set(["planner", "epochs"], 0), "planner.epochs"),
    ("evaluations-0", _set(["planner", "evaluations"], 0), "planner.evaluations"),
    ("population-factor-0", _set(["planner", "population_factor"], 0), "planner.population_factor"),
    ("seed-negative", _set(["planner", "seed"], -1), "planner.seed"),
    ("schedule-bad", _set(["planner", "schedule"], "star"), "planner.schedule"),
    ("alpha2-negative", _set(["planner", "alpha2"], -1.0), "planner.alpha2"),
    ("displacement-zero", _set(["planner", "displacement_bound"], 0.0), "planner.displacement_bound"),
    ("weights-crossed", _set(["planner", "weight_min"], 6.0), "planner.weight_min"),
    ("curvature-margin-1", _set(["planner", "curvature_margin"], 1.0), "planner.curvature_margin"),
    ("epsilon-level-1", _set(["planner", "epsilon_level"], 1.0), "planner.epsilon_level"),
    ("epsilon-cost-cap-0", _set(["planner", "epsilon_cost_cap"], 0.0), "planner.epsilon_cost_cap"),
    ("planner-not-table", _set(["planner"], [1]), "planner"),
]


@pytest.mark.parametrize("mutate, field", [r[1:] for r in REFUSALS], ids=[r[0] for r in REFUSALS])
def test_refusal(mutate, field):
    data = base_scenario_dict()
    mutate(data)
    with pytest.raises(ScenarioError) as info:
        scenario_from_dict(data, file="test.toml")
    assert info.value.field == field, str(info.value)
    assert info.value.file == "test.toml"
    assert str(info.value).startswith(f"test.toml: {field}: ")
    assert info.value.reason


def test_not_a_dict():
    with pytest.raises(ScenarioError):
        scenario_from_dict([1, 2])  # type: ignore[arg-type]
