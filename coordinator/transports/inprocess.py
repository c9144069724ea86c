"""`mapp run --transport inprocess`: the reference driver, every agent an object in this
process and tracking in process."""
from __future__ import annotations

from pathlib import Path

HELP = "the reference driver: every agent an object in this process"


def run(scenario, args, progress, started: float, out: Path, track, ros2):
    """The reference driver: every agent an object in this process, tracking in process."""
    from coordinator.pipeline import run_pipeline
    from coordinator.planning import compile_evaluator, plan_inprocess
    problem = compile_evaluator(progress)
    if problem:
        raise RuntimeError(problem)
    return run_pipeline(lambda: plan_inprocess(scenario, progress), scenario, out,
                        settings=track, started=started, progress=progress,
                        figures=not args.no_figures)
