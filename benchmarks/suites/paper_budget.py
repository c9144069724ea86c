"""The suites at the paper's budget, in-process: acceptance (paper) and seed-to-seed spread."""
from __future__ import annotations

import math
import statistics

from ..runner import mapp_command
from .config import BenchConfig, arrival_gap, gap_stats
from .mapp_runs import inprocess_run, sum_length_cm, two_at_a_time

PAPER_SCENARIOS = ("scenario1-2", "scenario1-4", "scenario1-8", "scenario2", "scenario3")
PAPER_LENGTHS_CM = {"scenario1-4": 1202.95, "scenario1-8": 2064.25}  # the paper's reported lengths (docs/method.md)
PAPER_SEEDS = (1, 2, 3, 4, 5)


def _paper_case(cfg: BenchConfig, name: str, seed: int) -> dict:
    """One in-process run at the paper's budget, then the dense validator on its plan."""
    import subprocess

    m, rep, out = inprocess_run(cfg, "paper", name, seed)
    check = subprocess.run([*mapp_command(), "validate", str(out / "plan.json")],
                           capture_output=True, text=True, timeout=600)
    row = {"scenario": name, "seed": seed, "returncode": m.returncode,
           "feasible": rep.get("feasible"), "valid": check.returncode == 0,
           "epochs_to_feasible": rep.get("epochs_to_feasible"),
           "sum_length_cm": sum_length_cm(rep),
           "cost": rep.get("cost"), "violation": rep.get("violation"),
           **arrival_gap(rep),
           "cpu_s": m.cpu_s, "wall_s": m.wall_s,
           "validate": (check.stdout + check.stderr).strip().splitlines()[-1:]}
    cfg.note(f"paper {name} seed {seed}: feasible {row['feasible']}, valid {row['valid']}, "
             f"epoch {row['epochs_to_feasible']}, length {row['sum_length_cm']}, "
             f"cpu {m.cpu_s:.1f} s")
    return row


def paper(cfg: BenchConfig) -> dict:
    """The planning-core acceptance runs: every paper scenario, seeds 1-5, the paper's budget
    (20 epochs x 1000 evaluations, population 9 D), the in-process reference driver; each plan
    is checked by `mapp validate`. Two runs at a time (each is one process on one core)."""
    names = ("scenario1-2",) if cfg.quick else PAPER_SCENARIOS
    seeds = (1,) if cfg.quick else PAPER_SEEDS
    rows = two_at_a_time(lambda n, s: _paper_case(cfg, n, s),
                          [(n, s) for n in names for s in seeds])
    summary = {}
    for name in names:
        mine = [r for r in rows if r["scenario"] == name]
        lengths = [r["sum_length_cm"] for r in mine if r["feasible"] and r["sum_length_cm"]]
        summary[name] = {
            "runs": len(mine),
            "feasible": sum(bool(r["feasible"]) for r in mine),
            "valid": sum(bool(r["feasible"]) and r["valid"] for r in mine),
            "mean_length_cm": statistics.mean(lengths) if len(lengths) == len(mine) else None,
            "paper_length_cm": PAPER_LENGTHS_CM.get(name),
            "epochs_to_feasible": [r["epochs_to_feasible"] for r in mine],
            "arrival_over_bound": gap_stats(r.get("arrival_over_bound") for r in mine
                                            if r["feasible"] and r["valid"]),
        }
    return {"command": "mapp run NAME --transport inprocess --no-track --no-figures --seed N; "
                       "mapp validate plan.json",
            "budget": "quick" if cfg.quick else "paper (20 epochs x 1000 evaluations)",
            "rows": rows, "summary": summary}


# ------------------------------------------------------------------------------- spread
SPREAD_SCENARIOS = ("scenario1-4", "scenario1-8")
SPREAD_SEEDS = tuple(range(1, 21))
SPREAD_BLOCK = 5   # the acceptance target averages this many seeds


def _spread_case(cfg: BenchConfig, name: str, seed: int) -> dict:
    m, rep, _ = inprocess_run(cfg, "spread", name, seed)
    row = {"scenario": name, "seed": seed, "returncode": m.returncode,
           "feasible": rep.get("feasible"), "cost": rep.get("cost"),
           "sum_length_cm": sum_length_cm(rep), **arrival_gap(rep),
           "speeds": [r["speed"] for r in rep.get("robots", [])], "cpu_s": m.cpu_s}
    cfg.note(f"spread {name} seed {seed}: length {row['sum_length_cm']}, cost {row['cost']}")
    return row


def spread(cfg: BenchConfig) -> dict:
    """How much the summed path length varies from seed to seed at the paper's budget (ring,
    in-process driver), against the size of the paper-length targets' margins: 20 seeds per
    scenario, and the means of the four blocks of 5 seeds (the targets average seeds 1-5)."""
    names = ("scenario1-2",) if cfg.quick else SPREAD_SCENARIOS
    seeds = (1, 2) if cfg.quick else SPREAD_SEEDS
    rows = two_at_a_time(lambda n, s: _spread_case(cfg, n, s),
                          [(n, s) for n in names for s in seeds])
    summary = {}
    for name in names:
        feasible = [r for r in rows if r["scenario"] == name and r["feasible"]]
        lengths = [r["sum_length_cm"] for r in feasible]
        costs = [r["cost"] for r in feasible]
        if len(lengths) < 2:
            summary[name] = {"runs": len(seeds), "feasible": len(lengths)}
            continue
        sd = statistics.stdev(lengths)
        paper = PAPER_LENGTHS_CM.get(name)
        summary[name] = {
            "runs": len(seeds), "feasible": len(lengths),
            "mean_length_cm": statistics.mean(lengths), "sd_length_cm": sd,
            "se_length_cm": sd / math.sqrt(len(lengths)),
            "se_block_cm": sd / math.sqrt(SPREAD_BLOCK),
            "median_length_cm": statistics.median(lengths),
            "min_length_cm": min(lengths), "max_length_cm": max(lengths),
            "mean_cost": statistics.mean(costs),
            # block k: the feasible runs of seeds[kB : (k+1)B] (None if none was feasible)
            "block_means_cm": [
                statistics.mean(block) if block else None
                for k in range(0, len(seeds) - SPREAD_BLOCK + 1, SPREAD_BLOCK)
                for block in [[r["sum_length_cm"] for r in feasible
                               if r["seed"] in seeds[k: k + SPREAD_BLOCK]]]],
            "paper_length_cm": paper,
            "at_or_below_paper": (sum(v <= paper for v in lengths) if paper else None),
        }
    return {"command": "mapp run NAME --transport inprocess --no-track --no-figures --seed N",
            "budget": "quick" if cfg.quick else "paper (20 epochs x 1000 evaluations)",
            "schedule": "ring", "rows": rows, "summary": summary}
