"""`mapp-coordinator`: Algorithm 1's outer loop over zenoh, for a cluster.

Agents (`mapp-agent`) connect to the same zenoh network with the same --run-id, in any order
and on any host; the coordinator waits for one per robot, plans, tracks the plan with the run's
`mapp-tracker` processes and writes plan.json and report.json (plus figures). `mapp run` goes
through the same pipeline with an embedded router and local workers.
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path


from common.planner import checkpoint
from common.planner.coevolution import Coevolution
from common.world.model import Scenario
from common.world.scenario import ScenarioError
from common.wire import protocol as P
from common.wire.session import config_from_env_and_args
from common.wire.zenoh_bus import ZenohBus, open_bus

from .arguments import (add_planner_arguments, add_tracking_arguments, finite,
                        load_planned_scenario)
from .execution_report import tracking_line
from .outputs import default_output_folder, failure_lines, output_folder_problem
from .pipeline import RunResult, TrackSettings, execution_exit, run_pipeline, track_settings
from .planning import agent_pool, coordinator_presence
from .pool import PoolError
from .progress import Progress, budget
from .tracker_pool import BusTrackerPool, TrackingError


def run_cluster(bus: ZenohBus, run_id: str, scenario: Scenario,
                track: TrackSettings | None, out: Path, *, progress: Progress, started: float,
                agent_wait: float, coevo: Coevolution | None, checkpoint_path: Path,
                figures: bool) -> RunResult:
    """The pipeline with the run's agents and trackers. The agents are told to stop only once
    the files are written: a deployment that ends when the first worker exits (compose's
    --exit-code-from) then has the outputs already."""
    from . import planning   # looked up at call time: benchmarks/zrun.py wraps plan_over_zenoh
    events: list[str] = []

    def event(text: str) -> None:
        events.append(text)
        progress.note(text)

    with agent_pool(bus, run_id, scenario, agent_wait=agent_wait, on_event=event) as pool:
        return run_pipeline(
            lambda: planning.plan_over_zenoh(pool, scenario, progress=progress, events=events,
                                             coevo=coevo, checkpoint_path=checkpoint_path),
            scenario, out, settings=track, started=started, progress=progress,
            trackers=BusTrackerPool(bus, run_id, wait=agent_wait), figures=figures)


def parse_args(argv):
    p = argparse.ArgumentParser(prog="mapp-coordinator", description=__doc__.splitlines()[0])
    add_planner_arguments(p)
    add_tracking_arguments(p)
    p.add_argument("--run-id", default=os.environ.get("MAPP_RUN_ID", "default"))
    p.add_argument("--connect", action="append", help="zenoh endpoint, e.g. tcp/router:7447")
    p.add_argument("--listen", action="append", help="zenoh endpoint to listen on")
    p.add_argument("--config", help="zenoh config file (json5)")
    p.add_argument("--mode", default=None, choices=["client", "peer", "router"],
                   help="zenoh mode (default: the config file's, else client)")
    p.add_argument("--agent-wait", type=finite, default=120.0,
                   help="seconds to wait for an agent per robot")
    p.add_argument("--checkpoint", help="checkpoint file (default OUT/checkpoint.json)")
    p.add_argument("--resume", action="store_true",
                   help="continue from the checkpoint instead of starting afresh")
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    started = time.perf_counter()
    if not P.RUN_ID.match(args.run_id):
        print(f"mapp-coordinator: --run-id: {args.run_id!r} must match [A-Za-z0-9_-]{{1,64}}",
              file=sys.stderr)
        return 2
    try:
        scenario = load_planned_scenario(args)
        track = track_settings(args)
    except ScenarioError as exc:
        print(f"mapp-coordinator: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out) if args.out else default_output_folder(scenario.name)
    problem = output_folder_problem(out)
    if problem:
        print(f"mapp-coordinator: {problem}", file=sys.stderr)
        return 2
    from common.planner.warmup import CompiledUnavailable, warm
    try:
        warm()   # the coordinator evaluates complete solutions with the same kernels
    except CompiledUnavailable as exc:
        print(f"mapp-coordinator: {exc}", file=sys.stderr)
        return 1
    try:
        config = config_from_env_and_args(args.connect, args.listen, args.config, args.mode)
    except Exception as exc:
        print(f"mapp-coordinator: bad zenoh configuration: {exc}", file=sys.stderr)
        return 2
    progress = Progress(scenario.planner.epochs, len(scenario.robots))
    progress.note(f"mapp-coordinator {scenario.name}: {len(scenario.robots)} robots, seed "
                  f"{scenario.planner.seed}, schedule {scenario.planner.schedule}, "
                  f"{budget(scenario.planner)}")
    checkpoint_path = Path(args.checkpoint) if args.checkpoint else out / "checkpoint.json"
    try:
        coevo = resumed(args, scenario, checkpoint_path, progress)
    except checkpoint.CheckpointError as exc:
        print(f"mapp-coordinator: --resume: {exc}", file=sys.stderr)
        return 2
    try:
        with open_bus(config) as bus, coordinator_presence(bus, args.run_id):
            result = run_cluster(bus, args.run_id, scenario, track, out, progress=progress,
                                 started=started, agent_wait=args.agent_wait, coevo=coevo,
                                 checkpoint_path=checkpoint_path, figures=not args.no_figures)
    except (PoolError, TrackingError) as exc:
        print(f"mapp-coordinator: {exc}", file=sys.stderr)
        return 1
    except OSError as exc:
        print(f"mapp-coordinator: cannot write the outputs in {out}: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("mapp-coordinator: interrupted", file=sys.stderr)
        return 1
    if result.execution is not None:
        progress.note(tracking_line(result.execution_summary))
    progress.note(f"wrote {out}/plan.json ({'feasible' if result.feasible else 'infeasible'})")
    for line in failure_lines(result.report.get("failures") or []):
        progress.note(line)
    code = execution_exit(result, "mapp-coordinator", progress.note)
    return 0 if code is None else code


def resumed(args, scenario: Scenario, checkpoint_path: Path,
            progress: Progress) -> Coevolution | None:
    """The checkpointed co-evolution with --resume (CheckpointError if unusable), else None."""
    if not args.resume:
        return None
    coevo = checkpoint.load(checkpoint_path, scenario)
    progress.note(f"resuming after epoch {coevo.epoch} from {checkpoint_path}")
    return coevo


def entry() -> None:
    """The `mapp-coordinator` command: main(), then the process ends without the interpreter's teardown
    (common.process.exit_now); main() returns only once outputs and sessions are closed."""
    from common.process import exit_now
    exit_now(main())


if __name__ == "__main__":
    entry()
