"""What a user can hand the commands that is not a clean scenario or plan: odd scenario names,
an output folder that cannot be written, hand-edited plans and checkpoints; and runs whose
workers wait long or are not needed."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import time

import pytest

from common.planner import checkpoint
from common.planner.coevolution import Coevolution
from common.world.scenario import builtin_path, load_scenario
from common.plans.validate import validate_plan
from helpers import SMALL, mapp, read_json, reference_plan

pytestmark = pytest.mark.timeout(240)


def scenario_file(tmp_path, name, edit):
    """A copy of scenario1-2 with `edit(text) -> text` applied."""
    path = tmp_path / f"{name}.toml"
    path.write_text(edit(builtin_path("scenario1-2").read_text()))
    return path


def test_a_scenario_name_that_is_not_a_key_segment_still_runs_over_zenoh(tmp_path):
    path = scenario_file(tmp_path, "lab hall (1)", lambda t: t.replace(
        'name = "scenario1-2"', 'name = "lab hall (1)"'))
    out = tmp_path / "out"
    proc = mapp("run", str(path), "--no-track", "--no-figures", "--out", str(out), *SMALL)
    assert proc.returncode == 0, proc.stderr
    assert read_json(out / "report.json")["scenario"] == "lab hall (1)"


def test_an_output_folder_that_cannot_be_made_is_refused_before_planning(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    proc = mapp("run", "scenario1-2", "--no-track", "--out", str(blocker / "out"), *SMALL)
    assert proc.returncode == 2
    assert "cannot create the output folder" in proc.stderr and "Traceback" not in proc.stderr
    assert "epoch" not in proc.stderr                       # refused before anything started


def test_a_plan_with_a_non_numeric_travel_time_is_refused(tmp_path):
    plan = reference_plan("scenario1-2", 1, "ring")
    plan["robots"][0]["travel_time"] = "n/a"
    path = tmp_path / "plan.json"
    path.write_text(json.dumps(plan))
    proc = mapp("validate", str(path))
    assert proc.returncode == 2
    assert "travel_time" in proc.stderr + proc.stdout and "Traceback" not in proc.stderr


def test_a_departure_is_judged_and_a_malformed_one_refused(tmp_path):
    """A departure of 0 is the same as none; a positive one is judged (the dense check models
    the wait: tests/test_departures.py): one that brings the robot to the paths' crossing
    with the other is rejected, one after the other has arrived is not; a negative or
    non-numeric one is refused (exit 2)."""
    from shapely.geometry import LineString, Point

    from common.plans.validate import dense_curve
    plan = reference_plan("scenario1-2", 1, "ring")
    scenario = load_scenario("scenario1-2")
    path = tmp_path / "plan.json"

    def verdict(departures: dict) -> int:
        for r in plan["robots"]:
            r.pop("departure", None)
            if r["id"] in departures:
                r["departure"] = departures[r["id"]]
        path.write_text(json.dumps(plan))
        return mapp("validate", str(path)).returncode

    assert verdict({}) == 0                                   # the premise: a feasible plan
    assert verdict({"r1": 0.0}) == 0
    # where the paths cross, and when each robot is there
    curves = [dense_curve(r, e) for r, e in zip(scenario.robots, plan["robots"])]
    lines = [LineString(c.points) for c in curves]
    cross = lines[0].intersection(lines[1])
    assert cross.geom_type == "Point"
    at = [line.project(cross) / c.speed for line, c in zip(lines, curves)]
    late, early = (0, 1) if at[0] < at[1] else (1, 0)        # `late` waits for `early`
    ids = [r.id for r in scenario.robots]
    assert verdict({ids[late]: at[early] - at[late]}) == 1    # both at the crossing at once
    # `late` leaves once `early` has arrived: neither's path passes the other's pose
    for c, other in ((curves[early], curves[late]), (curves[late], curves[early])):
        for pose in (other.robot.start, other.robot.goal):
            assert LineString(c.points).distance(Point(pose[:2])) > 0.3
    assert verdict({ids[late]: curves[early].arrival + 1.0}) == 0
    for bad in (-1.0, "soon"):
        plan["robots"][0]["departure"] = bad
        path.write_text(json.dumps(plan))
        proc = mapp("validate", str(path))
        assert proc.returncode == 2
        assert "robots[0].departure" in proc.stderr + proc.stdout and "Traceback" not in proc.stderr


def test_a_robot_outside_its_speed_bounds_is_reported_not_time_checked():
    """A tiny speed is a violation; it must not also stretch the dense time grid of the pair
    check (spacing set by the fastest robot, length by the slowest) to billions of instants."""
    plan = reference_plan("scenario1-2", 1, "ring")
    plan["robots"][0]["speed"] = 0.01          # v_min is 0.05
    report = validate_plan(plan, load_scenario("scenario1-2"))
    assert [v.kind for v in report.violations if v.kind == "speed"] == ["speed"]
    assert report.min_separation == float("inf")   # the only pair left unchecked


@pytest.mark.parametrize("content", ["[]", '{"format": "mapp-checkpoint/1"}', "{", "null"])
def test_malformed_checkpoints_are_refused(tmp_path, content):
    path = tmp_path / "checkpoint.json"
    path.write_text(content)
    with pytest.raises(checkpoint.CheckpointError):
        checkpoint.load(path, load_scenario("scenario1-2"))


def test_a_checkpoint_with_broken_fields_is_refused_by_resume(tmp_path):
    scenario = load_scenario("scenario1-2")
    data = checkpoint.to_dict(Coevolution(scenario))
    data["shared"] = data["shared"][:1]        # one robot's curve missing
    path = tmp_path / "checkpoint.json"
    path.write_text(json.dumps(data))
    with pytest.raises(checkpoint.CheckpointError):
        checkpoint.load(path, scenario)
    proc = subprocess.run([sys.executable, "-m", "coordinator.cluster", "scenario1-2", "--resume",
                           "--checkpoint", str(path), "--run-id", "t", "--out",
                           str(tmp_path / "o")], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "malformed checkpoint" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_trackers_not_needed_are_ended_at_once(tmp_path, monkeypatch):
    """A tracked run without a feasible plan tracks nothing: its trackers are ended, not left
    to wait out the 5 s grace for a stop that never comes. (Judged by the grace each group of
    workers is given, since a wall-time bound fails on a loaded machine.)"""
    from coordinator import cli, local
    graces: list[tuple[str, float]] = []
    real_stop = local.AgentSupervisor.stop

    def stop(self, grace: float = 5.0) -> None:
        graces.append((self.module, grace))
        real_stop(self, grace)

    monkeypatch.setattr(local.AgentSupervisor, "stop", stop)
    out = tmp_path / "o"
    code = cli.main(["run", "scenario2", "--no-figures", "--out", str(out), "--epochs", "1",
                     "--evaluations", "20"])
    assert code == 3
    assert "execution" not in read_json(out / "report.json")
    trackers = [g for module, g in graces if module.endswith("tracker_service")]
    assert trackers and all(g == 0.0 for g in trackers), graces


def test_trackers_wait_for_a_planning_coordinator_past_their_idle_timeout(tmp_path):
    """Trackers hear nothing while the plan is made; with the coordinator up they must not give
    up after their idle timeout (they used to, and were restarted until the run failed)."""
    out = tmp_path / "o"
    env = {**os.environ, "MAPP_AGENT_IDLE_TIMEOUT": "1"}
    proc = mapp("run", "scenario1-2", "--no-figures", "--out", str(out), "--epochs", "20",
                "--evaluations", "600", env=env)
    assert proc.returncode == 0, proc.stderr
    report = read_json(out / "report.json")
    assert report["wall_s"] > 2.0                             # planning outlasted the timeout
    assert "execution" in report and report["execution"]["collisions"] == 0
    assert "restarting" not in proc.stderr


def test_outputs_get_the_permissions_of_a_plain_file(tmp_path):
    """Written atomically through a temporary file, but readable as any file the user writes
    (mkstemp alone makes them 0600: a host user could not read a container's plan)."""
    from common.plans.plan import write_json
    old = os.umask(0o022)
    try:
        write_json(tmp_path / "plan.json", {"a": 1})
        os.umask(0o077)
        write_json(tmp_path / "private.json", {"a": 1})
    finally:
        os.umask(old)
    assert (tmp_path / "plan.json").stat().st_mode & 0o777 == 0o644
    assert (tmp_path / "private.json").stat().st_mode & 0o777 == 0o600


def test_a_single_robot_run_is_tracked_and_reported(tmp_path):
    path = scenario_file(tmp_path, "one", lambda t: t[:t.index("[[robots]]",
                                                                t.index("[[robots]]") + 1)])
    proc = mapp("run", str(path), "--transport", "inprocess", "--no-figures", "--out",
                str(tmp_path / "o"), *SMALL)
    assert proc.returncode == 0, proc.stderr
    assert "min separation n/a" in proc.stderr
    assert read_json(tmp_path / "o" / "report.json")["execution"]["collisions"] == 0


def test_degree_1_is_refused():
    from common.world.scenario import ScenarioError, scenario_from_dict
    data = load_scenario("scenario1-2").to_dict()
    data["planner"]["degree"] = 1
    with pytest.raises(ScenarioError, match="degree"):
        scenario_from_dict(data, file="x.json")


@pytest.mark.parametrize("name, folder", [("../up", "_up"), ("/tmp/abs", "_tmp_abs"),
                                          ("lab hall", "lab_hall"), ("..", "scenario")])
def test_the_default_output_folder_stays_inside_out(name, folder):
    from pathlib import Path

    from coordinator.outputs import default_output_folder
    assert default_output_folder(name) == Path("out") / folder


@pytest.mark.parametrize("change", [
    lambda r: r.update(id=[1]),
    lambda r: r.update(degree=3.7),
    lambda r: r.update(degree=True),
    lambda r: r.update(degree=len(r["weights"])),
    lambda r: r.update(weights=[float("inf")] * len(r["weights"])),
])
def test_hand_edited_plans_are_refused_not_crashed_on(tmp_path, change):
    plan = reference_plan("scenario1-2", 1, "ring")
    change(plan["robots"][0])
    path = tmp_path / "plan.json"
    path.write_text(json.dumps(plan))
    proc = mapp("validate", str(path))
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert "robots[0]" in proc.stderr and "Traceback" not in proc.stderr


def test_duplicate_robot_ids_in_a_plan_are_refused(tmp_path):
    plan = reference_plan("scenario1-2", 1, "ring")
    plan["robots"][1]["id"] = plan["robots"][0]["id"]
    path = tmp_path / "plan.json"
    path.write_text(json.dumps(plan))
    proc = mapp("validate", str(path))
    assert proc.returncode == 2 and "duplicate id" in proc.stderr


def test_a_curve_that_never_moves_is_a_violation():
    plan = reference_plan("scenario1-2", 1, "ring")
    robot = plan["robots"][0]
    robot["control_points"] = [[-1.3, -0.7]] * len(robot["control_points"])
    report = validate_plan(plan, load_scenario("scenario1-2"))
    assert "curve" in [v.kind for v in report.violations]


def test_scaled_knots_give_the_same_verdict():
    """The same curve on knots scaled by 1e-300: derivatives would overflow to NaN, and NaN
    compared as 'within bounds'."""
    plan = reference_plan("scenario1-2", 1, "ring")
    before = validate_plan(plan, load_scenario("scenario1-2"))
    for robot in plan["robots"]:
        robot["knots"] = [k * 1e-300 for k in robot["knots"]]
    after = validate_plan(plan, load_scenario("scenario1-2"))
    assert after.feasible == before.feasible
    assert after.max_curvature_ratio == pytest.approx(before.max_curvature_ratio, abs=1e-6)


def test_a_path_that_doubles_back_is_not_reported_feasible(tmp_path):
    """A goal on the start, with the paper's orientation points (turning ends would make it a
    loop): the path must turn back where its parametric speed vanishes; the run is not
    reported feasible and names the reversal (the dense check's, or its own)."""
    path = scenario_file(tmp_path, "same", lambda t: t.replace(
        "goal = [1.3, 0.7, 0.4939413689195812]", "goal = [-1.3, -0.7, 0.4939413689195812]")
        + "\n[planner]\nturning_ends = false\nfallback = false\n")
    out = tmp_path / "o"
    # (no extra epochs: what is judged is the verdict on a doubling-back plan, not the search
    # for a better one)
    proc = mapp("run", str(path), "--transport", "inprocess", "--no-track", "--no-figures",
                "--out", str(out), "--epochs", "1", "--evaluations", "100", "--extra-epochs", "0")
    assert proc.returncode == 3, proc.stderr
    assert "doubles back" in proc.stderr or "reversal" in proc.stderr
    plan = read_json(out / "plan.json")
    assert plan["feasible"] is False
    assert read_json(out / "report.json")["feasible"] is False
    check = mapp("validate", str(out / "plan.json"))
    assert check.returncode == 1 and "[reversal]" in check.stdout
    # with turning ends (the default) the same trip is a loop: whatever else fails, no cusp
    looped = scenario_file(tmp_path, "loop", lambda t: t.replace(
        "goal = [1.3, 0.7, 0.4939413689195812]", "goal = [-1.3, -0.7, 0.4939413689195812]"))
    proc = mapp("run", str(looped), "--transport", "inprocess", "--no-track", "--no-figures",
                "--out", str(tmp_path / "l"), "--epochs", "1", "--evaluations", "100",
                "--extra-epochs", "0")
    assert proc.returncode in (0, 3), proc.stderr            # planned (feasible or not)
    check = mapp("validate", str(tmp_path / "l" / "plan.json"))
    assert check.returncode == (0 if proc.returncode == 0 else 1), check.stdout + check.stderr
    assert "[reversal]" not in check.stdout, check.stdout


def test_a_byte_order_mark_is_accepted(tmp_path):
    path = tmp_path / "bom.toml"
    path.write_bytes(b"\xef\xbb\xbf" + builtin_path("scenario1-2").read_bytes())
    assert load_scenario(str(path)).robot_ids == ("r1", "r2")
