"""The benchmark code is correct on tiny cases (benchmarks are not timed tests: no timing here)."""
from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks import report  # noqa: E402
from benchmarks.__main__ import main as bench_main  # noqa: E402
from benchmarks.reference import ReferenceProblem  # noqa: E402
from benchmarks.scenarios import arena, generated_scenario, generated_scenario_dict  # noqa: E402
from common.planner.agent import AgentCore  # noqa: E402
from common.planner.problem import RobotProblem  # noqa: E402
from common.planner.scenario_geometry import ScenarioGeometry
from common.world.scenario import load_scenario, scenario_from_dict  # noqa: E402

# Documented in benchmarks/reference.py: both integrate the same samples, only the basis
# evaluation (geomdl vs scipy matrices) differs at rounding level.
COST_RTOL = 1e-9
VIOLATION_RTOL, VIOLATION_ATOL = 1e-6, 1e-9


def _problems(name: str, robot: int, with_others: bool = True, seed: int = 7, count: int = 4):
    sc = load_scenario(name)
    geometry = ScenarioGeometry(sc)
    refs = {j: e.straight_reference() for j, e in enumerate(geometry.encodings)}
    others = {j: c for j, c in refs.items() if j != robot} if with_others else {}
    pop = AgentCore(sc, robot, geometry).explicit_memory(
        refs[robot], np.random.default_rng(seed), sc.planner.population, 1)
    # the accepted best itself, and a few of the perturbed rows
    rows = pop[[0, *range(1, len(pop), max(1, len(pop) // count))][:count]]
    return (RobotProblem(geometry, robot, refs[robot], others),
            ReferenceProblem(geometry, robot, refs[robot], others), rows)


@pytest.mark.parametrize("name, robot, with_others", [
    ("scenario1-8", 0, True),     # temporal separation against 7 others
    ("scenario3", 1, True),       # obstacles (shapely) and others
    ("scenario2", 0, False),      # alone: clearance and curvature only
])
def test_reference_evaluator_agrees_with_batched(name, robot, with_others):
    batched, reference, rows = _problems(name, robot, with_others)
    for x in rows:
        ev = batched.evaluate(x[None])
        cost, violation, h0, h1, h2 = reference.evaluate_one(x)
        assert math.isclose(cost, ev.cost[0], rel_tol=COST_RTOL)
        for ref_value, value in ((violation, ev.violation[0]), (h0, ev.clearance[0]),
                                 (h1, ev.curvature[0]), (h2, ev.temporal[0])):
            assert math.isclose(ref_value, value, rel_tol=VIOLATION_RTOL,
                                abs_tol=VIOLATION_ATOL), (ref_value, value)
        assert (violation == 0.0) == (ev.violation[0] == 0.0)
    c, v = reference.evaluate(rows)
    assert c.shape == v.shape == (len(rows),)


def test_reference_evaluator_feasible_straight_line_is_exactly_zero():
    batched, reference, rows = _problems("scenario1-2", 0, with_others=False)
    cost, violation, *_ = reference.evaluate_one(rows[0])   # the straight reference itself
    assert batched.evaluate(rows[:1]).violation[0] == 0.0
    assert violation == 0.0
    assert math.isclose(cost, batched.evaluate(rows[:1]).cost[0], rel_tol=COST_RTOL)


@pytest.mark.parametrize("n", [2, 5, 16, 32])
def test_generated_scenarios_are_valid_and_reproducible(n):
    doc = generated_scenario_dict(n)
    assert doc == generated_scenario_dict(n)
    assert doc != generated_scenario_dict(n, seed=99)
    sc = scenario_from_dict(json.loads(json.dumps(doc)), file="<test>")
    assert sc == generated_scenario(n)
    assert len(sc.robots) == n and not sc.obstacles
    w, h = arena(n)
    assert math.isclose(sc.workspace.width * sc.workspace.height, 0.8 * n)
    assert math.isclose(sc.workspace.width, w) and math.isclose(sc.workspace.height, h)
    for pose in ("start", "goal"):
        pts = np.array([getattr(r, pose)[:2] for r in sc.robots])
        d = np.hypot(*(pts[:, None] - pts[None]).transpose(2, 0, 1))
        assert d[np.triu_indices(n, 1)].min() >= 0.35 - 1e-3
    travel = [math.hypot(r.goal[0] - r.start[0], r.goal[1] - r.start[1]) for r in sc.robots]
    assert min(travel) >= 0.5 * w - 1e-3


def _fake_results() -> dict:
    def st(v):
        return {"median": v, "min": 0.9 * v, "max": 1.1 * v, "n": 3, "values": [v] * 3}

    tp = {"robots": 8, "obstacles": 0, "population": 117, "reference_candidates": 20,
          "batched": st(3000.0), "batched_p1": st(900.0), "reference": st(90.0),
          "in_solver": st(5000.0), "ratio": st(33.3),
          "agreement": {"cost_max_rel": 1e-16, "violation_max_abs": 1e-14,
                        "violation_max_rel": 1e-15, "feasible_both": 0, "feasible_mismatch": 0}}
    cfg = {"wall_s": st(40.0), "cpu_s": st(35.0), "planning_s": st(35.0),
           "startup_teardown_s": st(5.0), "wall_per_epoch_s": st(1.7), "cost": st(227.1),
           "feasible": [True] * 3, "coordinator_mb": st(120.0), "agent_max_mb": st(110.0)}
    rows = [{"n": n, "arena_m": list(arena(n)), "epochs": 20, "wall_s": st(10.0 * n),
             "planning_s": st(9.0 * n), "wall_per_epoch_s": st(0.1 * n * n),
             "evals_per_s": st(5000.0 / n), "cpu_per_epoch_s": st(0.2 * n * n),
             "agent_cpu_per_epoch_s": st(0.1 * n * n), "messages_per_epoch": st(5.0 * n),
             "bytes_per_epoch": st(3000.0 * n), "coordinator_mb": st(120.0),
             "agent_max_mb": st(110.0), "feasible": [True], "traffic_source": "test"}
            for n in (2, 4, 8, 16, 32, 64)]
    return {
        "machine": {"cpu": "test", "cores": 2},
        "throughput": {"method": "m", "scenarios": {"scenario1-8": tp}},
        "e2e": {"command": "c", "configs": {
            "scenario1-8/ring/zenoh": {"scenario": "scenario1-8", "schedule": "ring",
                                       "transport": "zenoh", **cfg},
            "scenario1-8/parallel/zenoh": {"scenario": "scenario1-8", "schedule": "parallel",
                                           "transport": "zenoh", **cfg, "wall_s": st(20.0)}}},
        "quality": {"scenario": "scenario1-8", "seeds": [1, 2], "command": "c", "rows": [
            {"seed": s, "speedup": 2.0,
             "ring": {"feasible": True, "cost": 227.0, "wall_s": 40.0},
             "parallel": {"feasible": True, "cost": 226.0, "wall_s": 20.0}} for s in (1, 2)],
            "summary": {"ring": {"feasible": 2, "mean_cost": 227.0, "wall_s": st(40.0)},
                        "parallel": {"feasible": 2, "mean_cost": 226.0, "wall_s": st(20.0)},
                        "speedup": st(2.0), "no_worse": True}},
        "profile": {"profiler": "p", "runs": {"inprocess": {
            "command": "mapp run scenario1-8", "exit": 0, "duration_s": 30.0, "cpu_s": 29.0,
            "top_inclusive": [{"function": "RobotProblem._temporal (common/planner/problem.py:1)",
                               "s": 16.2, "pct": 54.0}],
            "top_self": [{"function": "interp_rows (common/planner/problem.py:2)", "s": 8.0,
                          "pct": 26.7}]}}},
        "paper": {"command": "c", "budget": "paper", "rows": [
            {"scenario": "scenario1-8", "seed": s, "feasible": True, "valid": s == 1,
             "epochs_to_feasible": 2, "sum_length_cm": 2060.0 + s, "cost": 210.0,
             "cpu_s": 9.0} for s in (1, 2)],
            "summary": {"scenario1-8": {"runs": 2, "feasible": 2, "valid": 1,
                                        "mean_length_cm": 2061.5, "paper_length_cm": 2064.25,
                                        "epochs_to_feasible": [2, 2]}}},
        "scaling": {"command": "c", "repeats": 1, "slopes_fit_from_n": 4, "rows": rows,
                    "slopes": {"wall_per_epoch_s": 2.0, "cpu_per_epoch_s": 2.0,
                               "agent_cpu_per_epoch_s": 2.0, "evals_per_s": -1.0,
                               "messages_per_epoch": 1.0, "bytes_per_epoch": 1.0}},
    }


def test_markdown_generator_makes_the_tables_and_keeps_the_profile_section(tmp_path):
    results = _fake_results()
    previous = (f"old\n{report.PROFILE_BEGIN}\nMy findings: _temporal is 54 %.\n"
                f"{report.PROFILE_END}\n")
    text = report.render(results, previous)
    assert "## Targets" in text
    assert "| target | measured | met |" in text
    assert "| scenario1-8 | 8 | 0 | 117 | 3,000 (2,700–3,300) |" in text
    assert "33.3 (30.0–36.6)" in text
    assert "| 32 | 6.40 x 4.00 | 20 |" in text
    assert "N = 64 finishes 20 epochs in < 120 s" in text and "N = 32: 320 s" in text
    assert "parallel schedule >= 1.6x faster than ring" in text and "2.00x" in text
    assert "My findings: _temporal is 54 %." in text
    assert "| `RobotProblem._temporal (common/planner/problem.py:1)` | 16.2 | 54.0 |" in text
    # the planning-core acceptance: one of two plans not validated is a target not met
    assert "| scenario1-8 | 2 | yes | no | 2 | 2062.00 |" in text
    assert "| 1/2; not: scenario1-8 (1) | **no** |" in text
    assert "no worse than the paper's 2064.25 cm | 2061.50 cm | **yes** |" in text
    assert text.count(report.PROFILE_BEGIN) == 1 and text.count(report.PROFILE_END) == 1
    # regenerating from its own output keeps the hand-written part once
    again = report.render(results, text)
    assert again == text
    assert report.DEFAULT_PROFILE.strip() in report.render(results, None)
    paths = report.figures(results, tmp_path)
    assert {p.name for p in paths} == {"bench_throughput.png", "bench_scaling.png"}
    assert all(p.stat().st_size > 1000 for p in paths)


def test_quick_benchmark_runs_every_suite(tmp_path):
    out, docs = tmp_path / "results.json", tmp_path / "docs" / "benchmarks.md"
    # generality plans its instances at the default settings (minutes even when quick):
    # tests/test_generality.py checks that suite's code on its own
    only = [a for s in ("throughput", "e2e", "quality", "scaling", "profile", "paper", "spread")
            for a in ("--only", s)]
    code = bench_main(["--quick", *only, "--out", str(out), "--docs", str(docs),
                       "--workdir", str(tmp_path / "work")])
    assert code == 0
    results = json.loads(out.read_text())
    for suite in ("throughput", "e2e", "quality", "scaling", "profile", "paper", "spread"):
        assert suite in results and results[suite]["meta"]["quick"]
    spread = results["spread"]
    assert [r["seed"] for r in spread["rows"]] == [1, 2]
    assert all(r["returncode"] in (0, 3) for r in spread["rows"])
    if spread["summary"]["scenario1-2"]["feasible"] == 2:
        s12 = spread["summary"]["scenario1-2"]
        assert s12["min_length_cm"] <= s12["mean_length_cm"] <= s12["max_length_cm"]
    if not results["profile"].get("skipped"):   # pyinstrument is a dev tool, maybe absent
        for run in results["profile"]["runs"].values():
            assert run["exit"] == 0 and run["top_inclusive"]
    agree = results["throughput"]["scenarios"]["scenario1-2"]["agreement"]
    assert agree["cost_max_rel"] < COST_RTOL and agree["feasible_mismatch"] == 0
    for key, c in results["e2e"]["configs"].items():
        assert not c["errors"], (key, c["errors"])
        assert c["wall_s"]["n"] == 1 and c["cpu_s"]["median"] > 0
        assert c["planning_s"]["median"] is not None
        # the wall time is split into phases by the progress lines (start, epochs, finish)
        assert c["phase_start_s"]["median"] > 0 and c["phase_epochs_s"]["median"] is not None
        assert c["phase_finish_s"]["median"] is not None
    for row in results["scaling"]["rows"]:
        assert not row["errors"], row["errors"]
        run = row["runs"][0]
        assert run["traffic"]["source"] in ("report.traffic", "benchmarks.zrun subscriber")
        assert run["traffic"]["messages_per_epoch"] > 0 and run["traffic"]["bytes_per_epoch"] > 0
        assert row["agent_max_mb"]["median"] and row["coordinator_mb"]["median"]
    assert len(results["quality"]["rows"]) == 1
    (row,) = results["paper"]["rows"]
    assert row["returncode"] in (0, 3) and row["sum_length_cm"] > 0
    assert row["valid"] == bool(row["feasible"])   # the validator agrees with the planner
    text = docs.read_text()
    assert "## Targets" in text and "## 4. Scaling" in text
    assert (docs.parent / "figures" / "bench_scaling.png").exists()
    # --render-only regenerates the same document from the JSON
    before = text
    assert bench_main(["--render-only", "--out", str(out), "--docs", str(docs)]) == 0
    assert docs.read_text() == before
