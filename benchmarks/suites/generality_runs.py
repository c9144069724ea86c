"""The generality suite: every certified instance planned at the default settings and validated."""
from __future__ import annotations

from .config import BenchConfig, arrival_gap, gap_stats, stats
from .mapp_runs import run_and_validate, two_at_a_time

GENERALITY_SEED = 1
GENERALITY_TIMEOUT_S = 3600.0


def _generality_case(cfg: BenchConfig, record: dict) -> dict:
    """`mapp run FILE` in-process at the default settings, then `mapp validate` on its plan."""
    m, rep, valid, verdict = run_and_validate(cfg, "generality", record, GENERALITY_SEED,
                                              GENERALITY_TIMEOUT_S)
    row = {"name": record["name"], "family": record["family"], "robots": record["robots"],
           "obstacles": record["obstacles"], "arena_m": record["arena_m"],
           "returncode": m.returncode, "feasible": rep.get("feasible"),
           "valid": valid, "solved": bool(rep.get("feasible")) and valid,
           # "sequential": the co-evolution failed and the certificate's plan was used
           "method": rep.get("method", "coevolution"),
           "epochs": rep.get("epochs"), "evaluations": rep.get("evaluations"),
           "epochs_to_feasible": rep.get("epochs_to_feasible"), "cost": rep.get("cost"),
           "violation": rep.get("violation"), "sum_length_m": rep.get("sum_length_m"),
           **arrival_gap(rep),
           "cpu_s": m.cpu_s, "wall_s": m.wall_s,
           "violations": [v for v in verdict if v.startswith("violation")][:5],
           "error": None if m.returncode in (0, 3) else m.stderr_tail[-800:]}
    cfg.note(f"generality {record['name']}: solved {row['solved']} by {row['method']} "
             f"(feasible {row['feasible']}, "
             f"valid {valid}), cost {row['cost']}, cpu {m.cpu_s:.1f} s, wall {m.wall_s:.1f} s")
    return row


def generality(cfg: BenchConfig) -> dict:
    """The generality families (benchmarks.generality): every instance certified solvable,
    planned once at the default settings (seed 1, in-process driver), judged by `mapp validate`.
    Quick: the first two instances of each family, still at the default settings."""
    from ..generality import write_instances

    records = write_instances(cfg.workdir / "generality", cfg.quick, log=cfg.note)
    rows = generality_rows(cfg, records)
    return {"command": "mapp run FILE --transport inprocess --no-track --no-figures --seed "
                       f"{GENERALITY_SEED}; mapp validate plan.json",
            "budget": "default settings", "instances": "quick" if cfg.quick else "full",
            "manifest": records, "rows": rows, "summary": generality_summary(rows)}


def generality_rows(cfg: BenchConfig, records: list[dict]) -> list[dict]:
    """Every instance planned and judged (_generality_case), two at a time."""
    return two_at_a_time(lambda rec: _generality_case(cfg, rec), [(r,) for r in records])


def generality_summary(rows: list[dict]) -> dict:
    """Per family: instances, solved, rate, team sizes, CPU and wall time, cost of the solved,
    and their summed arrival over summed lower bound (median, 90th percentile, worst)."""
    from ..generality import FAMILIES

    summary = {}
    for family in FAMILIES:
        mine = [r for r in rows if r["family"] == family]
        if not mine:
            continue
        solved = [r for r in mine if r["solved"]]
        summary[family] = {
            "instances": len(mine), "solved": len(solved),
            "rate": len(solved) / len(mine),
            "robots": sorted({r["robots"] for r in mine}),
            "cpu_s": stats(r["cpu_s"] for r in mine),
            "wall_s": stats(r["wall_s"] for r in mine),
            "by_coevolution": sum(1 for r in solved if r.get("method", "coevolution")
                                  == "coevolution"),
            "cost_solved": stats(r["cost"] for r in solved),
            # summed arrival over summed lower bound, of the solved instances
            "arrival_over_bound": gap_stats(r.get("arrival_over_bound") for r in solved),
            "errors": sum(1 for r in mine if r["error"]),
        }
    return summary
