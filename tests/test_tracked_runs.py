"""Tracking real plans: tubes, collisions, margins, schedule keeping, and trackers over zenoh."""
from __future__ import annotations

import numpy as np
import pytest

from common.tracking.clock import LockstepClock, lag_bound
from common.tracking.defaults import DEFAULT_DT, DEFAULT_GOAL_TOL
from common.planner.coevolution import Coevolution, InProcessPool, run_coevolution
from common.world.scenario import load_scenario
from disturbances import PathFrameDisturbance
from common.tracking.tracker import PathTracker
from common.tracking.simulation import simulate
from coordinator.outputs import build_plan
from coordinator.execution_report import TUBE_TOL
from coordinator.pipeline import track_options
from coordinator.tracker_pool import track_inprocess
from helpers import SMALL, mapp, pid_alive, read_json

pytestmark = pytest.mark.timeout(300)


def planned(name: str, epochs: int, seed: int = 1):
    scenario = load_scenario(name).with_planner(seed=seed, epochs=epochs)
    coevo = run_coevolution(Coevolution(scenario), InProcessPool(scenario))
    assert coevo.feasible, f"{name}: no feasible plan to track"
    return scenario, build_plan(coevo)


@pytest.fixture(scope="module")
def plans():
    return {name: planned(name, epochs) for name, epochs in
            (("scenario1-4", 3), ("scenario1-8", 4), ("scenario2", 6))}


@pytest.mark.parametrize("name", ["scenario1-4", "scenario1-8", "scenario2"])
@pytest.mark.parametrize("mode", ["random", "worst"])
def test_largest_safe_disturbance_keeps_robots_in_their_tubes(plans, name, mode):
    scenario, plan = plans[name]
    options = track_options(plan, scenario, None, mode=mode)  # Du = the largest safe value
    summary, execution = track_inprocess(plan, scenario, options)
    assert options.disturbance > 0.01  # slow robots have smaller safe bounds
    for robot in summary["robots"]:
        # The tube bound holds for the reference point; TUBE_TOL (1 mm) is the tolerance.
        assert robot["max_tube_deviation_m"] <= robot["tube_radius_m"] + TUBE_TOL, robot
        assert robot["arrival_time_s"] is not None
    # With the shared clock no pair comes closer than the sum of its body radii, whichever
    # disturbance (docs/tracking.md); the worst case makes everyone wait for the pushed robot.
    assert summary["collisions"] == 0 and summary["fault"] is None and summary["success"]
    radii = {r.id: r.radius for r in scenario.robots}
    assert summary["min_separation_m"] >= 2 * max(radii.values())
    assert summary["clock"]["max_progress_spread_s"] <= summary["clock"]["lag_bound_s"]
    if mode == "worst":
        assert summary["time_cost_s"] > 0.1


def test_disturbance_beyond_the_margin_is_refused_with_the_safe_value(plans):
    scenario, plan = plans["scenario1-4"]
    with pytest.raises(ValueError) as err:
        track_options(plan, scenario, 0.06)
    assert "would be safe" in str(err.value) and "Du=" in str(err.value)


def crossing(schedule_keeping: bool, clock: bool = False):
    """A crosses the centre 3 s before B; a headwind on A makes it late unless it keeps time."""
    line_a = np.column_stack([np.linspace(-1.0, 1.0, 400), np.zeros(400)])
    line_b = np.column_stack([np.zeros(400), np.linspace(-1.3, 0.7, 400)])
    kw = dict(radius=0.055, safety_radius=0.1075, schedule_keeping=schedule_keeping,
              v_min=0.04, v_max=0.1)
    a = PathTracker(line_a, 0.08, disturbance=PathFrameDisturbance(along=-0.02), name="A", **kw)
    b = PathTracker(line_b, 0.08, name="B", **kw)
    return simulate([a, b], dt=0.01, t_max=35.0,
                    clock=LockstepClock(["A", "B"], 0.01) if clock else None)


def test_the_shared_clock_keeps_the_separation_that_plain_tracking_loses():
    plain = crossing(False)
    clocked = crossing(False, clock=True)
    assert plain.min_separation < 0.11            # bodies overlap without the clock
    assert clocked.min_separation > 0.9 * np.sqrt(2) * 0.15
    assert clocked.held[1].any() and not clocked.held[0][clocked.times < 30].all()
    assert clocked.progress_spread() <= lag_bound(0.01)
    assert clocked.arrival_error[1] > 1.0         # B waited for the pushed-back A


def test_schedule_keeping_keeps_the_separation_that_plain_tracking_loses():
    planned_separation = np.sqrt(2) * 0.15  # closest approach on schedule
    plain = crossing(False)
    kept = crossing(True)
    assert plain.min_separation < 0.11            # bodies overlap: the plan's timing is lost
    assert kept.min_separation > 0.9 * planned_separation  # P control: small steady lag
    assert abs(kept.arrival_error[0]) < 0.5 < abs(plain.arrival_error[0])


def test_tracked_run_over_zenoh(tmp_path):
    out = tmp_path / "o"
    proc = mapp("run", "scenario1-2", "--out", str(out), "--gif", *SMALL)
    assert proc.returncode == 0, proc.stderr
    assert "tracked with Du" in proc.stderr
    report = read_json(out / "report.json")
    ex = report["execution"]
    assert ex["collisions"] == 0 and ex["min_separation_m"] > 0.11
    assert len(ex["trackers"]) == 2 and len({t["pid"] for t in ex["trackers"]}) == 2
    assert ex["poses_streamed"] > 100
    plan = read_json(out / "plan.json")
    speeds = {r["id"]: r["speed"] for r in plan["robots"]}
    for robot in ex["robots"]:
        assert robot["within_tube"]
        # the shared clock lets no robot run ahead of plan time by more than 4 steps, and it
        # parks within the goal tolerance: no arrival earlier than that (later: disturbances)
        early = DEFAULT_GOAL_TOL / speeds[robot["id"]] + 4 * DEFAULT_DT
        assert robot["arrival_time_s"] >= robot["planned_time_s"] - early
    assert (out / "execution.png").stat().st_size > 0 and (out / "execution.gif").exists()
    assert not [t["pid"] for t in ex["trackers"] if pid_alive(t["pid"])]
    # where the time went: every stage, adding up to no more than the run
    spent = report["time"]
    assert all(spent[k] > 0 for k in ("planning_s", "start_s", "epochs_s", "check_s",
                                      "tracking_s"))
    assert spent["start_s"] + spent["epochs_s"] + spent["check_s"] == pytest.approx(
        spent["planning_s"])
    assert spent["planning_s"] + spent["tracking_s"] <= report["wall_s"]
    assert spent["extra_epochs_s"] == 0.0   # the plan passed after the budgeted epochs
    time_line = next(line for line in proc.stderr.splitlines() if line.startswith("time: "))
    assert f"tracking {spent['tracking_s']:.2f} s" in time_line
    # Lockstep trackers are deterministic: the in-process execution is the same.
    scenario = load_scenario("scenario1-2").with_planner(epochs=3, evaluations=300)
    options = track_options(read_json(out / "plan.json"), scenario, None)
    summary, _ = track_inprocess(read_json(out / "plan.json"), scenario, options)
    assert summary["min_separation_m"] == ex["min_separation_m"]
    for key in ("max_tube_deviation_m", "arrival_time_s"):
        assert [r[key] for r in summary["robots"]] == [r[key] for r in ex["robots"]], key


def test_unsafe_disturbance_exits_2_and_keeps_the_plan(tmp_path):
    out = tmp_path / "o"
    proc = mapp("run", "scenario1-2", "--out", str(out), "--disturbance", "0.08",
                "--no-figures", *SMALL)
    assert proc.returncode == 2
    assert "would be safe" in proc.stderr
    assert read_json(out / "report.json")["execution"]["refused"]
    assert read_json(out / "plan.json")["feasible"]


class RecordingModel:
    """A stand-in for a real robot's driver: receives the commands, reports its pose."""

    def __init__(self, robot):
        from common.tracking.robot import Unicycle
        self.inner = Unicycle(*robot.start, omega_max=robot.omega_max)
        self.commands = []

    @property
    def pose(self):
        return self.inner.pose

    def apply(self, v_cmd, w_cmd, dt, disturbance):
        self.commands.append((v_cmd, w_cmd))
        self.inner.apply(v_cmd, w_cmd, dt, disturbance)


def test_robot_model_can_be_replaced_without_touching_the_controller(plans):
    from common.tracking.from_plan import make_tracker
    scenario, plan = plans["scenario1-4"]
    options = track_options(plan, scenario, None)
    robot = scenario.robots[0]
    model = RecordingModel(robot)
    tracker = make_tracker(robot, 0, plan["robots"][0], options, model=model)
    execution = simulate([tracker], dt=options.dt, t_max=options.t_max)
    assert len(model.commands) == len(execution.times) - 1
    assert max(abs(w) for _, w in model.commands) <= robot.omega_max + 1e-12
    assert execution.max_deviation_ref()[0] <= tracker.tube_radius + TUBE_TOL


def test_scaled_real_time_shares_the_clock_over_zenoh(tmp_path):
    out = tmp_path / "o"
    proc = mapp("run", "scenario1-2", "--out", str(out), "--time-scale", "8", "--no-figures",
                *SMALL)
    assert proc.returncode == 0, proc.stderr
    ex = read_json(out / "report.json")["execution"]
    assert ex["time_scale"] == 8 and ex["success"] and ex["collisions"] == 0
    # each tracker's clock follows the latest progress it heard: the spread between the robots
    # stays within the lag bound, whatever the messages' delays
    assert ex["clock"]["max_progress_spread_s"] <= ex["clock"]["lag_bound_s"]
    assert ex["clock"]["final_plan_time_s"] <= ex["clock"]["final_time_s"]
    assert ex["time_cost_s"] is not None
