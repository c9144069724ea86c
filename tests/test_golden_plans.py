"""Golden plans: the plan.json a few small runs write, kept as sha256 in tests/golden_plans.json.

The paper's five scenarios at a small budget under both schedules, and a run that ends with
the fallback's plan, through `mapp run --transport inprocess` (the reference driver: the zenoh
transport gives the same plans, tests/test_determinism.py). The test fails when any plan's
bytes change.

A change that means to alter plans updates the file in the same commit and says why in its
message (which plans changed, and how they compare):

    MAPP_GOLDEN_UPDATE=1 .venv/bin/python -m pytest tests/test_golden_plans.py

rewrites the file (the test then reports itself skipped, not passed). A change that does not
mean to alter plans must leave the file as it is. The hashes hold on the platform they were
recorded on: numpy's BLAS may sum in another order on another CPU (docs/architecture.md).
"""
from __future__ import annotations

import hashlib
import json
import math
import os
from pathlib import Path

import pytest

from coordinator import cli

pytestmark = pytest.mark.timeout(300)
GOLDEN = Path(__file__).resolve().parent / "golden_plans.json"
BUDGET = ["--seed", "1", "--epochs", "1", "--evaluations", "200", "--extra-epochs", "0"]
PAPER = ("scenario1-2", "scenario1-4", "scenario1-8", "scenario2", "scenario3")

# Two large, slow-turning robots swapping head-on: one epoch of 50 evaluations from the paper's
# initialisation finds no plan, and the fallback's plan (one robot after the other) passes.
HEAD_ON = {"name": "head-on", "workspace": {"xmin": -2.5, "ymin": -2.5, "xmax": 2.5, "ymax": 2.5},
           "robot_defaults": {"radius": 0.3, "safety_radius": 0.4, "omega_max": 0.5,
                              "v_pref": 0.3, "v_min": 0.1, "v_max": 0.5},
           "planner": {"seed_plan": False},
           "robots": [{"id": "left", "start": [-1.8, 0.0, 0.0], "goal": [1.8, 0.0, 0.0]},
                      {"id": "right", "start": [1.8, 0.0, math.pi],
                       "goal": [-1.8, 0.0, math.pi]}]}


def cases(tmp_path: Path) -> dict[str, list[str]]:
    head_on = tmp_path / "head-on.json"
    head_on.write_text(json.dumps(HEAD_ON))
    out = {f"{name}-{schedule}": [name, *BUDGET, "--schedule", schedule]
           for name in PAPER for schedule in ("ring", "parallel")}
    out["fallback-head-on"] = [str(head_on), "--seed", "1", "--epochs", "1", "--evaluations",
                               "50", "--extra-epochs", "0"]
    return out


def run(tmp_path: Path, name: str, args: list[str]) -> dict:
    out = tmp_path / name
    code = cli.main(["run", *args, "--transport", "inprocess", "--no-track", "--no-figures",
                     "--out", str(out)])
    data = (out / "plan.json").read_bytes()
    plan = json.loads(data)
    return {"sha256": hashlib.sha256(data).hexdigest(), "exit": code,
            "feasible": plan["feasible"], "method": plan.get("method"),
            "cost": round(plan["cost"], 9)}


def platform_of() -> dict:
    """What the plans' bits depend on beyond the code: the CPU's architecture and the BLAS
    kernels numpy's OpenBLAS chose for it (it sums matrix products in another order on
    another core type), and numpy's version."""
    import platform

    import numpy
    import threadpoolctl
    blas = sorted({f"{i.get('internal_api')} {i.get('architecture')}"
                   for i in threadpoolctl.threadpool_info() if i.get("user_api") == "blas"})
    return {"machine": platform.machine(), "blas": blas, "numpy": numpy.__version__}


def test_small_runs_write_the_golden_plans(tmp_path):
    recorded = json.loads(GOLDEN.read_text())
    if not os.environ.get("MAPP_GOLDEN_UPDATE") and recorded["platform"] != platform_of():
        pytest.skip(f"the golden plans were recorded on {recorded['platform']}, this is "
                    f"{platform_of()}: another BLAS kernel sums in another order, and the "
                    "plans' bits differ (docs/architecture.md)")
    got = {name: run(tmp_path, name, args) for name, args in cases(tmp_path).items()}
    # premises: the set covers feasible and infeasible plans and the fallback's
    assert got["fallback-head-on"]["method"] == "sequential" and got["fallback-head-on"]["feasible"]
    assert {g["exit"] for g in got.values()} == {0, 3}
    if os.environ.get("MAPP_GOLDEN_UPDATE"):
        GOLDEN.write_text(json.dumps({"platform": platform_of(), "plans": got}, indent=1,
                                     sort_keys=True) + "\n")
        pytest.skip(f"recorded {len(got)} golden plans in {GOLDEN}")
    golden = recorded["plans"]
    changed = [f"{name}: {golden.get(name)} -> {entry}" for name, entry in got.items()
               if golden.get(name) != entry]
    assert not changed and set(golden) == set(got), (
        "plans changed (a change meant to alter them updates tests/golden_plans.json in the "
        "same commit, see this file's docstring):\n" + "\n".join(changed))
