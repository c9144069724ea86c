"""`python -m benchmarks.execution_safety`: the shared clock's guarantee, measured.

The paper's five scenarios are planned in-process (seed 1, EPOCHS epochs, the scenario's
evaluations) and tracked in lockstep with the shared clock at the largest disturbance the margin
check accepts: worst case, and random at seeds 1-3. For comparison the worst case is also
tracked without the clock at the paper's tube margin (radius + r_control <= rho). Prints a
markdown table and writes benchmarks/execution_safety.json.
"""
from __future__ import annotations

import json
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import common.blas  # noqa: F401  (one BLAS thread)
from common.planner.coevolution import Coevolution, InProcessPool, run_coevolution
from common.world.scenario import load_scenario
from common.tracking.margins import max_safe_disturbance
from coordinator.outputs import build_plan
from coordinator.pipeline import track_options
from coordinator.tracker_pool import track_inprocess

SCENARIOS = ("scenario1-2", "scenario1-4", "scenario1-8", "scenario2", "scenario3")
EPOCHS = 8
SEEDS = (1, 2, 3)
OUT = Path(__file__).resolve().parent / "execution_safety.json"


def pair_gap(summary: dict, execution, scenario) -> float:
    """Smallest (distance - r_i - r_j) over all pairs and instants (m)."""
    import numpy as np
    xy = execution.poses[:, :, :2]
    best = float("inf")
    for i in range(execution.n):
        for j in range(i + 1, execution.n):
            gap = np.hypot(*(xy[i] - xy[j]).T).min()
            best = min(best, gap - scenario.robots[i].radius - scenario.robots[j].radius)
    return best


def row(name, case, summary, execution, scenario, cpu) -> dict:
    return {
        "scenario": name, "case": case, "du": summary["disturbance_m_s"],
        "collisions": summary["collisions"], "min_separation_m": summary["min_separation_m"],
        "min_pair_gap_m": pair_gap(summary, execution, scenario),
        "in_tube": all(r["within_tube"] for r in summary["robots"]),
        "max_tube_margin_mm": 1000 * min(r["tube_radius_m"] - r["max_tube_deviation_m"]
                                         for r in summary["robots"]),
        "time_cost_s": summary["time_cost_s"],
        "spread_s": summary["clock"]["max_progress_spread_s"],
        "fault": summary["fault"], "cpu_s": cpu,
    }


def main(argv: list[str] | None = None) -> int:
    import argparse
    p = argparse.ArgumentParser(prog="python -m benchmarks.execution_safety",
                                description=__doc__.splitlines()[0])
    p.add_argument("scenarios", nargs="*", default=list(SCENARIOS),
                   help="built-in names or scenario files (default: the paper's five); for the "
                        "generality instances: python -m benchmarks.generality --quick --out DIR, "
                        "then DIR/*.toml")
    p.add_argument("--epochs", type=int, default=EPOCHS,
                   help=f"planning epochs (default {EPOCHS}; 0: each scenario's own)")
    p.add_argument("--out", type=Path, default=OUT)
    args = p.parse_args(argv)
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                            text=True).stdout.strip()
    rows = []
    for source in args.scenarios:
        scenario = load_scenario(source)
        name = scenario.name
        if args.epochs:
            scenario = scenario.with_planner(seed=1, epochs=args.epochs)
        else:
            scenario = scenario.with_planner(seed=1)
        coevo = run_coevolution(Coevolution(scenario), InProcessPool(scenario))
        plan = build_plan(coevo)
        if not plan["feasible"]:
            print(f"{name}: no feasible plan at {scenario.planner.epochs} epochs",
                  file=sys.stderr)
            continue
        cases = [("worst", track_options(plan, scenario, None, mode="worst"))]
        base = track_options(plan, scenario, None, mode="random")
        cases += [(f"random seed {k}", replace(base, seed=k)) for k in SEEDS]
        speeds = {r["id"]: r["speed"] for r in plan["robots"]}
        paper_du = min(max_safe_disturbance(10.0, speeds[r.id], r.radius, r.safety_radius)
                       for r in scenario.robots)
        cases.append(("worst, no clock, paper margin",
                      replace(cases[0][1], disturbance=paper_du, shared_clock=False)))
        for case, options in cases:
            t0 = time.process_time()
            summary, execution = track_inprocess(plan, scenario, options)
            rows.append(row(name, case, summary, execution, scenario, time.process_time() - t0))
            print(json.dumps(rows[-1]), file=sys.stderr, flush=True)
    args.out.write_text(json.dumps({"commit": commit, "epochs": args.epochs, "rows": rows},
                                   indent=1))
    print(render(rows))
    return 0


def render(rows: list[dict]) -> str:
    lines = ["| scenario | disturbance | Du (m/s) | overlaps | min over pairs of d - r_i - r_j "
             "(mm) | every robot in its tube (least spare, mm) | last arrival vs plan (s) | "
             "largest progress gap (s) |", "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        cost = "n/a" if r["time_cost_s"] is None else f"{r['time_cost_s']:+.2f}"
        spread = "-" if r["spread_s"] != r["spread_s"] else f"{r['spread_s']:.3f}"
        lines.append(f"| {r['scenario']} | {r['case']} | {r['du']:.4f} | {r['collisions']} | "
                     f"{1000 * r['min_pair_gap_m']:+.1f} | {'yes' if r['in_tube'] else 'NO'} "
                     f"({r['max_tube_margin_mm']:+.1f}) | {cost} | {spread} |")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
