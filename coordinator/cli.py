"""`mapp`: run, validate, scenarios, import (docs/formats.md, commands)."""
from __future__ import annotations

import argparse
import os
import re
import sys
import time
from pathlib import Path

from common.plans.plan import PlanError, read_plan
from common.world.scenario import ScenarioError, builtin_names, load_scenario, scenario_from_dict

EXIT_OK, EXIT_ERROR, EXIT_USAGE, EXIT_INFEASIBLE = 0, 1, 2, 3
EXIT_EXECUTION = 4   # tracked, and the execution failed: body overlap, outside a tube, fault stop


class Parser(argparse.ArgumentParser):
    def error(self, message):  # argparse exits with 2 as well; keep its message format
        self.print_usage(sys.stderr)
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    from .arguments import add_planner_arguments, add_tracking_arguments
    p = Parser(prog="mapp", description="Co-evolutionary multi-robot path planning over zenoh.")
    sub = p.add_subparsers(dest="command", required=True, parser_class=Parser)
    run = sub.add_parser("run", help="plan (and track) a scenario on this machine")
    add_planner_arguments(run)
    add_tracking_arguments(run)
    run.add_argument("--transport", choices=list(TRANSPORTS), default="zenoh",
                     help="zenoh: agent processes (default); inprocess: the reference driver")
    run.add_argument("--agent-wait", type=float, default=60.0)
    from .ros2 import add_run_arguments
    add_run_arguments(run)
    val = sub.add_parser("validate", help="check a plan densely against its scenario")
    val.add_argument("plan")
    val.add_argument("--scenario", help="scenario file or name (default: the one in the plan)")
    sub.add_parser("scenarios", help="list the built-in scenarios")
    from .importers import add_import_parser
    add_import_parser(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        if args.command == "scenarios":
            return cmd_scenarios()
        if args.command == "validate":
            return cmd_validate(args)
        if args.command == "import":
            from .importers import cmd_import
            return cmd_import(args)
        return cmd_run(args)
    except KeyboardInterrupt:
        print("mapp: interrupted; all processes stopped", file=sys.stderr)
        return EXIT_ERROR


def cmd_scenarios() -> int:
    for name in builtin_names():
        s = load_scenario(name)
        print(f"{name:12s} {len(s.robots)} robots, {len(s.obstacles)} obstacles, "
              f"workspace {s.workspace.width:g} x {s.workspace.height:g} m")
    return EXIT_OK


def cmd_validate(args) -> int:
    from common.plans.validate import validate_plan
    try:
        plan = read_plan(args.plan)
        if args.scenario:
            scenario = load_scenario(args.scenario)
        elif "scenario" not in plan:
            raise PlanError(f"{args.plan}: scenario: missing (give the scenario with --scenario)")
        else:
            scenario = scenario_from_dict(plan["scenario"], file=f"{args.plan} (scenario)")
    except (PlanError, ScenarioError) as exc:
        print(f"mapp validate: {exc}", file=sys.stderr)
        return EXIT_USAGE
    report = validate_plan(plan, scenario)
    for v in report.violations:
        print(f"violation [{v.kind}] {v.message}")
    clearance = min(report.min_clearance.values(), default=float("nan"))
    curvature = max(report.max_curvature_ratio.values(), default=float("nan"))
    print(f"{args.plan}: {len(report.violations)} violation(s); min clearance {clearance:.4f} m, "
          f"min separation {report.min_separation:.4f} m, "
          f"max curvature {100 * curvature:.1f}% of the bound")
    print("feasible" if report.feasible else "NOT feasible")
    return EXIT_OK if report.feasible else EXIT_ERROR


def cmd_run(args) -> int:
    from .arguments import load_planned_scenario
    from .pipeline import track_settings
    started = time.perf_counter()
    try:
        scenario = load_planned_scenario(args)
        from .ros2 import run_settings
        ros2 = run_settings(args, scenario)
        track = track_settings(args)
    except ScenarioError as exc:
        print(f"mapp run: {exc}", file=sys.stderr)
        return EXIT_USAGE
    from .outputs import default_output_folder, output_folder_problem
    out = Path(args.out) if args.out else default_output_folder(scenario.name)
    problem = output_folder_problem(out)
    if problem:
        print(f"mapp run: {problem}", file=sys.stderr)
        return EXIT_USAGE
    from .progress import Progress, budget
    progress = Progress(scenario.planner.epochs, len(scenario.robots))
    progress.note(f"mapp run {scenario.name}: {len(scenario.robots)} robots, seed "
                  f"{scenario.planner.seed}, schedule {scenario.planner.schedule}, "
                  f"{budget(scenario.planner)}, transport {args.transport}")
    from common.planner.pose_ends import tight_poses
    for line in tight_poses(scenario):
        progress.note(f"mapp run: note: {line}")
    from common import compiled
    problem = compiled.unavailable()   # before any process starts
    if problem:
        print(f"mapp run: {problem}", file=sys.stderr)
        return EXIT_ERROR
    try:
        result = TRANSPORTS[args.transport](scenario, args, progress, started, out, track,
                                            ros2)
    except RuntimeError as exc:
        progress.note(f"mapp run: {exc}")
        return EXIT_ERROR
    except OSError as exc:   # e.g. the disk filled up while writing
        progress.note(f"mapp run: cannot write the outputs in {out}: {exc}")
        return EXIT_ERROR
    return run_outcome(result, out, progress, started, figures=not args.no_figures)


def run_inprocess(scenario, args, progress, started: float, out: Path, track, ros2):
    """The reference driver: every agent an object in this process, tracking in process."""
    from .pipeline import run_pipeline
    from .planning import plan_inprocess
    problem = compile_evaluator(progress)
    if problem:
        raise RuntimeError(problem)
    return run_pipeline(lambda: plan_inprocess(scenario, progress), scenario, out,
                        settings=track, started=started, progress=progress,
                        figures=not args.no_figures)


def run_over_zenoh(scenario, args, progress, started: float, out: Path, track, ros2):
    """Agent (and tracker) processes on a local zenoh router, or the one at --connect."""
    return run_embedded(scenario, progress, started, out, args.agent_wait, track,
                        on_ready=None if args.no_figures else preload_figures,
                        figures=not args.no_figures, connect=args.connect,
                        tracker_args=ros2.worker_args() if ros2 else None)


# `mapp run --transport NAME`: how a run plans and tracks, (scenario, args, progress, started,
# out, track settings, ROS 2 settings) -> RunResult. A new transport is its function here.
TRANSPORTS = {"zenoh": run_over_zenoh, "inprocess": run_inprocess}


def run_outcome(result, out: Path, progress, started: float, *, figures: bool) -> int:
    """What `mapp run` says about a finished run on stderr, and its exit code."""
    from .execution_report import tracking_line
    from .pipeline import execution_exit
    feasible = result.feasible
    # the co-evolution's own plan's verdict (kept under `coevolution` when the fallback won)
    check = (result.plan.get("coevolution") or result.plan).get("dense_check") or {}
    if result.coevo.feasible and check.get("violations"):
        progress.note(f"mapp run: the planner's solution fails the dense check: "
                      f"{check['violations'][0]}")
    elif feasible and not result.coevo.feasible and "sequential" not in result.plan:
        progress.note("mapp run: the dense check passes the plan although the planner's own "
                      "check, with its margins, still counts a violation")
    if "sequential" in result.plan:
        seq = result.plan["sequential"]
        replanned = seq["replanned"]
        kept = len(result.plan["robots"]) - len(replanned)
        progress.note(f"mapp run: the co-evolution ended without a feasible plan (violation "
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
        progress.note(f"mapp run: {result.plan['fallback']}")
    progress.note(f"{'feasible' if feasible else 'NO feasible plan'}: cost {result.plan['cost']:.3f}, "
                  f"violation {result.plan['violation']:.4g}, first feasible epoch "
                  f"{result.coevo.epochs_to_feasible}; wrote {out}/plan.json, report.json"
                  + (", paths.png, convergence.png" if figures else "")
                  + f" in {time.perf_counter() - started:.1f} s")
    if result.report.get("failures"):
        from .outputs import failure_lines
        progress.note("still failing (the dense check of mapp validate):")
        for line in failure_lines(result.report["failures"]):
            progress.note(line)
    if result.execution is not None:
        progress.note(tracking_line(result.execution_summary))
    code = execution_exit(result, "mapp run", progress.note)   # EXIT_USAGE or EXIT_EXECUTION
    if code is not None:
        return code
    return EXIT_OK if feasible else EXIT_INFEASIBLE


def compile_evaluator(progress) -> str | None:
    """Compile the evaluator (or load it from numba's cache) before any agent loads it, so that
    the agents load it instead of each compiling it; a reason where it cannot run here."""
    from common.planner.warmup import CompiledUnavailable, warm
    began = time.perf_counter()
    try:
        cold = warm()
    except CompiledUnavailable as exc:
        return str(exc)
    if cold:
        progress.note(f"compiled the evaluator in {time.perf_counter() - began:.1f} s (once: "
                      f"cached in {os.environ.get('NUMBA_CACHE_DIR')})")
    return None


def preload_figures() -> None:
    """Import matplotlib (about 0.5 s) in the background once the agents plan: the coordinator
    mostly waits for them, and under the ring schedule a core is idle. (Not earlier: the agents'
    start-up needs both cores.) The figures' own import then waits for this one to finish. Not a
    daemon: a run that fails right after this exits once the import is done, not in the middle."""
    import importlib
    import threading
    threading.Thread(target=importlib.import_module, args=("coordinator.figures",),
                     name="preload-figures").start()


def run_embedded(scenario, progress, started, out: Path, agent_wait: float, track,
                 on_ready=None, figures: bool = True, connect: str | None = None,
                 tracker_args: list[str] | None = None):
    """The pipeline over an embedded zenoh router on a free loopback port (or the router at
    `connect`), one agent (and tracker, started with `tracker_args`) per robot. The agents are
    told to stop once the plan is made; the outputs are written while they exit."""
    from common.wire.session import free_port, make_config, open_session
    from . import planning   # looked up at call time: benchmarks/zrun.py wraps plan_over_zenoh
    from .pipeline import run_pipeline
    from .pool import PoolError
    from .tracker_pool import TrackingError, ZenohTrackerPool
    endpoint = connect or f"tcp/127.0.0.1:{free_port()}"
    # Run ids are [A-Za-z0-9_-]{1,64} (they are key segments); scenario names may be anything.
    name = re.sub(r"[^A-Za-z0-9_-]", "_", scenario.name)[:48]
    run_id = f"{name}-{os.getpid()}-{os.urandom(3).hex()}"
    config = (make_config("client", connect=[endpoint]) if connect else
              make_config("router", listen=[endpoint]))
    n = len(scenario.robots)
    if tracker_args and "--ros2" in tracker_args and not connect:
        progress.note(f"ROS 2 topics on the embedded router {endpoint} (--connect joins "
                      "rmw_zenohd's router instead)")
    with open_session(config) as session, planning.coordinator_presence(session, run_id):
        supervisors = start_workers(endpoint, run_id, n, out / "logs", progress,
                                    tracked=track is not None, tracker_args=tracker_args)

        def tick():
            for sup in supervisors:
                sup.check()

        events: list[str] = []

        def event(text: str) -> None:
            events.append(text)
            progress.note(text)

        tracker_pool = ZenohTrackerPool(session, run_id, wait=agent_wait, on_tick=tick)
        try:
            with planning.agent_pool(session, run_id, scenario, agent_wait=agent_wait,
                                     on_tick=tick, on_event=event,
                                     on_lost=lambda agent: supervisors[0].kill(agent.pid)) as pool:

                def agents_done() -> None:   # agents told to stop: no restarts from here
                    pool.close()
                    supervisors[0].stopping = True

                return run_pipeline(
                    lambda: planning.plan_over_zenoh(pool, scenario, progress=progress,
                                                     events=events, on_ready=on_ready,
                                                     checkpoint_path=out / "checkpoint.json"),
                    scenario, out, settings=track, started=started, progress=progress,
                    trackers=tracker_pool, planned_hook=agents_done, figures=figures)
        except (PoolError, TrackingError) as exc:
            raise RuntimeError(str(exc)) from exc
        finally:
            supervisors[0].stop()
            # Trackers are told to stop by an execution; without one (no feasible plan, a refused
            # disturbance, an error) they would wait out the grace period: end them now.
            for sup in supervisors[1:]:
                sup.stop(grace=5.0 if tracker_pool.told_stop else 0.0)


def start_workers(endpoint: str, run_id: str, n: int, logs: Path, progress, *, tracked: bool,
                  tracker_args: list[str] | None) -> list:
    """The agents, the compiled evaluator (compiled or loaded while they import; they load it
    once assigned), then for a tracked run the trackers (they load their kernels at start:
    only now is the cache full). Their supervisors, the agents' first."""
    supervisors = local_workers(endpoint, run_id, n, logs, on_event=progress.note)
    problem = compile_evaluator(progress)
    if problem:
        supervisors[0].stop(grace=0.0)
        raise RuntimeError(problem)
    if tracked:
        supervisors += local_workers(endpoint, run_id, n, logs, trackers=True,
                                     tracker_args=tracker_args, on_event=progress.note)
    return supervisors


def local_workers(endpoint: str, run_id: str, n: int, logs: Path, *, trackers: bool = False,
                  tracker_args: list[str] | None = None, on_event) -> list:
    """n agent processes (or trackers: for a tracked run they start before planning and wait,
    so that their start-up overlaps it), as one supervisor in a list."""
    from .local import AgentSupervisor
    kind = ({"module": "agent_worker.tracker_service", "extra_args": tracker_args} if trackers
            else {})
    return [AgentSupervisor(endpoint, run_id, n, logs, on_event=on_event, **kind)]


def entry() -> None:
    """The `mapp` command: main(), then the process ends without the interpreter's teardown
    (common.process.exit_now); main() returns only once outputs and sessions are closed."""
    from common.process import exit_now
    exit_now(main())


if __name__ == "__main__":
    entry()
