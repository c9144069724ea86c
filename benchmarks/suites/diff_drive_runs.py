"""The diff-drive suite: every certified instance of benchmarks/diff_drive_family.py planned at
the default settings (in-process, no tracking) and judged by `mapp validate`; failures keep the
reasons of their report.json."""
from __future__ import annotations

from .config import BenchConfig, arrival_gap, gap_stats, stats
from .mapp_runs import run_and_validate, two_at_a_time

DIFF_DRIVE_SEED = 1
DIFF_DRIVE_TIMEOUT_S = 1800.0


def diff_drive(cfg: BenchConfig) -> dict:
    """The diff-drive layouts, each instance once (seed 1), two at a time.
    Quick: the first instance of each layout."""
    from ..diff_drive_family import write_instances

    records = write_instances(cfg.workdir / "diff_drive", cfg.quick, log=cfg.note)
    rows = two_at_a_time(lambda rec: _case(cfg, rec), [(r,) for r in records])
    return {"command": "mapp run FILE --transport inprocess --no-track --no-figures --seed "
                       f"{DIFF_DRIVE_SEED}; mapp validate plan.json",
            "budget": "default settings", "instances": "quick" if cfg.quick else "full",
            "manifest": records, "rows": rows, "summary": diff_drive_summary(rows)}


def failure_reasons(report: dict) -> list[str]:
    """Why a run's plan is not feasible, as its report.json says: the first failures of the
    dense check, and why the fallback gave none (empty for a feasible plan)."""
    if not report or report.get("feasible"):
        return []
    out = [f["message"] for f in (report.get("failures") or [])[:3]]
    fallback = report.get("fallback")
    if isinstance(fallback, dict) and fallback.get("reason"):
        out.append(f"fallback: {fallback['reason']}")
    elif isinstance(fallback, str):
        out.append(f"fallback: {fallback}")
    return out


def _case(cfg: BenchConfig, record: dict) -> dict:
    m, rep, valid, verdict = run_and_validate(cfg, "diff-drive", record, DIFF_DRIVE_SEED,
                                              DIFF_DRIVE_TIMEOUT_S)
    row = {"name": record["name"], "layout": record["family"], "robots": record["robots"],
           "motions": record["motions"], "returncode": m.returncode,
           "feasible": rep.get("feasible"), "valid": valid,
           "solved": bool(rep.get("feasible")) and valid,
           "method": rep.get("method", "coevolution"),
           "epochs_to_feasible": rep.get("epochs_to_feasible"), "cost": rep.get("cost"),
           "violation": rep.get("violation"), **arrival_gap(rep),
           "cpu_s": m.cpu_s, "wall_s": m.wall_s, "reasons": failure_reasons(rep),
           "violations": [v for v in verdict if v.startswith("violation")][:5],
           "error": None if m.returncode in (0, 3) else m.stderr_tail[-800:]}
    cfg.note(f"diff-drive {record['name']}: solved {row['solved']} by {row['method']} "
             f"(feasible {row['feasible']}, valid {valid}), wall {m.wall_s:.1f} s"
             + (f"; {row['reasons'][0]}" if row["reasons"] else ""))
    return row


def diff_drive_summary(rows: list[dict]) -> dict:
    """Per layout: instances, solved, wall and CPU time, arrival over the lower bound of the
    solved (median, 90th percentile, worst), and how many robots turned or reversed."""
    from ..diff_drive_family import LAYOUTS

    summary = {}
    for layout in LAYOUTS:
        mine = [r for r in rows if r["layout"] == layout]
        if not mine:
            continue
        solved = [r for r in mine if r["solved"]]
        summary[layout] = {
            "instances": len(mine), "solved": len(solved), "rate": len(solved) / len(mine),
            "robots": sorted({r["robots"] for r in mine}),
            "by_coevolution": sum(1 for r in solved if r["method"] == "coevolution"),
            "wall_s": stats(r["wall_s"] for r in mine),
            "cpu_s": stats(r["cpu_s"] for r in mine),
            "arrival_over_bound": gap_stats(r.get("arrival_over_bound") for r in solved),
            "start_turns": sum(r["motions"]["start_turns"] for r in mine),
            "goal_turns": sum(r["motions"]["goal_turns"] for r in mine),
            "reverse_drives": sum(r["motions"]["reverse_drives"] for r in mine),
            "robots_total": sum(r["robots"] for r in mine),
            "errors": sum(1 for r in mine if r["error"]),
        }
    return summary
