"""The motion model of a robot (common.world.motion) and the problem definition that plans it
(common.planner.definition): a diff-drive robot facing a wall turns on the spot, a unicycle's
scenario plans as it always did."""
from __future__ import annotations

import math

import pytest

from common.planner.definition import ProblemDefinition
from common.world.feasibility import Unplannable, check_plannable
from common.world.motion import DiffDrive, model_of, wrap
from common.world.scenario import ScenarioError, scenario_from_dict


def _scenario(robot_defaults=None, **robot_a):
    return {
        "name": "walls",
        "workspace": {"xmin": 0, "ymin": 0, "xmax": 3, "ymax": 2},
        "robot_defaults": robot_defaults or {},
        "robots": [
            # facing the wall xmax 2 cm beyond its safety radius, its goal behind it
            {"id": "a", "start": [2.8725, 1.0, 0.0], "goal": [0.5, 1.0, 0.0], **robot_a},
            {"id": "b", "start": [0.5, 0.5, math.pi], "goal": [2.5, 1.5, 0.0]},
        ],
    }


def test_a_unicycle_facing_a_wall_is_refused_a_diff_drive_is_not():
    with pytest.raises(Unplannable, match="no room to turn"):
        check_plannable(scenario_from_dict(_scenario()))
    check_plannable(scenario_from_dict(_scenario({"model": "diff-drive"})))


def test_a_diff_drive_robot_faces_its_free_straight_line_on_the_spot():
    scenario = scenario_from_dict(_scenario({"model": "diff-drive"}))
    definition = ProblemDefinition.of(scenario)
    a, b = definition.motions
    # the straight line to its goal (behind it) is free: it turns on the spot to face it,
    # drives it, and turns on the spot to its goal heading
    assert abs(a.start_turn) == pytest.approx(math.pi) and abs(a.goal_turn) == pytest.approx(math.pi)
    # so does b (walls only: the line test leaves the other robots to the planner)
    assert abs(wrap(b.robot.start[2] + b.start_turn - math.atan2(1.0, 2.0))) < 1e-9
    planning = definition.planning
    assert planning.robots[0].model == "unicycle"
    assert math.cos(planning.robots[0].start[2]) < 0.0
    # it stands for its turn first: |turn| / omega_max
    assert planning.planner.hold_for("a") == pytest.approx(abs(a.start_turn) / 0.8)
    check_plannable(planning)              # the curve's poses have room


def test_a_unicycle_scenario_is_its_own_planning_scenario():
    scenario = scenario_from_dict(_scenario(start=[2.5, 1.0, 0.0]))
    assert ProblemDefinition.of(scenario).planning is scenario
    assert "model" not in scenario.to_dict()["robots"][0]
    assert "holds" not in scenario.to_dict()["planner"]


def test_reverse_backs_out_when_turning_costs_more():
    # a robot facing the wall whose goal lies straight behind it, heading the same way:
    # driving backwards needs no turn at all
    scenario = scenario_from_dict(_scenario({"model": "diff-drive", "reverse": True},
                                            goal=[0.5, 1.0, 0.0]))
    a = ProblemDefinition.of(scenario).motions[0]
    assert a.direction == "reverse" and a.start_turn == 0.0 and a.goal_turn == 0.0
    planning = ProblemDefinition.of(scenario).planning.robots[0]
    assert abs(wrap(planning.start[2] - math.pi)) < 1e-9


def test_turn_time_with_and_without_alpha_max():
    r = scenario_from_dict(_scenario({"model": "diff-drive"})).robots[0]
    assert model_of(r).turn_time(math.pi / 2) == pytest.approx(math.pi / 2 / 0.8)
    limited = scenario_from_dict(_scenario({"model": "diff-drive", "alpha_max": 2.0})).robots[0]
    m = model_of(limited)
    assert isinstance(m, DiffDrive)
    # a trapezoid: the angle at omega_max plus the ramps' lost time omega / alpha
    assert m.turn_time(math.pi) == pytest.approx(math.pi / 0.8 + 0.8 / 2.0)
    # a short turn never reaches omega_max: a triangle
    assert m.turn_time(0.1) == pytest.approx(2.0 * math.sqrt(0.1 / 2.0))
    assert math.isinf(model_of(scenario_from_dict(_scenario()).robots[0]).turn_time(0.1))


@pytest.mark.parametrize("fields, where, reason", [
    ({"model": "car"}, "robots[0].model", "unknown motion model"),
    ({"reverse": True}, "robots[0].reverse", "needs model"),
    ({"model": "diff-drive", "v_reverse_max": 0.05}, "robots[0].v_reverse_max", "needs reverse"),
    ({"model": "diff-drive", "reverse": True, "v_reverse_max": 0.01},
     "robots[0].v_reverse_max", "< v_min"),
    ({"model": "diff-drive", "reverse": "yes"}, "robots[0].reverse", "boolean"),
])
def test_bad_model_fields_are_refused_with_field_and_reason(fields, where, reason):
    with pytest.raises(ScenarioError) as info:
        scenario_from_dict(_scenario(**fields))
    assert info.value.field == where and reason in str(info.value)


def test_model_fields_round_trip_through_the_scenario_dict():
    scenario = scenario_from_dict(_scenario({"model": "diff-drive", "reverse": True,
                                             "v_reverse_max": 0.08}))
    again = scenario_from_dict(scenario.to_dict())
    assert again.robots == scenario.robots
    assert again.robots[0].v_reverse_max == 0.08 and again.robots[1].reverse


def test_where_the_straight_line_is_blocked_a_pose_with_room_keeps_its_heading():
    doc = _scenario({"model": "diff-drive"}, start=[2.5, 1.0, math.pi / 2])
    doc["obstacles"] = [{"polygon": [[1.4, 0.6], [1.6, 0.6], [1.6, 1.4], [1.4, 1.4]]}]
    doc["robots"][1]["start"] = [0.5, 0.3, 0.0]
    a = ProblemDefinition.of(scenario_from_dict(doc)).motions[0]
    assert a.plain        # room to drive off, no free line to face: the paper's robot
