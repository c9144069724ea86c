"""Acceleration limits (a_max, alpha_max): the scenario fields, the plan's ramped timing, the
dense check of it, trackers that ramp their commands, and a tracked run that keeps its bodies
apart under the worst disturbance and arrives when the ramped plan says (docs/tracking.md)."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from common.plans.ramp import SpeedProfile, schedule_gap
from common.plans.validate import validate_plan
from common.planner.constraints import separation_needed
from common.tracking.clock import LockstepClock, STEP_FACTOR, ramp_lead_s
from common.tracking.defaults import DEFAULT_GOAL_TOL
from common.tracking.robot import Unicycle
from common.tracking.simulation import simulate
from common.tracking.tracker import PathTracker
from common.world.model import PlannerConfig, Robot
from common.world.scenario import ScenarioError, load_scenario, scenario_from_dict
from coordinator.pipeline import track_options
from coordinator.tracker_pool import track_inprocess
from disturbances import PathFrameDisturbance
from helpers import mapp, read_json
from test_dense_check import RHO, V, crossing_pair, kinds, line, robot_for, world

pytestmark = pytest.mark.timeout(300)

A_MAX, ALPHA_MAX = 0.5, 2.0
# Two paper robots crossing at the centre, both with acceleration limits.
CROSSING = {"name": "ramp-crossing",
            "workspace": {"xmin": -1.5, "ymin": -1.5, "xmax": 1.5, "ymax": 1.5},
            "robot_defaults": {"a_max": A_MAX, "alpha_max": ALPHA_MAX},
            "robots": [{"id": "a", "start": [-1.0, 0.0, 0.0], "goal": [1.0, 0.0, 0.0]},
                       {"id": "b", "start": [0.0, -1.0, math.pi / 2],
                        "goal": [0.0, 1.0, math.pi / 2]}]}


# --- the scenario's fields --------------------------------------------------------------------
def test_limits_come_from_robot_defaults_or_the_robot_and_are_absent_unless_given():
    doc = json.loads(json.dumps(CROSSING))
    doc["robots"][1]["a_max"] = 1.5
    scenario = scenario_from_dict(doc)
    a, b = scenario.robots
    assert (a.a_max, a.alpha_max, b.a_max, b.alpha_max) == (A_MAX, ALPHA_MAX, 1.5, ALPHA_MAX)
    written = scenario.to_dict()["robots"]
    assert written[1]["a_max"] == 1.5 and written[1]["alpha_max"] == ALPHA_MAX
    plain = load_scenario("scenario1-2")
    assert all(r.a_max is None and r.alpha_max is None for r in plain.robots)
    assert not any("a_max" in r or "alpha_max" in r for r in plain.to_dict()["robots"])
    # the plan's copy of the scenario reads back to the same robots
    assert scenario_from_dict(scenario.to_dict()).robots == scenario.robots


@pytest.mark.parametrize("where, value, field, reason", [
    ("robot", 0.0, "robots[0].a_max", "must be > 0"),
    ("robot", -1.0, "robots[0].a_max", "must be > 0"),
    ("robot", "fast", "robots[0].a_max", ""),
    ("defaults", 0.0, "robot_defaults.a_max", "must be > 0"),
    ("robot", 1e-6, "robots[0].a_max", "the limit is 60 s"),      # 1e5 s to reach v_max
    ("defaults", 1e-300, "robot_defaults.a_max", "the limit is 60 s"),
])
def test_bad_limits_are_refused_naming_the_field(where, value, field, reason):
    doc = json.loads(json.dumps(CROSSING))
    del doc["robot_defaults"]
    (doc["robots"][0] if where == "robot" else doc.setdefault("robot_defaults", {}))[
        "a_max"] = value
    with pytest.raises(ScenarioError) as err:
        scenario_from_dict(doc, file="x.json")
    assert field in str(err.value) and reason in str(err.value)


def test_a_tiny_alpha_max_is_refused():
    doc = json.loads(json.dumps(CROSSING))
    doc["robots"][1]["alpha_max"] = 1e-4
    with pytest.raises(ScenarioError, match=r"robots\[1\]\.alpha_max.*omega_max"):
        scenario_from_dict(doc, file="x.json")


# --- the ramped timing -----------------------------------------------------------------------
@pytest.mark.parametrize("length, speed, a_max", [(2.0, 0.1, 0.5), (0.004, 0.1, 0.5),
                                                  (1.0, 0.3, 0.05), (3.0, 0.5, 2.5)])
def test_the_ramped_schedule_stays_within_its_gap_of_the_constant_one(length, speed, a_max):
    profile = SpeedProfile(length, speed, a_max)
    t = np.linspace(-1.0, profile.travel_time + 1.0, 200_001)
    ramped = profile.arc_at(t)
    constant = np.clip(speed * t, 0.0, length)
    assert np.all(ramped <= constant + 1e-12)                  # never ahead
    assert np.max(constant - ramped) <= schedule_gap(speed, a_max) + 1e-12
    assert np.all(np.diff(ramped) >= 0) and ramped[-1] == length
    assert np.max(np.abs(np.diff(ramped)) / np.diff(t)) <= speed + 1e-9    # v-Lipschitz
    if length >= speed ** 2 / a_max:                           # a trapezoid
        assert profile.travel_time == pytest.approx(length / speed + speed / a_max)
    else:                                                      # a triangle
        assert profile.travel_time == pytest.approx(2 * math.sqrt(length / a_max))
    inside = (t > 0) & (t < profile.travel_time)
    back = np.array([profile.time_at(s) for s in ramped[inside][::997]])
    assert np.allclose(back, t[inside][::997], atol=1e-9)


def test_the_planner_keeps_the_gap_only_for_robots_with_a_limit():
    cfg = PlannerConfig()
    plain = separation_needed(RHO, RHO, 0.1, 0.08, cfg)
    assert separation_needed(RHO, RHO, 0.1, 0.08, cfg, None, None) == plain
    ramped = separation_needed(RHO, RHO, 0.1, 0.08, cfg, 0.5, None)
    assert ramped == pytest.approx(plain + 0.1 ** 2 / (2 * 0.5))
    both = separation_needed(RHO, RHO, np.array([[0.1]]), np.array([0.08, 0.08]), cfg, 0.5,
                             np.array([np.nan, 1.0]))
    assert both[0] == pytest.approx([plain + 0.01, plain + 0.01 + 0.08 ** 2 / 2])


# --- the dense check of the ramped timing ------------------------------------------------------
def ramped(entry: dict, robot: Robot, a_max: float) -> tuple[dict, Robot]:
    """The entry and robot with an acceleration limit, the travel time the ramps give."""
    out = dict(entry, a_max=a_max)
    length = float(np.hypot(*np.subtract(entry["control_points"][-1],
                                         entry["control_points"][0])))
    out["travel_time"] = SpeedProfile(length, entry["speed"], a_max).travel_time
    return out, Robot(robot.id, robot.start, robot.goal, a_max=a_max)


def test_a_travel_time_that_ignores_the_ramps_is_refused():
    e = line("a", (-1.0, 0.0), (1.0, 0.0))
    e_ramped, robot = ramped(e, robot_for(e), A_MAX)
    assert kinds({"robots": [e_ramped]}, world([robot])) == []
    ignoring = dict(e_ramped, travel_time=e["travel_time"])          # length / speed
    report = validate_plan({"robots": [ignoring]}, world([robot]))
    assert [v.kind for v in report.violations] == ["timing"]
    assert "ramps at a_max 0.5" in report.violations[0].message
    # a plan made without ramps for a robot that has them, and the reverse
    assert kinds({"robots": [e]}, world([robot])) == ["timing", "timing"]
    assert kinds({"robots": [e_ramped]}, world([robot_for(e)])) == ["timing", "timing"]


def test_the_pair_check_follows_the_ramped_schedule():
    """a crosses first, b (no limit) after it, just far enough apart at constant speed; with
    a_max, a is up to v^2 / (2 a_max) behind its constant-speed position and b comes too close."""
    need = 2 * RHO
    margin = 0.004                                   # m beyond `need` at constant speed
    plan, scenario = crossing_pair((need + margin) * math.sqrt(2) / V)
    assert validate_plan(plan, scenario).feasible
    ea, robot_a = ramped(plan["robots"][0], scenario.robots[0], A_MAX)   # gap 10 mm > margin
    report = validate_plan({"robots": [ea, plan["robots"][1]]},
                           world([robot_a, scenario.robots[1]]))
    assert [v.kind for v in report.violations] == ["separation"]
    # the gap is what the planner books: b leaving that much later is enough again
    later = (need + margin + schedule_gap(V, A_MAX)) * math.sqrt(2) / V
    plan_b, _ = crossing_pair(later)
    assert validate_plan({"robots": [ea, plan_b["robots"][1]]},
                         world([robot_a, scenario.robots[1]])).feasible


# --- trackers and the simulated robot ----------------------------------------------------------
class Recording(Unicycle):
    """The built-in unicycle, with every command it was sent."""

    def __init__(self, *args, **kw):
        super().__init__(*args, **kw)
        self.sent: list[tuple[float, float]] = []

    def apply(self, v_cmd, w_cmd, dt, disturbance):
        self.sent.append((v_cmd, w_cmd))
        super().apply(v_cmd, w_cmd, dt, disturbance)


def rates(model: Recording, dt: float) -> tuple[float, float]:
    """The largest change per second of the linear and the angular command."""
    sent = np.vstack([[0.0, 0.0], np.array(model.sent)])
    change = np.abs(np.diff(sent, axis=0)).max(axis=0) / dt
    return float(change[0]), float(change[1])


def test_the_simulated_robot_obeys_the_limits_whatever_it_is_sent():
    robot = Unicycle(0.0, 0.0, 0.0, omega_max=0.8, a_max=0.5, alpha_max=2.0)
    robot.apply(0.1, 0.8, 0.01, (0.0, 0.0))
    assert (robot.last_v, robot.last_w) == pytest.approx((0.005, 0.02))
    for _ in range(100):
        robot.apply(0.1, 0.8, 0.01, (0.0, 0.0))
    robot.apply(0.0, 0.0, 0.01, (0.0, 0.0))                 # a stop takes time too
    assert (robot.last_v, robot.last_w) == pytest.approx((0.095, 0.78))


def braking_pair():
    """B crosses A's line just after A; a headwind holds A back, so the clock makes B stop
    and go (and brake at a_max) to keep A's timing."""
    line_a = np.column_stack([np.linspace(-1.0, 1.0, 400), np.zeros(400)])
    line_b = np.column_stack([np.zeros(400), np.linspace(-1.3, 0.7, 400)])
    models = [Recording(-1.0, 0.0, 0.0, omega_max=0.8), Recording(0.0, -1.3, math.pi / 2,
                                                                  omega_max=0.8)]
    kw = dict(radius=0.055, safety_radius=0.1075, a_max=A_MAX, alpha_max=ALPHA_MAX)
    a = PathTracker(line_a, 0.08, disturbance=PathFrameDisturbance(along=-0.02), name="A",
                    model=models[0], **kw)
    b = PathTracker(line_b, 0.08, name="B", model=models[1], **kw)
    execution = simulate([a, b], dt=0.01, t_max=40.0, clock=LockstepClock(["A", "B"], 0.01))
    return execution, models, (a, b)


def test_commands_ramp_within_the_limits_and_braking_stays_within_the_lead():
    execution, models, trackers = braking_pair()
    assert execution.fault is None and all(tr.parked for tr in trackers)
    for model in models:
        dv, dw = rates(model, 0.01)
        assert dv <= A_MAX * (1 + 1e-9) and dw <= ALPHA_MAX * (1 + 1e-9)
        assert model.sent[-1] == (0.0, 0.0)
        # it did stop and go: more than the two ramps of departure and arrival
        v = np.array(model.sent)[:, 0]
        assert v.min() == 0.0
    b_speed = np.array(models[1].sent)[:, 0]
    starts = np.flatnonzero((b_speed[1:] > 0) & (b_speed[:-1] == 0))
    assert len(starts) >= 2, "B was never held by the clock mid-motion"
    # progress never ran farther ahead of the clock than the braking lead the proof books
    ahead = execution.progress[:, 1:] - execution.plan_time[:, :-1]
    lead = STEP_FACTOR * 0.01 + ramp_lead_s(0.08, A_MAX, 0.0)
    assert np.nanmax(np.where(np.isfinite(ahead), ahead, np.nan)) <= lead
    assert execution.min_separation > 0.11


# --- a tracked run --------------------------------------------------------------------------
@pytest.fixture(scope="module")
def run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("ramps")
    scenario_file = tmp / "crossing.json"
    scenario_file.write_text(json.dumps(CROSSING))
    out = tmp / "run"
    done = mapp("run", str(scenario_file), "--seed", "1", "--epochs", "2", "--evaluations",
                "200", "--transport", "inprocess", "--no-figures", "--disturbance-mode", "worst",
                "--out", str(out))
    assert done.returncode == 0, done.stderr[-2000:]
    return done.returncode, out, read_json(out / "plan.json"), read_json(out / "report.json")


def test_a_tracked_run_with_limits_keeps_apart_and_arrives_on_the_ramped_timing(run):
    code, _out, plan, report = run
    assert code == 0
    ex = report["execution"]
    assert ex["disturbance_mode"] == "worst" and ex["disturbance_m_s"] > 0
    assert ex["collisions"] == 0 and ex["fault"] is None and ex["success"]
    assert ex["min_separation_m"] >= 2 * 0.055
    assert ex["clock"]["max_progress_spread_s"] <= ex["clock"]["lag_bound_s"]
    entries = {e["id"]: e for e in plan["robots"]}
    for robot in ex["robots"]:
        e = entries[robot["id"]]
        assert e["a_max"] == A_MAX
        constant = e.get("departure", 0.0) + e["length"] / e["speed"]
        ramped_arrival = e.get("departure", 0.0) + e["travel_time"]
        assert robot["planned_time_s"] == pytest.approx(ramped_arrival, abs=5e-3)
        assert ramped_arrival == pytest.approx(constant + e["speed"] / A_MAX, abs=2e-3)
        # later than the constant-speed schedule; no later than the ramped one (the robot
        # parks within the goal tolerance, sqrt(2 tol / a_max) s before it stops)
        assert constant + 0.05 < robot["arrival_time_s"] <= ramped_arrival + 0.01
        assert robot["arrival_time_s"] >= ramped_arrival - math.sqrt(
            2 * DEFAULT_GOAL_TOL / A_MAX) - 0.05
        assert robot["within_tube"] and robot["body_within_bound"]


def test_the_run_s_plan_passes_mapp_validate_and_its_commands_keep_the_limits(run, tmp_path):
    code, out, plan, _report = run
    assert mapp("validate", str(out / "plan.json")).returncode == 0
    ignoring = json.loads(json.dumps(plan))
    for e in ignoring["robots"]:
        e["travel_time"] = e["length"] / e["speed"]
    (tmp_path / "ignoring.json").write_text(json.dumps(ignoring))
    refused = mapp("validate", str(tmp_path / "ignoring.json"))
    assert refused.returncode == 1 and "ramps at a_max" in refused.stdout + refused.stderr
    # the same plan tracked here with recording robots: no command changes faster than allowed
    scenario = scenario_from_dict(plan["scenario"])
    models = {r.id: Recording(*r.start, omega_max=r.omega_max) for r in scenario.robots}
    options = track_options(plan, scenario, None, mode="worst")
    summary, _execution = track_inprocess(plan, scenario, options, models)
    assert summary["collisions"] == 0 and summary["success"]
    for model in models.values():
        dv, dw = rates(model, options.dt)
        assert dv <= A_MAX * (1 + 1e-9) and dw <= ALPHA_MAX * (1 + 1e-9)
        assert dv == pytest.approx(A_MAX)      # it does ramp at the limit


def test_a_plan_entry_s_a_max_must_be_a_positive_number(tmp_path):
    from common.plans.plan import PlanError, check_plan
    e = line("a", (-1.0, 0.0), (1.0, 0.0))
    plan = {"format": "mapp-plan/1", "robots": [dict(e, a_max=0.5)]}
    assert check_plan(plan) is plan
    for bad in (0.0, -1.0, "0.5", True):
        with pytest.raises(PlanError, match=r"robots\[0\]\.a_max"):
            check_plan({"format": "mapp-plan/1", "robots": [dict(e, a_max=bad)]})


def test_a_disturbance_the_ramps_do_not_cover_is_refused_with_the_safe_value(run):
    _code, _out, plan, _report = run
    scenario = scenario_from_dict(plan["scenario"])
    safe = track_options(plan, scenario, None).disturbance
    unlimited = scenario_from_dict({**plan["scenario"], "robots": [
        {k: v for k, v in r.items() if k not in ("a_max", "alpha_max")}
        for r in plan["scenario"]["robots"]]})
    assert safe < track_options(plan, unlimited, None).disturbance      # the ramps cost margin
    with pytest.raises(ValueError) as err:
        track_options(plan, scenario, 1.5 * safe)
    text = str(err.value)
    assert "+ ramps" in text and f"Du={math.floor(safe * 1e5) / 1e5:.5f}" in text


def test_a_robot_that_waits_for_its_departure_is_not_ahead_of_the_clock(tmp_path):
    """Two robots whose starts face each other's paths: the plan has one wait at its start
    (its progress there is its departure time, seconds ahead of the clock's first steps). Its
    braking lead counts from the departure: the run succeeds without contact."""
    doc = {"name": "ramp-wait",
           "workspace": {"xmin": -1.6, "ymin": -1.0, "xmax": 1.6, "ymax": 1.0},
           "robot_defaults": {"a_max": 0.5, "alpha_max": 2.0},
           "robots": [{"id": "a", "start": [-1.2, -0.4, 0.0], "goal": [1.2, 0.4, 0.0]},
                      {"id": "b", "start": [-1.2, 0.4, 0.0], "goal": [1.2, -0.4, 0.0]}]}
    src = tmp_path / "wait.json"
    src.write_text(json.dumps(doc))
    out = tmp_path / "run"
    done = mapp("run", str(src), "--seed", "1", "--epochs", "2", "--evaluations", "200",
                "--transport", "inprocess", "--no-figures", "--disturbance-mode", "worst",
                "--out", str(out))
    plan, report = read_json(out / "plan.json"), read_json(out / "report.json")
    assert any(e.get("departure", 0.0) > 1.0 for e in plan["robots"])   # the premise
    assert done.returncode == 0, done.stderr[-2000:]
    ex = report["execution"]
    assert ex["fault"] is None and ex["success"] and ex["collisions"] == 0
