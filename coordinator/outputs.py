"""plan.json and report.json (CONTRACT sections 2-3) from a finished co-evolution."""
from __future__ import annotations

import os
from pathlib import Path

from common.coevolution import Coevolution
from common.plan import REPORT_FORMAT, make_plan, write_json
from common.problem import evaluate_solution


def build_plan(coevo: Coevolution) -> dict:
    curves = [s.curve for s in coevo.shared]
    evals = evaluate_solution(coevo.geometry, curves)
    return make_plan(coevo.scenario, curves, [float(e.length[0]) for e in evals],
                     seed=coevo.scenario.planner.seed, feasible=coevo.feasible,
                     cost=coevo.cost, violation=coevo.violation)


def build_report(coevo: Coevolution, plan: dict, *, agents: list[dict], wall_s: float,
                 transport: str, dropped: dict | None = None, events: list[str] | None = None,
                 execution: dict | None = None) -> dict:
    ids = coevo.scenario.robot_ids
    report = {
        "format": REPORT_FORMAT,
        "scenario": coevo.scenario.name,
        "seed": coevo.scenario.planner.seed,
        "schedule": coevo.schedule,
        "transport": transport,
        "feasible": coevo.feasible,
        "cost": coevo.cost,
        "violation": coevo.violation,
        "epochs": coevo.epoch,
        "epochs_to_feasible": coevo.epochs_to_feasible,
        "evaluations": coevo.evaluations,
        "wall_s": wall_s,
        "sum_length_m": sum(r["length"] for r in plan["robots"]),
        "robots": [{"id": r["id"], "length_m": r["length"], "speed": r["speed"],
                    "travel_time_s": r["travel_time"]} for r in plan["robots"]],
        "agents": agents,
        "history": [
            {"epoch": h.epoch, "cost": h.cost, "violation": h.violation,
             "order": [ids[i] for i in h.order], "accepted": [ids[i] for i in h.accepted],
             "wall_s": h.wall_s, "robot_costs": h.robot_costs,
             "robot_violations": h.robot_violations}
            for h in coevo.history
        ],
        "dropped_messages": dropped or {},
        "events": events or [],
    }
    if execution is not None:
        report["execution"] = execution
    return report


def output_folder_problem(out: Path) -> str | None:
    """Why outputs cannot go to `out` (checked before planning, so no run is lost), or None."""
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        return f"--out {out}: cannot create the output folder ({exc.strerror or exc})"
    if not os.access(out, os.W_OK | os.X_OK):
        return f"--out {out}: the output folder is not writable"
    return None


def write_outputs(out: Path, plan: dict, report: dict) -> None:
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "plan.json", plan)
    write_json(out / "report.json", report)
