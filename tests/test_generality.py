"""The generality families: reproducible, valid for mapp, and certified solvable; the
certificate refuses what it cannot prove (benchmarks.generality, common.planner.fallback.certificate)."""
from __future__ import annotations

import math
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks import report, suites  # noqa: E402
from common.planner.fallback.certificate import certify  # noqa: E402
from benchmarks.generality import FAMILIES, MODELS, Instance, draw, instances, to_toml  # noqa: E402
from common.world.feasibility import check_plannable  # noqa: E402
from common.world.scenario import builtin_names, load_scenario, scenario_from_dict  # noqa: E402

QUICK = instances(quick=True)


def test_every_family_is_in_the_quick_set_and_the_full_set_covers_the_ranges():
    assert {i.family for i in QUICK} == set(FAMILIES)
    full = instances()
    assert len(full) > len(QUICK)
    teams = [i.params["n"] for i in full]
    assert min(teams) == 2 and max(teams) == 16
    assert {i.params.get("model") for i in full} >= {"paper", "medium", "large", "mixed"}
    boxes = [i.params for i in full if i.family == "boxes"]
    assert min(b["density"] for b in boxes) == 0.05 and max(b["density"] for b in boxes) == 0.15
    assert (3.0, 2.0) in [(b["width"], b["height"]) for b in boxes]
    assert (20.0, 20.0) in [(b["width"], b["height"]) for b in boxes]


@pytest.mark.parametrize("inst", [i for i in QUICK if i.index == 0], ids=lambda i: i.name)
def test_an_instance_is_a_fixed_certified_scenario_that_mapp_accepts(inst, tmp_path):
    doc, record = draw(inst)
    assert draw(inst) == (doc, record)                  # a fixed function of the seeds
    path = tmp_path / f"{inst.name}.toml"
    path.write_text(to_toml(doc, "header"))
    sc = load_scenario(path)                            # the TOML is valid for mapp
    assert sc == scenario_from_dict(doc, file=str(path), default_name=inst.name)
    assert certify(sc).ok and record["certificate"].startswith("certified")
    check_plannable(sc)                                 # what the certificate proves, mapp accepts


@pytest.mark.parametrize("inst", [i for i in QUICK if i.index == 0], ids=lambda i: i.name)
def test_a_held_out_set_draws_new_certified_instances_of_the_same_recipe(inst):
    from dataclasses import replace
    held = replace(inst, draw_set=1)
    (doc, record), (doc0, _) = draw(held), draw(inst)
    assert held.name == inst.name + "-set1" and record["set"] == 1
    assert doc["robots"] != doc0["robots"]              # other poses: a new instance
    assert len(doc["robots"]) == len(doc0["robots"])    # of the same recipe
    assert certify(scenario_from_dict(doc, file=held.name)).ok


def _room(robots, obstacles=(), model="paper", size=(3.2, 2.0)):
    w, h = size
    return scenario_from_dict({
        "workspace": {"xmin": -w / 2, "ymin": -h / 2, "xmax": w / 2, "ymax": h / 2},
        "robot_defaults": MODELS[model], "obstacles": [{"polygon": p} for p in obstacles],
        "robots": [{"id": f"r{k + 1}", "start": list(s), "goal": list(g)}
                   for k, (s, g) in enumerate(robots)]})


def test_the_certificate_proves_easy_cases_and_refuses_what_it_cannot_prove():
    assert certify(_room([((-1.0, 0.0, 0.0), (1.0, 0.0, 0.0))])).ok
    # a head-on swap in the open: one robot parks out of the way while the other passes
    swap = certify(_room([((-1.0, 0.0, 0.0), (1.0, 0.0, 0.0)),
                          ((1.0, 0.0, math.pi), (-1.0, 0.0, math.pi))]))
    assert swap.ok and swap.parked >= 1
    # a wall with a gap narrower than a turning disk (2 (R + rho) = 0.34 m) between start and
    # goal: not provable (and here not solvable: 0.2 m is less than 2 rho)
    wall = [[[-0.05, -1.0], [0.05, -1.0], [0.05, -0.1], [-0.05, -0.1]],
            [[-0.05, 0.1], [0.05, 0.1], [0.05, 1.0], [-0.05, 1.0]]]
    cert = certify(_room([((-1.0, 0.0, 0.0), (1.0, 0.0, 0.0))], wall))
    assert not cert.ok and "can move on" in cert.reason
    # facing a wall with no turning circle free on either side
    rho = MODELS["paper"]["safety_radius"]
    cert = certify(_room([((-1.0, 1.0 - rho - 0.01, math.pi / 2), (1.0, 0.0, 0.0))]))
    assert not cert.ok and "no free turning circle at the start" in cert.reason
    # a corridor exactly one turning disk wide blocks a swap: nobody can get past
    d = MODELS["large"]["v_min"] / MODELS["large"]["omega_max"] + MODELS["large"]["safety_radius"]
    half = d + 0.02
    walls = [[[-4.0, half], [4.0, half], [4.0, 3.0], [-4.0, 3.0]],
             [[-4.0, -3.0], [4.0, -3.0], [4.0, -half], [-4.0, -half]]]
    r = MODELS["large"]["v_min"] / MODELS["large"]["omega_max"]
    cert = certify(_room([((-3.0, -r, 0.0), (3.0, -r, 0.0)), ((3.0, r, math.pi), (-3.0, r, math.pi))],
                         walls, "large", (8.0, 6.0)))
    assert not cert.ok


@pytest.mark.parametrize("name", builtin_names())
def test_the_certificate_is_conservative_on_the_papers_scenarios(name):
    # scenario 2's corridor (0.3 m) is narrower than a turning disk (0.34 m), and so are
    # scenario 3's gaps between obstacles: solvable, but not provable this way
    assert certify(load_scenario(name)).ok == (name not in ("scenario2", "scenario3"))


def test_the_generality_section_renders_from_results(tmp_path):
    rows = [{"name": f"boxes-0{k}", "family": "boxes", "robots": 2, "obstacles": 3,
             "arena_m": [3.0, 2.0], "returncode": 0 if k == 0 else 3, "feasible": k == 0,
             "valid": True, "solved": k == 0, "epochs": 20, "evaluations": 1,
             "epochs_to_feasible": 1 if k == 0 else None, "cost": 30.0 + k,
             "violation": 0.0 if k == 0 else 0.2, "sum_length_m": 3.0, "cpu_s": 5.0,
             "wall_s": 9.0, "violations": [], "error": None, "method": "coevolution"}
            for k in (0, 1)]
    doc, record = draw(Instance("boxes", 0, instances(True)[6].params))
    results = {"machine": {"commit": "abc"}, "generality": {
        "command": "c", "budget": "default settings", "instances": "quick",
        "manifest": [dict(record, name="boxes-00"), dict(record, name="boxes-01")],
        "rows": rows, "summary": {"boxes": {
            "instances": 2, "solved": 1, "rate": 0.5, "robots": [2],
            "cpu_s": suites.stats([5.0, 5.0]), "wall_s": suites.stats([9.0, 9.0]),
            "by_coevolution": 1, "cost_solved": suites.stats([30.0]), "errors": 0}},
        "meta": {"date": "2026-12-16 20:00 UTC"}}}
    text = report.render(results)
    assert "## 8. Generality" in text and "at commit abc" in text
    assert "| boxes | 2 | 1/2 | 50 % | 1 | 2 |" in text   # solved, by the co-evolution, valid
    assert "| yes | 1 | coevolution | 30.00 |" in text          # boxes-00: how it was solved
    assert "passes mapp validate; the planner's own check" in text
    paths = report.figures(results, tmp_path)
    assert (tmp_path / "generality_instances.png") in paths
