"""`mapp`: run, validate, scenarios, import (docs/formats.md, commands)."""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from common.plans.plan import PlanError, read_plan
from common.world.scenario import ScenarioError, builtin_names, load_scenario, scenario_from_dict

from coordinator.exit_codes import (EXIT_ERROR, EXIT_EXECUTION, EXIT_INFEASIBLE,  # noqa: F401
                                    EXIT_OK, EXIT_USAGE)
EXIT_VALIDATE_INTERNAL = 5   # `mapp validate` failed itself (a bug): not a verdict on the plan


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
    from . import transports
    run.add_argument("--transport", choices=transports.names(), default="zenoh",
                     help="; ".join(transports.help_lines()))
    from .arguments import finite
    run.add_argument("--agent-wait", type=finite, default=60.0,
                     help="seconds to wait for the agents and trackers to be ready (> 0)")
    from .ros2 import add_run_arguments
    add_run_arguments(run)
    val = sub.add_parser("validate", help="check a plan densely against its scenario")
    val.add_argument("plan")
    val.add_argument("--scenario", help="scenario file or name (default: the one in the plan)")
    sub.add_parser("scenarios", help="list the built-in scenarios")
    from .importers import add_import_parser
    add_import_parser(sub)
    from .service.commands import add_service_parsers
    add_service_parsers(sub)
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
        if args.command != "run":   # serve, submit, jobs, result, cancel
            from .service.commands import run_command
            return run_command(args)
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
    from common.plans.validate import PlanUncheckable, validate_plan
    try:
        plan = read_plan(args.plan)
        if args.scenario:
            scenario = load_scenario(args.scenario)
        elif "scenario" not in plan:
            raise PlanError(f"{args.plan}: scenario: missing (give the scenario with --scenario)")
        else:
            scenario = scenario_from_dict(plan["scenario"], file=f"{args.plan} (scenario)")
        try:
            report = validate_plan(plan, scenario)
        except PlanUncheckable as exc:   # raised before the time grid is allocated
            raise PlanError(f"{args.plan}: {exc}") from None
    except (PlanError, ScenarioError) as exc:
        print(f"mapp validate: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except Exception as exc:   # noqa: BLE001 - a crash must not read as a verdict (exit 1)
        print(f"mapp validate: internal error, no verdict: {type(exc).__name__}: "
              f"{str(exc)[:300]}", file=sys.stderr)
        return EXIT_VALIDATE_INTERNAL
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
        from .transports import transport
        refusal = getattr(transport(args.transport), "refusal", None)
        problem = refusal(scenario, args, track) if refusal else None
        if problem:   # e.g. more worker processes than this machine holds
            raise ScenarioError(str(args.scenario), "robots", problem)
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
    from common.planner.preflight import notes
    for line in notes(scenario):
        progress.note(f"mapp run: note: {line}")
    from common import compiled
    problem = compiled.unavailable()   # before any process starts
    if problem:
        print(f"mapp run: {problem}", file=sys.stderr)
        return EXIT_ERROR
    try:
        from .transports import transport
        result = transport(args.transport).run(scenario, args, progress, started, out, track,
                                               ros2)
    except RuntimeError as exc:
        progress.note(f"mapp run: {exc}")
        return EXIT_ERROR
    except OSError as exc:   # e.g. the disk filled up while writing
        progress.note(f"mapp run: cannot write the outputs in {out}: {exc}")
        return EXIT_ERROR
    from .run_outcome import run_outcome
    return run_outcome(result, out, progress, started, figures=not args.no_figures)


def entry() -> None:
    """The `mapp` command: main(), then the process ends without the interpreter's teardown
    (common.process.exit_now); main() returns only once outputs and sessions are closed."""
    from common.process import exit_now
    exit_now(main())


if __name__ == "__main__":
    entry()
