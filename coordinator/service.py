"""`mapp-coordinator`: Algorithm 1's outer loop over zenoh, for a cluster.

Agents (`mapp-agent`) connect to the same zenoh network with the same --run-id, in any order
and on any host; the coordinator waits for one per robot, plans, and writes plan.json and
report.json (plus figures). `mapp run` uses the same code with an embedded router.
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import zenoh

from common import checkpoint
from common import protocol as P
from common.coevolution import Coevolution, run_coevolution
from common.feasibility import Unplannable, check_plannable
from common.model import Scenario
from common.plan import write_json
from common.process import peak_rss_mb
from common.scenario import ScenarioError, load_scenario
from common.zsession import config_from_env_and_args, open_session

from .checkpoint_writer import CheckpointWriter
from .outputs import (build_plan, build_report, default_output_folder, failure_lines,
                      output_folder_problem, write_outputs)
from .pool import PoolError, ZenohPool
from .tracking import TrackingError
from .progress import Progress


@dataclass
class RunResult:
    coevo: Coevolution
    plan: dict
    report: dict
    events: list[str] = field(default_factory=list)
    execution: object | None = None   # common.tracking.execution.Execution when tracked
    refusal: str | None = None        # why tracking was refused (safety margin)


@contextmanager
def coordinator_presence(session: zenoh.Session, run_id: str):
    """The coordinator's liveliness token: workers exit when it disappears."""
    token = session.liveliness().declare_token(P.coordinator_alive(run_id))
    try:
        yield
    finally:
        token.undeclare()


def plan_over_zenoh(session: zenoh.Session, run_id: str, scenario: Scenario, *,
                    progress: Progress, started: float, agent_wait: float = 60.0,
                    request_timeout: float = 600.0,
                    on_tick: Callable[[], None] | None = None,
                    on_lost: Callable | None = None, coevo: Coevolution | None = None,
                    checkpoint_path: Path | None = None,
                    before_close: Callable[[RunResult], None] | None = None,
                    on_ready: Callable[[], None] | None = None) -> RunResult:
    """Discover agents, run Algorithm 1 over zenoh, return the plan and report.

    `coevo` resumes a checkpointed run; `checkpoint_path` is written (atomically, by a
    background thread) after every epoch. `before_close(result)` runs before the agents are told to stop: a deployment that
    ends when the first worker exits (compose's --exit-code-from) then has the outputs already.
    `on_ready()` runs once every robot has a ready agent, as planning starts.
    """
    events: list[str] = []
    coevo = coevo or Coevolution(scenario)
    writer = CheckpointWriter(checkpoint_path) if checkpoint_path is not None else None

    def on_epoch(record) -> None:
        progress.epoch(record)
        if writer is not None:
            writer.save(coevo)

    def event(text: str) -> None:
        events.append(text)
        progress.note(text)

    pool = ZenohPool(session, run_id, scenario, agent_wait=agent_wait,
                     request_timeout=request_timeout, on_event=event, on_tick=on_tick,
                     on_lost=on_lost).open()
    # A resumed run's accepted curves must be fetchable by agents that never saw them.
    pool.accepted.update({(s.robot, s.version): s.curve for s in coevo.shared if s.version})
    try:
        pool.assign_all()
        if on_ready is not None:
            on_ready()
        run_coevolution(coevo, pool, on_epoch=on_epoch)
        plan = build_plan(coevo)
        report = build_report(coevo, plan, agents=pool.agent_entries(),
                              wall_s=time.perf_counter() - started, transport="zenoh",
                              dropped=pool.dropped, events=events)
        stats = pool.transport_stats()
        epochs = max(coevo.epoch + 1, 1)
        report["messages"] = {**stats, "epochs_including_init": epochs,
                              "messages_per_epoch": (stats["coordinator_messages_sent"]
                                                     + stats["agent_messages_sent"]) / epochs,
                              "bytes_per_epoch": (stats["coordinator_bytes_sent"]
                                                  + stats["agent_bytes_sent"]) / epochs}
        report["coordinator"] = {"pid": os.getpid(), "max_rss_mb": peak_rss_mb(),
                                 "cpu_s": time.process_time()}
        result = RunResult(coevo, plan, report, events)
        if before_close is not None:
            before_close(result)
    finally:
        pool.close()
        if writer is not None:
            writer.close()   # the last checkpoint is on disk when this returns
    return result


def write_run(out: Path, result: RunResult, scenario: Scenario, *, figures: bool = True,
              gif: bool = False) -> None:
    write_outputs(out, result.plan, result.report)
    if figures:
        from .figures import plot_convergence, plot_paths
        plot_paths(result.plan, scenario, out / "paths.png",
                   failures=result.report.get("failures"))
        plot_convergence(result.report["history"], out / "convergence.png",
                         title=f"{scenario.name}: convergence (seed {scenario.planner.seed}, "
                               f"{result.coevo.schedule})")
        write_execution_figures(out, result, scenario, gif=gif)


def write_execution_figures(out: Path, result: RunResult, scenario: Scenario, *,
                            gif: bool) -> None:
    """execution.png (and execution.gif) of a tracked run; nothing without an execution."""
    if result.execution is None:
        return
    from .tracking import write_execution_figure, write_execution_gif
    write_execution_figure(result.execution, result.plan, scenario, out / "execution.png")
    if gif:
        write_execution_gif(result.execution, result.plan, scenario, out / "execution.gif")


def add_planner_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", help="scenario file (.toml/.json) or built-in name")
    p.add_argument("--seed", type=int, help="seed of every random choice (default: the "
                   "scenario's, else 1)")
    p.add_argument("--out", help="output folder (default out/SCENARIO)")
    p.add_argument("--schedule", choices=["ring", "parallel"],
                   help="ring (the paper's, default): one robot after the other in a random "
                        "order per epoch; parallel: all at once, candidates then considered "
                        "best first")
    p.add_argument("--epochs", type=int, help="epochs after initialisation (paper: 20)")
    p.add_argument("--evaluations", type=int,
                   help="fitness evaluations per robot and epoch (paper: 1000)")
    p.add_argument("--no-figures", action="store_true", help="skip paths.png/convergence.png")


def add_tracking_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--no-track", action="store_true",
                   help="plan only, do not dispatch the plan to trackers")
    p.add_argument("--disturbance", type=float, default=None, metavar="DU",
                   help="bound of the trackers' velocity disturbance, m/s "
                        "(default: the largest the safety margin allows)")
    p.add_argument("--disturbance-mode", choices=["random", "worst"], default="random",
                   help="random bounded disturbance, or worst case pushing away from the path")
    p.add_argument("--schedule-keeping", action="store_true",
                   help="trackers adjust speed within [v_min, v_max] to stay on schedule")
    p.add_argument("--gif", action="store_true", help="also write execution.gif")
    p.add_argument("--time-scale", type=float, default=0.0,
                   help="trackers' clock: 0 lockstep as fast as possible (deterministic, "
                        "default), 1 real time, 10 ten times faster than real time")


def load_planned_scenario(args: argparse.Namespace) -> Scenario:
    """The scenario with command-line planner flags applied (validated like the file)."""
    scenario = load_scenario(args.scenario)
    try:   # what no plan can solve (a pose without room to turn, an unreachable goal)
        check_plannable(scenario)
    except Unplannable as exc:
        raise ScenarioError(str(args.scenario), exc.field, exc.reason) from None
    for name in ("epochs", "evaluations"):
        value = getattr(args, name)
        if value is not None and value < 1:
            raise ScenarioError("<command line>", f"--{name}", "must be >= 1")
    if args.seed is not None and args.seed < 0:
        raise ScenarioError("<command line>", "--seed", "must be >= 0")
    return scenario.with_planner(seed=args.seed, schedule=args.schedule, epochs=args.epochs,
                                 evaluations=args.evaluations)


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
    p.add_argument("--agent-wait", type=float, default=120.0,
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
    from .tracking import track_settings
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
    from common.kernels import CompiledUnavailable, warm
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
    checkpoint_path = Path(args.checkpoint) if args.checkpoint else out / "checkpoint.json"
    coevo = None
    if args.resume:
        try:
            coevo = checkpoint.load(checkpoint_path, scenario)
        except checkpoint.CheckpointError as exc:
            print(f"mapp-coordinator: --resume: {exc}", file=sys.stderr)
            return 2
        progress.note(f"resuming after epoch {coevo.epoch} from {checkpoint_path}")
    try:
        with open_session(config) as session, coordinator_presence(session, args.run_id):
            result = plan_over_zenoh(session, args.run_id, scenario, progress=progress,
                                     started=started, agent_wait=args.agent_wait, coevo=coevo,
                                     checkpoint_path=checkpoint_path,
                                     before_close=lambda r: write_run(
                                         out, r, scenario, figures=not args.no_figures))
            if track is not None:
                result = track_over_zenoh(session, args.run_id, result, scenario, track, out,
                                          progress=progress, wait=args.agent_wait,
                                          figures=not args.no_figures)
    except (PoolError, TrackingError) as exc:
        print(f"mapp-coordinator: {exc}", file=sys.stderr)
        return 1
    except OSError as exc:
        print(f"mapp-coordinator: cannot write the outputs in {out}: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("mapp-coordinator: interrupted", file=sys.stderr)
        return 1
    progress.note(f"wrote {out}/plan.json ({'feasible' if result.plan['feasible'] else 'infeasible'})")
    for line in failure_lines(result.report.get("failures") or []):
        progress.note(line)
    if result.refusal:
        progress.note(f"mapp-coordinator: not tracked: {result.refusal}")
        return 2
    if result.execution is not None:
        from .tracking import execution_failure
        failure = execution_failure(result.report["execution"])
        if failure:
            progress.note(f"mapp-coordinator: execution failed: {failure}")
            return 4   # docs/formats.md: a tracked execution that failed
    return 0


def track_over_zenoh(session: zenoh.Session, run_id: str, result: RunResult, scenario: Scenario,
                     track, out: Path, *, progress: Progress, wait: float,
                     figures: bool) -> RunResult:
    """The tracking stage of a cluster run: the plan goes to the run's mapp-tracker processes;
    the report (written once already, before the agents stopped, with the plan and its
    figures) is written again with the execution. A plan that is not feasible is not tracked."""
    from .tracking import TrackerPool, plan_and_track, tracking_line
    result = plan_and_track(result, scenario, track, TrackerPool(session, run_id, wait=wait),
                            progress=progress)
    if result.execution is None and not result.refusal:
        return result
    if result.execution is not None:
        progress.note(tracking_line(result.report["execution"]))
    write_json(out / "report.json", result.report)
    if figures:
        write_execution_figures(out, result, scenario, gif=track.gif)
    return result


if __name__ == "__main__":
    sys.exit(main())
