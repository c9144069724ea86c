"""Tracking real plans: tubes, collisions, margins, schedule keeping, and trackers over zenoh."""
from __future__ import annotations

import numpy as np
import pytest

from common.coevolution import Coevolution, InProcessPool, run_coevolution
from common.scenario import load_scenario
from common.tracking import PathFrameDisturbance, PathTracker, simulate
from coordinator.outputs import build_plan
from coordinator.tracking import TUBE_TOL, track_inprocess, track_options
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
    if mode == "random":
        assert summary["collisions"] == 0
        assert summary["min_separation_m"] > max(2 * r.radius for r in scenario.robots)
    else:
        # A push that never relents keeps every robot at its tube's edge, where the field
        # moves it along the path at only v * sqrt(1 - (Du/v)^2): robots fall behind the
        # schedule the temporal separation assumes. The tube holds; the timing does not, and
        # the report measures it (known limitation, see docs/tracking.md).
        drift = [r["timing_drift_m"] for r in summary["robots"]]
        assert max(drift) > 0.02
        assert summary["min_separation_m"] > 0.08


def test_disturbance_beyond_the_margin_is_refused_with_the_safe_value(plans):
    scenario, plan = plans["scenario1-4"]
    with pytest.raises(ValueError) as err:
        track_options(plan, scenario, 0.06)
    assert "would be safe" in str(err.value) and "Du=" in str(err.value)


def crossing(schedule_keeping: bool):
    """A crosses the centre 3 s before B; a headwind on A makes it late unless it keeps time."""
    line_a = np.column_stack([np.linspace(-1.0, 1.0, 400), np.zeros(400)])
    line_b = np.column_stack([np.zeros(400), np.linspace(-1.3, 0.7, 400)])
    kw = dict(radius=0.055, safety_radius=0.1075, schedule_keeping=schedule_keeping,
              v_min=0.04, v_max=0.1)
    a = PathTracker(line_a, 0.08, disturbance=PathFrameDisturbance(along=-0.02), name="A", **kw)
    b = PathTracker(line_b, 0.08, name="B", **kw)
    return simulate([a, b], dt=0.01, t_max=35.0)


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
    for robot in ex["robots"]:
        assert robot["within_tube"]
        assert abs(robot["arrival_time_s"] - robot["planned_time_s"]) < 3.0
    assert (out / "execution.png").stat().st_size > 0 and (out / "execution.gif").exists()
    assert not [t["pid"] for t in ex["trackers"] if pid_alive(t["pid"])]
    # Lockstep trackers are deterministic: the in-process execution is the same.
    scenario = load_scenario("scenario1-2").with_planner(epochs=3, evaluations=300)
    options = track_options(read_json(out / "plan.json"), scenario, None)
    summary, _ = track_inprocess(read_json(out / "plan.json"), scenario, options)
    assert summary["min_separation_m"] == ex["min_separation_m"]
    assert [r["max_tube_deviation_m"] for r in summary["robots"]] == \
        [r["max_tube_deviation_m"] for r in ex["robots"]]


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
        from common.tracking import Unicycle
        self.inner = Unicycle(*robot.start, omega_max=robot.omega_max)
        self.commands = []

    @property
    def pose(self):
        return self.inner.pose

    def apply(self, v_cmd, w_cmd, dt, disturbance):
        self.commands.append((v_cmd, w_cmd))
        self.inner.apply(v_cmd, w_cmd, dt, disturbance)


def test_robot_model_can_be_replaced_without_touching_the_controller(plans):
    from common.execution import make_tracker
    scenario, plan = plans["scenario1-4"]
    options = track_options(plan, scenario, None)
    robot = scenario.robots[0]
    model = RecordingModel(robot)
    tracker = make_tracker(robot, 0, plan["robots"][0], options, model=model)
    execution = simulate([tracker], dt=options.dt, t_max=options.t_max)
    assert len(model.commands) == len(execution.times) - 1
    assert max(abs(w) for _, w in model.commands) <= robot.omega_max + 1e-12
    assert execution.max_deviation_ref()[0] <= tracker.tube_radius + TUBE_TOL


def test_scaled_real_time_gives_the_lockstep_execution(tmp_path):
    out = tmp_path / "o"
    proc = mapp("run", "scenario1-2", "--out", str(out), "--time-scale", "40", "--no-figures",
                *SMALL)
    assert proc.returncode == 0, proc.stderr
    ex = read_json(out / "report.json")["execution"]
    assert ex["time_scale"] == 40
    scenario = load_scenario("scenario1-2").with_planner(epochs=3, evaluations=300)
    plan = read_json(out / "plan.json")
    summary, _ = track_inprocess(plan, scenario, track_options(plan, scenario, None))
    assert summary["min_separation_m"] == ex["min_separation_m"]


def test_a_tracker_killed_during_the_execution_ends_it_at_once(tmp_path):
    """Its robot's motion cannot be finished by another tracker: the run stops with a clear
    error when the tracker's liveliness token goes, instead of waiting out the execution's
    time budget (60 s + the motion's length)."""
    import os
    import signal
    import time

    from helpers import processes_with, start_mapp, wait_for
    proc = start_mapp("run", "scenario1-2", "--no-figures", "--out", str(tmp_path / "o"),
                      "--time-scale", "1", *SMALL)
    run_tag = f"-{proc.pid}-"
    trackers = wait_for(lambda: sorted(set(processes_with(run_tag))
                                       & set(processes_with("tracker_service"))), 60)
    assert trackers
    lines = []
    while not any(line.startswith("tracking 2 robots") for line in lines):
        line = proc.stdout.readline()
        assert line, "the run ended before tracking: " + "".join(lines)
        lines.append(line)
    time.sleep(1.0)                              # the motion is under way (real-time clock)
    killed_at = time.monotonic()
    os.kill(trackers[0], signal.SIGKILL)
    output, _ = proc.communicate(timeout=120)
    assert proc.returncode == 1, output
    assert "lost" in output
    assert time.monotonic() - killed_at < 30     # the budget alone is over 60 s
    assert not [p for p in processes_with(run_tag) if pid_alive(p)]
