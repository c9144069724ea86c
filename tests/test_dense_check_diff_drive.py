"""The dense check of diff-drive entries (common.plans.validate; docs/formats.md, `motions`).

Each check of a diff-drive robot's motions is pinned by a hand-built plan that keeps it and
the same plan broken in that one rule, which must be refused naming the rule's kind. The
entries are written here, not by the planner: a straight NURBS (or an exact circular arc),
a turn on the spot before the departure, one after the arrival, a drive forward or in reverse.
"""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from common.plans.plan import PlanError, check_plan, robot_entry
from common.plans.validate import validate_plan
from common.world.model import PlannerConfig, Robot, Scenario, Workspace
from coordinator.cli import main

V = 0.1              # m/s
OMEGA = 0.8          # rad/s, the paper robot's omega_max
WS = Workspace(-2.0, -1.2, 2.0, 1.2)
HALF_TURN = math.pi / OMEGA        # s, a turn of pi without alpha_max
QUARTER_TURN = 0.5 * math.pi / OMEGA


def clamped(n: int, degree: int = 3) -> list[float]:
    spans = n - degree
    return [0.0] * (degree + 1) + [i / spans for i in range(1, spans)] + [1.0] * (degree + 1)


def turn(angle: float, start: float, duration: float) -> dict:
    return {"kind": "turn", "angle": angle, "start": start, "duration": duration}


def drive(start: float, duration: float, speed: float = V, direction: str = "forward") -> dict:
    return {"kind": "drive", "direction": direction, "start": start, "duration": duration,
            "speed": speed}


def straight(rid: str = "a", p0=(-1.0, 0.0), p1=(1.0, 0.0), speed: float = V,
             departure: float = 0.0, motions: list[dict] | None = None,
             model: str | None = "diff-drive") -> dict:
    """A straight degree-3 curve p0 -> p1 driven at `speed` from `departure`."""
    points = np.linspace(np.asarray(p0, float), np.asarray(p1, float), 5)
    travel = float(np.hypot(*np.subtract(p1, p0))) / speed
    out = {"id": rid, "degree": 3, "control_points": points.tolist(), "weights": [1.0] * 5,
           "knots": clamped(5), "speed": speed, "length": travel * speed, "travel_time": travel}
    if departure:
        out["departure"] = departure
    if model is not None:
        out["model"] = model
    if motions is not None:
        out["motions"] = motions
    return out


def turned_around(**kw) -> dict:
    """The standard case: the robot faces away from its goal (heading pi at (-1, 0)), turns
    by pi on the spot, drives 2 m forward in 20 s, and turns by pi/2 to face +y at its goal."""
    departure = kw.pop("departure", HALF_TURN)
    start_turn = kw.pop("start_turn", turn(math.pi, 0.0, HALF_TURN))
    goal_turn = kw.pop("goal_turn", turn(0.5 * math.pi, departure + 20.0, QUARTER_TURN))
    the_drive = kw.pop("drive", drive(departure, 20.0))
    motions = [m for m in (start_turn, the_drive, goal_turn) if m is not None]
    return straight(departure=departure, motions=motions, **kw)


def robot(start=(-1.0, 0.0, math.pi), goal=(1.0, 0.0, 0.5 * math.pi), rid: str = "a",
          **kw) -> Robot:
    kw.setdefault("model", "diff-drive")
    return Robot(rid, start, goal, omega_max=OMEGA, **kw)


def scenario(*robots: Robot) -> Scenario:
    return Scenario("diff-drive", WS, (), tuple(robots), PlannerConfig())


def kinds(entries, *robots: Robot) -> list[str]:
    entries = entries if isinstance(entries, list) else [entries]
    report = validate_plan({"robots": entries}, scenario(*(robots or (robot(),))))
    return sorted(v.kind for v in report.violations)


def violations(entry: dict, r: Robot | None = None):
    return validate_plan({"robots": [entry]}, scenario(r or robot())).violations


# --- the feasible cases -------------------------------------------------------------------------
def test_a_robot_that_turns_around_drives_and_turns_at_its_goal_is_feasible():
    assert kinds(turned_around()) == []


def test_a_start_turn_is_the_same_either_way_round():
    # -pi and pi end in the same heading: the check compares wrapped headings.
    assert kinds(turned_around(start_turn=turn(-math.pi, 0.0, HALF_TURN))) == []


def test_a_diff_drive_robot_facing_its_curve_needs_no_motions():
    assert kinds(straight(model=None), robot(start=(-1.0, 0.0, 0.0), goal=(1.0, 0.0, 0.0))) == []
    assert kinds(straight(), robot(start=(-1.0, 0.0, 0.0), goal=(1.0, 0.0, 0.0))) == []


def test_without_its_turns_the_robot_faces_the_wrong_way():
    # The same curve without motions: checked as a unicycle, its start heading is off by pi.
    bad = violations(straight(model=None))
    assert sorted(v.kind for v in bad) == ["heading", "heading"]
    assert any("start heading off by 180 deg" in v.message for v in bad)


# --- headings -----------------------------------------------------------------------------------
def test_a_start_turn_that_does_not_reach_the_curve_s_tangent_is_a_heading_violation():
    bad = violations(turned_around(start_turn=turn(0.5 * math.pi, 0.0, HALF_TURN)))
    assert [v.kind for v in bad] == ["heading"]
    assert "start heading off by 90 deg after the start turn of 90 deg" in bad[0].message


def test_a_goal_turn_that_does_not_reach_the_goal_heading_is_a_heading_violation():
    bad = violations(turned_around(goal_turn=turn(-0.5 * math.pi, 20.0 + HALF_TURN,
                                                  QUARTER_TURN)))
    assert [v.kind for v in bad] == ["heading"]
    assert "goal heading off by 180 deg before the goal turn of -90 deg" in bad[0].message


def test_the_goal_turn_counts_in_the_goal_heading():
    # Without its goal turn the robot arrives facing +x, not the goal's +y.
    assert kinds(turned_around(goal_turn=None)) == ["heading"]


# --- turn windows -------------------------------------------------------------------------------
def test_a_start_turn_faster_than_omega_max_allows_is_a_motion_violation():
    assert kinds(turned_around(departure=1.0001 * HALF_TURN,
                               start_turn=turn(math.pi, 0.0, 1.0001 * HALF_TURN))) == []
    bad = violations(turned_around(start_turn=turn(math.pi, 0.0, 0.99 * HALF_TURN)))
    assert [v.kind for v in bad] == ["motion"]
    assert "start turn of 180 deg" in bad[0].message and "less than" in bad[0].message
    assert bad[0].time == 0.0 and bad[0].amount == pytest.approx(0.01 * HALF_TURN)


def test_a_turn_must_allow_for_alpha_max_ramps():
    # With alpha_max = 0.4 rad/s^2 a turn of pi takes pi/0.8 + 0.8/0.4 s (a trapezoid), one
    # of pi/2 2 sqrt(pi/2 / 0.4) = 3.96 s (a triangle: it never reaches omega_max).
    ramped = robot(alpha_max=0.4)
    need = HALF_TURN + 2.0
    at_goal = turn(0.5 * math.pi, need + 20.0, 3.97)
    entry = turned_around(departure=need, start_turn=turn(math.pi, 0.0, need), goal_turn=at_goal)
    assert kinds(entry, ramped) == []
    short = turned_around(departure=need, start_turn=turn(math.pi, 0.0, HALF_TURN),
                          goal_turn=at_goal)
    assert kinds(short, ramped) == ["motion"]
    triangle = turned_around(departure=need, start_turn=turn(math.pi, 0.0, need),
                             goal_turn=turn(0.5 * math.pi, need + 20.0, 3.9))
    assert kinds(triangle, ramped) == ["motion"]


def test_a_goal_turn_faster_than_omega_max_allows_is_a_motion_violation():
    bad = violations(turned_around(goal_turn=turn(0.5 * math.pi, 20.0 + HALF_TURN,
                                                  0.5 * QUARTER_TURN)))
    assert [v.kind for v in bad] == ["motion"]
    assert "goal turn of 90 deg" in bad[0].message


def test_a_start_turn_that_ends_after_the_departure_is_a_motion_violation():
    late = turned_around(start_turn=turn(math.pi, 1.0, HALF_TURN))
    bad = violations(late)
    assert [v.kind for v in bad] == ["motion"]
    assert "ends after the departure" in bad[0].message
    assert bad[0].amount == pytest.approx(1.0)
    # The same turn with a departure after it is fine (the robot stands until then).
    assert kinds(turned_around(departure=HALF_TURN + 1.0,
                               start_turn=turn(math.pi, 1.0, HALF_TURN))) == []


def test_a_goal_turn_that_starts_before_the_arrival_is_a_motion_violation():
    arrival = HALF_TURN + 20.0
    bad = violations(turned_around(goal_turn=turn(0.5 * math.pi, arrival - 2.0, QUARTER_TURN)))
    assert [v.kind for v in bad] == ["motion"]
    assert "starts before the arrival" in bad[0].message
    assert bad[0].amount == pytest.approx(2.0, rel=1e-3)
    assert kinds(turned_around(goal_turn=turn(0.5 * math.pi, arrival + 5.0, QUARTER_TURN))) == []


# --- the model ----------------------------------------------------------------------------------
def test_a_unicycle_robot_cannot_turn_on_the_spot():
    bad = violations(turned_around(), robot(model="unicycle"))
    assert sorted(v.kind for v in bad) == ["model", "motion", "motion"]
    assert sum("cannot turn on the spot" in v.message for v in bad) == 2


def test_an_entry_for_another_model_is_a_model_violation():
    facing = robot(start=(-1.0, 0.0, 0.0), goal=(1.0, 0.0, 0.0), model="unicycle")
    assert kinds(straight(motions=[drive(0.0, 20.0)]), facing) == ["model"]
    assert kinds(straight(model=None), facing) == []


def test_a_reverse_drive_needs_a_robot_with_reverse():
    # Facing -x at both ends: the curve runs +x, the robot drives it back first.
    backwards = straight(motions=[drive(0.0, 20.0, direction="reverse")])
    ends = dict(start=(-1.0, 0.0, math.pi), goal=(1.0, 0.0, math.pi))
    assert kinds(backwards, robot(**ends, reverse=True)) == []
    bad = violations(backwards, robot(**ends))
    assert [v.kind for v in bad] == ["motion"] and "reverse = false" in bad[0].message
    assert kinds(backwards, robot(**ends, model="unicycle")) == ["model", "motion"]


def test_a_reverse_drive_faces_the_curve_s_tangent_plus_pi():
    forward_facing = robot(start=(-1.0, 0.0, 0.0), goal=(1.0, 0.0, 0.0), reverse=True)
    bad = violations(straight(motions=[drive(0.0, 20.0, direction="reverse")]), forward_facing)
    assert [v.kind for v in bad] == ["heading", "heading"]
    assert "(driving in reverse)" in bad[0].message


# --- speeds and curvature -----------------------------------------------------------------------
def test_the_reverse_speed_is_bounded_by_v_reverse_max():
    ends = dict(start=(-1.0, 0.0, math.pi), goal=(1.0, 0.0, math.pi), reverse=True)
    slow = robot(**ends, v_reverse_max=0.06)

    def backwards(speed):
        return straight(speed=speed, motions=[drive(0.0, 2.0 / speed, speed, "reverse")])
    assert kinds(backwards(0.06), slow) == []
    bad = violations(backwards(0.08), slow)
    assert [v.kind for v in bad] == ["speed"]
    assert "reverse speed 0.08 m/s outside [0.05, 0.06]" in bad[0].message
    assert bad[0].amount == pytest.approx(0.02)
    # Without v_reverse_max the reverse speed is bounded by v_max; forward is unchanged.
    assert kinds(backwards(0.1), robot(**ends)) == []
    facing = robot(start=(-1.0, 0.0, 0.0), goal=(1.0, 0.0, 0.0), reverse=True,
                   v_reverse_max=0.06)
    assert kinds(straight(speed=0.08, motions=[drive(0.0, 25.0, 0.08)]), facing) == []


def reverse_arc(radius: float) -> tuple[dict, Robot]:
    """A quarter circle of `radius` from (0, 0) along +x turning left, driven in reverse."""
    sweep = 0.5 * math.pi
    points = [[0.0, 0.0], [radius * math.tan(sweep / 2), 0.0],
              [radius * math.sin(sweep), radius * (1.0 - math.cos(sweep))]]
    travel = radius * sweep / V
    entry = {"id": "a", "degree": 2, "control_points": points,
             "weights": [1.0, math.cos(sweep / 2), 1.0], "knots": [0, 0, 0, 1, 1, 1],
             "speed": V, "travel_time": travel, "model": "diff-drive",
             "motions": [drive(0.0, travel, direction="reverse")]}
    r = robot(start=(0.0, 0.0, math.pi), goal=(points[2][0], points[2][1], sweep - math.pi),
              reverse=True)
    return entry, r


def test_the_curvature_bound_holds_in_reverse_too():
    # omega_max / v = 8 1/m: a radius of 0.2 m (5 1/m) is fine, 0.1 m (10 1/m) is not.
    assert kinds(*reverse_arc(0.2)) == []
    assert kinds(*reverse_arc(0.1)) == ["curvature"]


# --- the drive against the entry's timing -------------------------------------------------------
@pytest.mark.parametrize("the_drive, words", [
    (drive(HALF_TURN + 1.0, 20.0), "the drive starts at"),
    (drive(HALF_TURN, 25.0), "the drive lasts 25.0000 s but the curve takes 20.0000 s"),
    (drive(HALF_TURN, 20.0, speed=0.09), "the drive's speed 0.09 m/s is not the entry's"),
])
def test_a_drive_that_is_not_the_entry_s_timing_is_a_timing_violation(the_drive, words):
    bad = violations(turned_around(drive=the_drive))
    assert [v.kind for v in bad] == ["timing"]
    assert words in bad[0].message


# --- the pair check -----------------------------------------------------------------------------
def test_a_robot_stands_on_its_start_while_it_turns():
    # b crosses a's start during a's start turn (before a departs): they collide.
    a = turned_around()
    b = straight("b", p0=(-1.0, -1.0), p1=(-1.0, 1.0), model=None)   # at (-1, 0) at t = 10 s
    rb = Robot("b", (-1.0, -1.0, 0.5 * math.pi), (-1.0, 1.0, 0.5 * math.pi), omega_max=OMEGA)
    assert kinds([a, b], robot(), rb) == []   # a has left (-1, 0) by t = 10 s
    late = turned_around(departure=12.0, start_turn=turn(math.pi, 0.0, HALF_TURN))
    assert kinds([late, b], robot(), rb) == ["separation"]


# --- the format ---------------------------------------------------------------------------------
def test_robot_entry_writes_model_and_motions_only_when_given():
    from common.curves.encoding import Curve
    curve = Curve(np.array([[0.0, 0.0], [0.5, 0.0], [1.0, 0.0], [1.5, 0.0]]), np.ones(4), V)
    plain = robot_entry("a", 3, curve, 1.5, True)
    assert "model" not in plain and "motions" not in plain
    motions = [turn(math.pi, 0.0, HALF_TURN), drive(HALF_TURN, 15.0)]
    given = robot_entry("a", 3, curve, 1.5, True, motions=motions)
    assert given["model"] == "diff-drive" and given["motions"] == motions
    assert {k: v for k, v in given.items() if k not in ("model", "motions")} == plain
    check_plan({"format": "mapp-plan/1", "robots": [given]})


@pytest.mark.parametrize("motions, words", [
    ([turn("x", 0, 1), drive(1, 20)], "robots[0].motions[0].angle: must be a number"),
    ([turn(1, 0, float("inf")), drive(1, 20)], "robots[0].motions[0].duration: must be finite"),
    ([turn(1, -1, 1), drive(1, 20)], "robots[0].motions[0].start: must be >= 0"),
    ([{"kind": "spin"}, drive(1, 20)], "robots[0].motions[0].kind: expected \"turn\" or"),
    ([drive(0, 20), drive(20, 20)], "robots[0].motions[1]: a second drive"),
    ([turn(1, 0, 2), turn(1, 2, 2), drive(4, 20)], "robots[0].motions[1]: a turn right after"),
    ([turn(1, 0, 2)], "robots[0].motions: no drive"),
    ([dict(drive(0, 20), direction="sideways")], "robots[0].motions[0].direction: unknown"),
    ([dict(drive(0, 20), speed=0)], "robots[0].motions[0].speed: must be in (0,"),
    ([{k: v for k, v in drive(0, 20).items() if k != "duration"}],
     "robots[0].motions[0].duration: missing"),
    ("turn", "robots[0].motions: expected a list"),
    ([7], "robots[0].motions[0]: expected an object"),
])
def test_malformed_motions_are_refused_naming_the_field(motions, words):
    entry = straight(motions=motions)
    with pytest.raises(PlanError) as refusal:
        check_plan({"format": "mapp-plan/1", "robots": [entry]}, "p.json")
    assert words in str(refusal.value) and str(refusal.value).startswith("p.json: ")


@pytest.mark.parametrize("model, words", [
    ("car", "robots[0].model: unknown motion model 'car'"),
    (None, "robots[0].motions: only a diff-drive entry has motions"),
    ("unicycle", "robots[0].motions: only a diff-drive entry has motions"),
])
def test_motions_need_the_diff_drive_model(model, words):
    with pytest.raises(PlanError, match=words.replace("[", r"\[").replace("]", r"\]")):
        check_plan({"format": "mapp-plan/1", "robots": [straight(model=model, motions=[
            drive(0, 20)])]})


# --- mapp validate ------------------------------------------------------------------------------
def test_mapp_validate_checks_a_plan_with_motions_end_to_end(tmp_path, capsys):
    s = scenario(robot(alpha_max=0.4))
    need = HALF_TURN + 2.0
    plan = {"format": "mapp-plan/1", "scenario": s.to_dict(),
            "robots": [turned_around(departure=need, start_turn=turn(math.pi, 0.0, need),
                                     goal_turn=turn(0.5 * math.pi, need + 20.0, 4.0))]}
    path = tmp_path / "plan.json"
    path.write_text(json.dumps(plan))
    assert main(["validate", str(path)]) == 0
    assert capsys.readouterr().out.splitlines()[-1] == "feasible"
    plan["robots"][0]["motions"][0]["duration"] = HALF_TURN   # too fast with alpha_max
    path.write_text(json.dumps(plan))
    assert main(["validate", str(path)]) == 1
    out = capsys.readouterr().out
    assert "violation [motion] a: start turn of 180 deg in [0.0000, 3.9270] s lasts 3.9270 s, " \
           "less than the 5.9270 s" in out
    assert out.splitlines()[-1] == "NOT feasible"
