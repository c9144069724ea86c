"""plan.json and report.json (docs/formats.md) from a finished co-evolution."""
from __future__ import annotations

import os
import re
import time
from pathlib import Path

from common.bounds.arrival import plan_gap
from common.planner.coevolution import Coevolution
from common.plans.plan import REPORT_FORMAT, write_json
from common.plans.validate import run_violations


def build_plan(coevo: Coevolution) -> dict:
    """The plan of the accepted complete solution, judged by the dense check of `mapp validate`
    (about 0.06 s for 8 robots), which decides `feasible` either way:
    - the planner's check is sampled, so a solution it finds feasible can still fail the dense
      check (a path that doubles back where its parametric speed vanishes, say): not feasible;
    - the planner keeps margins beyond the bounds (curvature_margin, separation_margin, half a
      sample gap of clearance), so a solution it still counts a few millimetres short can pass
      the dense check: feasible, with the planner's `violation` left as it was."""
    plan = coevo.plan()
    violations = coevo.dense_violations(plan)
    plan["dense_check"] = {"passed": not violations, "violations": violations}
    plan["feasible"] = not violations
    if violations and coevo.scenario.planner.fallback:
        try:
            return sequential_fallback(coevo, plan)
        except Exception as exc:   # a failing fallback must not lose the co-evolution's plan
            plan["fallback"] = f"the fallback failed: {type(exc).__name__}: {exc}"
    return plan


def sequential_fallback(coevo: Coevolution, plan: dict) -> dict:
    """When the co-evolution's `plan` fails the dense check: the certificate's witness as a
    plan (common.planner.fallback.sequential_plan) for the robots that fail, the others keeping their
    co-evolved paths, more robots replanned while the dense check still finds one failing (all
    of them at last); `plan` itself, with `fallback` saying why, if no such plan passes. The
    co-evolution's result stays in the new plan's `coevolution`."""
    from common.planner.fallback.certificate import certify

    scenario = coevo.scenario
    ids = scenario.robot_ids
    n = len(ids)
    replan = {ids.index(r) for v in coevo.dense_check(plan) for r in v.robots}
    why = "a move of the witness found no drivable path"
    cert = None       # the whole scenario's certificate, for replanning every robot
    for attempt in range(_FALLBACK_ATTEMPTS):
        if attempt == _FALLBACK_ATTEMPTS - 1 or len(replan) == n:
            replan = set(range(n))
            cert = certify(scenario)
            if not cert.ok:
                why = f"the scenario is not certified ({cert.reason})"
                break
        keep = {i: plan["robots"][i] for i in range(n) if i not in replan}
        failing: set[int] = set()
        # the kept robots first, then the replanned ones; else the other way round
        for keep_first in ((True, False) if keep else (True,)):
            fallback, named, why = _sequential_plan(coevo, plan, keep, keep_first, cert)
            if fallback is not None:
                return fallback
            failing |= named
        if len(replan) == n:
            break
        replan |= (failing - replan) or _nearest_kept(scenario, replan)
    plan["fallback"] = f"no sequential plan: {why}"
    return plan


_FALLBACK_ATTEMPTS = 4     # replanning more robots each time; the last one replans them all


def _nearest_kept(scenario, replan: set[int], count: int = 2) -> set[int]:
    """The `count` robots not in `replan` whose start or goal is nearest to a start or goal of
    one in it: the likeliest to block the witness when it cannot move the replanned ones."""
    import numpy as np

    ends = [np.array([r.start[:2], r.goal[:2]], float) for r in scenario.robots]
    mine = np.concatenate([ends[i] for i in replan])
    others = [i for i in range(len(ends)) if i not in replan]
    gap = {i: float(np.min(np.hypot(*(ends[i][:, None] - mine[None]).transpose(2, 0, 1))))
           for i in others}
    return set(sorted(others, key=gap.get)[:count])


def _sequential_plan(coevo: Coevolution, plan: dict, keep: dict[int, dict], keep_first: bool,
                     cert) -> tuple[dict | None, set[int], str]:
    """(the fallback plan, an empty set, "") if the witness plan for the robots not in `keep`
    passes the dense check, with earlier departures where they stay clear or else as it is;
    else (None, the robots the dense check names, why). The plan's `violation` is 0: it is
    judged by the dense check alone (the planner's own check is the co-evolution's)."""
    from common.planner.fallback.sequential_plan import plan_cost, plan_sequentially

    # the witness moves the planning robots (forward unicycles); the plan is the user's
    scenario, checked = coevo.scenario, coevo.checked_scenario
    sequential = plan_sequentially(scenario, cert, keep, keep_first)
    if sequential is None:
        return None, set(), "the certificate's witness found no plan for these robots"
    ids = scenario.robot_ids
    failing: set[int] = set()
    for robots, compacted in ((sequential.compacted(), True), (sequential.robots, False)):
        robots = coevo.definition.lift_entries(robots)
        fallback = {
            "format": plan["format"], "scenario": plan["scenario"], "seed": plan["seed"],
            "feasible": True, "cost": plan_cost(scenario, robots), "violation": 0.0,
            "method": "sequential", "robots": robots,
            "coevolution": {"cost": plan["cost"], "violation": plan["violation"],
                            "dense_check": plan["dense_check"]},
        }
        violations = run_violations(fallback, checked)
        if not violations:
            fallback["dense_check"] = {"passed": True, "violations": []}
            fallback["sequential"] = {
                "moves": sequential.moves, "parked": sequential.parked,
                "replanned": [ids[i] for i in range(len(ids)) if i not in keep],
                "replanned_first": bool(keep) and not keep_first,
                "departures_compacted": compacted}
            return fallback, set(), ""
        failing |= {ids.index(r) for v in violations for r in v.robots}
    return None, failing, f"the sequential plan fails the dense check: {violations[0].message}"


def build_report(coevo: Coevolution, plan: dict, *, agents: list[dict], started: float,
                 transport: str, dropped: dict | None = None, events: list[str] | None = None,
                 messages: dict | None = None, coordinator: dict | None = None,
                 execution: dict | None = None, extra: dict | None = None) -> dict:
    """report.json (docs/formats.md) of a finished run; `wall_s` is the time from `started`
    (time.perf_counter) to the report's completion, just before it is written."""
    ids = coevo.scenario.robot_ids
    report = {
        "format": REPORT_FORMAT,
        "scenario": coevo.scenario.name,
        "seed": coevo.scenario.planner.seed,
        "schedule": coevo.schedule,
        "transport": transport,
        "feasible": plan["feasible"],
        "method": plan.get("method", "coevolution"),
        "cost": plan["cost"],
        "violation": plan["violation"],
        "epochs": coevo.epoch,
        "epochs_to_feasible": coevo.epochs_to_feasible,
        "evaluations": coevo.evaluations,
        "wall_s": None,   # below, once the report is complete
        "sum_length_m": sum(r["length"] for r in plan["robots"]),
        "robots": [{"id": r["id"], "length_m": r["length"], "speed": r["speed"],
                    "travel_time_s": r["travel_time"],
                    **({"departure_s": r["departure"]} if "departure" in r else {})}
                   for r in plan["robots"]],
        "agents": agents,
        "history": [
            {"epoch": h.epoch, "cost": h.cost, "violation": h.violation,
             "order": [ids[i] for i in h.order], "accepted": [ids[i] for i in h.accepted],
             "wall_s": h.wall_s, "robot_costs": h.robot_costs,
             "robot_violations": h.robot_violations}
            for h in coevo.history
        ],
        "dense_check": plan.get("dense_check"),
        # how far the plan may be from the best: arrivals against their lower bounds
        "lower_bound": plan_gap(plan, coevo.checked_scenario, coevo.geometry),
        "dropped_messages": dropped or {},
        "events": events or [],
    }
    if not plan["feasible"]:
        report["failures"] = plan_failures(plan, coevo.checked_scenario,
                                           coevo.dense_check(plan))
    if "fallback" in plan:
        report["fallback"] = plan["fallback"]
    if plan.get("method") == "sequential":
        # what the co-evolution had, and where it failed
        report["coevolution"] = dict(plan["coevolution"], failures=plan_failures(
            coevo.plan(), coevo.checked_scenario, coevo.dense_check()))
        report["sequential"] = plan["sequential"]
    if messages is not None:
        report["messages"] = messages
    if coordinator is not None:
        report["coordinator"] = coordinator
    if execution is not None:
        report["execution"] = execution
    report.update(extra or {})
    report["wall_s"] = time.perf_counter() - started
    return report


_UNITS = {"clearance": "m", "separation": "m", "curvature": "1/m", "heading": "deg",
          "pose": "m", "speed": "m/s", "timing": "s"}


def plan_failures(plan: dict, scenario, violations: list | None = None) -> list[dict]:
    """What the dense check of `mapp validate` finds wrong with a plan (`violations`: its
    result, if the run has it already), one entry per robot (or pair) and constraint, at its
    worst: the robot, the constraint, what it is against (a wall, obstacles[k], another robot),
    by how much the bound is missed, where and when."""
    import numpy as np
    from shapely.geometry import Point, Polygon

    from common.world.occupancy import BlockedCells

    failures = []
    if violations is None:
        violations = run_violations(plan, scenario)
    for v in violations:
        entry = {"robot": v.robots[0], "robots": list(v.robots), "constraint": v.kind,
                 "against": v.robots[1] if len(v.robots) > 1 else None,
                 "amount": v.amount, "unit": _UNITS.get(v.kind),
                 "x": v.where[0] if v.where else None, "y": v.where[1] if v.where else None,
                 "t_s": v.time, "message": v.message}
        if v.kind == "clearance" and v.where:
            ws, (x, y) = scenario.workspace, v.where
            walls = {"wall xmin": x - ws.xmin, "wall xmax": ws.xmax - x,
                     "wall ymin": y - ws.ymin, "wall ymax": ws.ymax - y}
            near = dict(walls, **{f"obstacles[{k}]": Polygon(p).distance(Point(x, y))
                                  for k, p in enumerate(scenario.obstacles)})
            if scenario.grid is not None:
                near["the map's blocked cells"] = max(0.0, float(
                    BlockedCells(scenario.grid).distance(np.array([[x, y]]))[0]))
            entry["against"] = min(near, key=near.get)
        failures.append(entry)
    return failures


def failure_lines(failures: list[dict], limit: int = 12) -> list[str]:
    """The failures of a plan as lines for stderr, worst first within each constraint."""
    lines = []
    for f in failures[:limit]:
        what = f["constraint"] + (f" with {f['against']}" if f.get("against") else "")
        by = (f" by {f['amount']:.4g} {f['unit']}" if f.get("amount") is not None
              and f.get("unit") else "")
        at = (f" at ({f['x']:.3f}, {f['y']:.3f})" if f.get("x") is not None else "") + (
            f", t = {f['t_s']:.1f} s" if f.get("t_s") is not None else "")
        lines.append(f"  {f['robot']}: {what} fails{by}{at}")
    if len(failures) > limit:
        lines.append(f"  ... and {len(failures) - limit} more (report.json: failures)")
    return lines


def default_output_folder(scenario_name: str) -> Path:
    """out/NAME, with NAME made a plain folder name ("../x" or "/tmp/x" must not escape out/)."""
    name = re.sub(r"[^A-Za-z0-9_.-]", "_", scenario_name).strip(".") or "scenario"
    return Path("out") / name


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
