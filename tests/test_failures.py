"""A run without a feasible plan says what still fails and where (report.json, stderr,
paths.png)."""
from __future__ import annotations

import dataclasses
import json
import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from common.plans.plan import make_plan  # noqa: E402
from common.planner.scenario_geometry import ScenarioGeometry  # noqa: E402
from common.planner.problem import evaluate_solution
from common.world.scenario import scenario_from_dict  # noqa: E402
from coordinator.outputs import failure_lines, plan_failures  # noqa: E402

from helpers import mapp, read_json  # noqa: E402

PAPER = {"radius": 0.055, "safety_radius": 0.1075, "omega_max": 0.8, "v_pref": 0.1,
         "v_min": 0.05, "v_max": 0.1}
LARGE = {"radius": 0.3, "safety_radius": 0.4, "omega_max": 0.5, "v_pref": 0.3, "v_min": 0.1,
         "v_max": 0.5}


def straight_plan(doc: dict) -> tuple[dict, object]:
    """The plan of straight paths (the planner's reference curves) of a scenario."""
    sc = scenario_from_dict(doc)
    geometry = ScenarioGeometry(sc)
    curves = [e.straight_reference() for e in geometry.encodings]
    lengths = [float(e.length[0]) for e in evaluate_solution(geometry, curves)]
    return make_plan(sc, curves, lengths, seed=1, feasible=False, cost=0.0, violation=1.0), sc


# a and b head-on along y = 0; c drives straight through a box
HEAD_ON_AND_A_BOX = {
    "workspace": {"xmin": -1.6, "ymin": -1.0, "xmax": 1.6, "ymax": 1.0},
    "robot_defaults": PAPER,
    "obstacles": [{"polygon": [[-0.1, 0.6], [0.1, 0.6], [0.1, 0.8], [-0.1, 0.8]]}],
    "robots": [{"id": "a", "start": [-1.2, 0.0, 0.0], "goal": [1.2, 0.0, 0.0]},
               {"id": "b", "start": [1.2, 0.0, math.pi], "goal": [-1.2, 0.0, math.pi]},
               {"id": "c", "start": [-1.2, 0.7, 0.0], "goal": [1.2, 0.7, 0.0]}]}


def test_failures_name_robot_constraint_amount_place_and_time():
    plan, sc = straight_plan(HEAD_ON_AND_A_BOX)
    failures = plan_failures(plan, sc)
    by = {(f["robot"], f["constraint"]): f for f in failures}
    wall = by[("c", "clearance")]             # c drives straight through the box
    assert wall["against"] == "obstacles[0]"
    assert abs(wall["x"]) < 0.12 and abs(wall["y"] - 0.7) < 0.05
    assert wall["amount"] > PAPER["safety_radius"] and wall["unit"] == "m"
    speed_c = next(r["speed"] for r in plan["robots"] if r["id"] == "c")
    assert abs(wall["t_s"] - (1.2 + wall["x"]) / speed_c) < 0.2
    meet = by[("a", "separation")]            # a and b meet head-on in the middle
    assert meet["robots"] == ["a", "b"] and meet["against"] == "b"
    assert abs(meet["x"]) < 0.1 and abs(meet["y"]) < 0.05
    assert 0 < meet["amount"] <= 2 * PAPER["safety_radius"] + 1e-3  # certified: dist - motion
    assert meet["t_s"] > 0
    lines = failure_lines(failures)
    assert any(line.strip().startswith("c: clearance with obstacles[0] fails by") and
               "at (" in line for line in lines)
    assert any("a: separation with b" in line and "t = " in line for line in lines)
    # a plan without a path for a robot says so (the validator's verdict, kind "robots")
    assert plan_failures({**plan, "robots": []}, sc)[0]["constraint"] == "robots"


def test_paths_figure_marks_the_failures(tmp_path):
    import matplotlib.pyplot as plt

    from coordinator.figures import draw_failures, plot_paths
    plan, sc = straight_plan(HEAD_ON_AND_A_BOX)
    failures = plan_failures(plan, sc)
    fig, ax = plt.subplots()
    draw_failures(ax, failures, sc)
    crosses = [ln for ln in ax.lines if ln.get_marker() == "x" and ln.get_color() == "red"]
    circles = [p for p in ax.patches if isinstance(p, plt.Circle)]
    plt.close(fig)
    assert len(crosses) == sum(f["constraint"] != "separation" for f in failures) >= 1
    assert len(circles) == sum(f["constraint"] == "separation" for f in failures) >= 1
    plot_paths(plan, sc, tmp_path / "paths.png", failures=failures)
    assert (tmp_path / "paths.png").stat().st_size > 1000


def test_mapp_run_without_a_feasible_plan_lists_the_failures(tmp_path):
    # two large, slow-turning robots swapping head-on: no plan in one epoch of 50 evaluations
    # from the paper's initialisation (the default seed plan resolves this pair at epoch 0)
    # and without the fallback (the certificate's plan would solve it, one robot at a time)
    doc = {"name": "head-on", "workspace": {"xmin": -2.5, "ymin": -2.5, "xmax": 2.5, "ymax": 2.5},
           "robot_defaults": LARGE, "planner": {"seed_plan": False, "fallback": False},
           "robots": [{"id": "left", "start": [-1.8, 0.0, 0.0], "goal": [1.8, 0.0, 0.0]},
                      {"id": "right", "start": [1.8, 0.0, math.pi],
                       "goal": [-1.8, 0.0, math.pi]}]}
    path = tmp_path / "head-on.json"
    path.write_text(json.dumps(doc))
    out = tmp_path / "out"
    proc = mapp("run", str(path), "--transport", "inprocess", "--no-track", "--epochs", "1",
                "--evaluations", "50", "--out", str(out), timeout=300)
    assert proc.returncode == 3, proc.stderr
    report = read_json(out / "report.json")
    assert report["feasible"] is False and report["failures"]
    for f in report["failures"]:
        assert f["robot"] in ("left", "right") and f["constraint"]
        assert f["x"] is not None and f["y"] is not None and f["t_s"] is not None
    assert "still failing" in proc.stderr
    first = report["failures"][0]
    assert f"  {first['robot']}: {first['constraint']}" in proc.stderr
    assert (out / "paths.png").exists()


HEAD_ON = {"name": "head-on", "workspace": {"xmin": -2.5, "ymin": -2.5, "xmax": 2.5, "ymax": 2.5},
           "robot_defaults": LARGE, "planner": {"seed_plan": False},
           "robots": [{"id": "left", "start": [-1.8, 0.0, 0.0], "goal": [1.8, 0.0, 0.0]},
                      {"id": "right", "start": [1.8, 0.0, math.pi],
                       "goal": [-1.8, 0.0, math.pi]}]}


def test_a_fallback_plan_that_fails_the_dense_check_is_not_reported_feasible(tmp_path,
                                                                             monkeypatch):
    """The fallback's plan is judged like any other. With the fallback made to send every
    robot at once (its departures dropped, before and after compaction), the head-on pair
    collides: the run ends with the co-evolution's plan, exit 3, feasible false, what fails
    listed and why the fallback did not help. Without that change the same run ends with the
    fallback's plan (the positive control)."""
    from coordinator import cli
    from common.planner.fallback import sequential_plan
    path = tmp_path / "head-on.json"
    path.write_text(json.dumps(HEAD_ON))
    args = ["run", str(path), "--transport", "inprocess", "--no-track", "--no-figures",
            "--epochs", "1", "--evaluations", "50", "--extra-epochs", "0"]
    assert cli.main([*args, "--out", str(tmp_path / "good")]) == 0
    good = read_json(tmp_path / "good" / "plan.json")
    assert good["method"] == "sequential" and good["feasible"] is True
    assert any(r.get("departure") for r in good["robots"])     # one waits for the other

    real = sequential_plan.plan_sequentially

    def at_once(*a, **kw):
        plan = real(*a, **kw)
        return plan and dataclasses.replace(plan, robots=[
            {k: v for k, v in e.items() if k != "departure"} for e in plan.robots])

    monkeypatch.setattr(sequential_plan, "plan_sequentially", at_once)
    monkeypatch.setattr(sequential_plan.SequentialPlan, "compacted", lambda self: self.robots)
    out = tmp_path / "bad"
    assert cli.main([*args, "--out", str(out)]) == 3
    plan, report = read_json(out / "plan.json"), read_json(out / "report.json")
    assert plan["feasible"] is False and report["feasible"] is False
    assert "method" not in plan and report["method"] == "coevolution"
    assert report["fallback"].startswith("no sequential plan: the sequential plan fails the "
                                         "dense check: left-right: separation")
    assert report["failures"] and {f["robot"] for f in report["failures"]} <= {"left", "right"}
    assert all(f["constraint"] and f["message"] for f in report["failures"])
    assert report["dense_check"]["passed"] is False


def test_a_feasible_run_reports_no_failures(tmp_path):
    out = tmp_path / "out"
    proc = mapp("run", "scenario1-2", "--transport", "inprocess", "--no-track", "--no-figures",
                "--epochs", "3", "--evaluations", "300", "--out", str(out), timeout=300)
    assert proc.returncode == 0, proc.stderr          # scenario1-2 is solved at this budget
    report = read_json(out / "report.json")
    assert report["feasible"] is True and "failures" not in report
    assert report["dense_check"] == {"passed": True, "violations": []}
    assert "still failing" not in proc.stderr


def test_the_dense_check_decides_feasible_when_only_the_planners_margins_are_missed(tmp_path):
    """A robot driving along a wall 1 mm beyond its safety radius: the planner keeps 5 mm
    (`separation_margin`), so its own check can never pass, but every bound holds and
    `mapp validate` accepts the straight path. The run reports that plan feasible (exit 0), with
    the planner's violation kept in the report, and no failures."""
    rho = PAPER["safety_radius"]
    y = -1.0 + rho + 0.001
    doc = {"name": "along-the-wall",
           "workspace": {"xmin": -1.6, "ymin": -1.0, "xmax": 1.6, "ymax": 1.0},
           "robot_defaults": PAPER, "planner": {"separation_margin": 0.005},
           "robots": [{"id": "a", "start": [-1.2, y, 0.0], "goal": [1.2, y, 0.0]}]}
    path = tmp_path / "wall.json"
    path.write_text(json.dumps(doc))
    out = tmp_path / "out"
    proc = mapp("run", str(path), "--transport", "inprocess", "--no-track", "--no-figures",
                "--epochs", "2", "--evaluations", "300", "--out", str(out), timeout=300)
    assert proc.returncode == 0, proc.stderr
    report = read_json(out / "report.json")
    assert report["feasible"] is True and report["violation"] > 0
    assert report["epochs_to_feasible"] is None and "failures" not in report
    assert report["dense_check"] == {"passed": True, "violations": []}
    assert "own check" in proc.stderr
    assert mapp("validate", str(out / "plan.json")).returncode == 0
