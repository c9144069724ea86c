"""What a finished run says on stderr (the verdict, the fallback, where it still fails, the
tracking line) and its exit code: for `mapp run` and for a job of `mapp serve` alike."""
from __future__ import annotations

import time
from pathlib import Path

from coordinator.exit_codes import EXIT_INFEASIBLE, EXIT_OK


def run_outcome(result, out: Path, progress, started: float, *, figures: bool,
                prog: str = "mapp run") -> int:
    """What `mapp run` (or `prog`: a job of `mapp serve`) says about a finished run on stderr,
    and its exit code."""
    from .execution_report import tracking_line
    from .pipeline import execution_exit, time_words
    feasible = result.feasible
    # the co-evolution's own plan's verdict (kept under `coevolution` when the fallback won)
    check = (result.plan.get("coevolution") or result.plan).get("dense_check") or {}
    if result.coevo.feasible and check.get("violations"):
        progress.note(f"{prog}: the planner's solution fails the dense check: "
                      f"{check['violations'][0]}")
    elif feasible and not result.coevo.feasible and "sequential" not in result.plan:
        progress.note(f"{prog}: the dense check passes the plan although the planner's own "
                      "check, with its margins, still counts a violation")
    if "sequential" in result.plan:
        seq = result.plan["sequential"]
        replanned = seq["replanned"]
        kept = len(result.plan["robots"]) - len(replanned)
        progress.note(f"{prog}: the co-evolution ended without a feasible plan (violation "
                      f"{result.coevo.violation:.4g}, {len(result.report['coevolution']['failures'])}"
                      f" failures in report.json: coevolution); fallback: "
                      f"{', '.join(replanned)} follow{'s' if len(replanned) == 1 else ''} "
                      "the solvability certificate's witness "
                      f"instead, one at a time at v_min ({seq['moves']} moves, "
                      f"{seq['parked']} to parking circles)"
                      + (f", {'before' if seq.get('replanned_first') else 'after'} the {kept} "
                         "others, which keep their co-evolved paths" if kept else "")
                      + (", each leaving as early as it stays clear"
                         if seq.get("departures_compacted") else ""))
    elif result.plan.get("fallback"):
        progress.note(f"{prog}: {result.plan['fallback']}")
    progress.note(f"{'feasible' if feasible else 'NO feasible plan'}: cost {result.plan['cost']:.3f}, "
                  f"violation {result.plan['violation']:.4g}, first feasible epoch "
                  f"{result.coevo.epochs_to_feasible}{gap_words(result.report)}; wrote "
                  f"{out}/plan.json, report.json"
                  + (", paths.png, convergence.png" if figures else "")
                  + f" in {time.perf_counter() - started:.1f} s")
    spent = time_words(result.report.get("time") or {})
    if spent:
        progress.note(f"time: {spent}")
    if result.report.get("failures"):
        from .outputs import failure_lines
        progress.note("still failing (the dense check of mapp validate):")
        for line in failure_lines(result.report["failures"]):
            progress.note(line)
    if result.execution is not None:
        progress.note(tracking_line(result.execution_summary))
    code = execution_exit(result, prog, progress.note)   # EXIT_USAGE or EXIT_EXECUTION
    if code is not None:
        return code
    return EXIT_OK if feasible else EXIT_INFEASIBLE


def gap_words(report: dict) -> str:
    """The final line's words on the plan's summed arrival over its summed lower bound."""
    ratio = (report.get("lower_bound") or {}).get("ratio")
    if ratio is None:
        return ""
    return f", arrival {ratio:.3f} x its lower bound"
