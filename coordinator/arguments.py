"""The command-line flags `mapp run` and `mapp-coordinator` share, and the scenario they give."""
from __future__ import annotations

import argparse

import math

from common.planner.sizes import check_run
from common.world.feasibility import Unplannable, check_plannable
from common.world.model import Scenario
from common.world.scenario import ScenarioError, load_scenario


def finite(text: str) -> float:
    """An argparse type: a finite number (nan and infinity are refused, exit 2)."""
    value = float(text)
    if not math.isfinite(value):
        raise ValueError(text)
    return value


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
    p.add_argument("--extra-epochs", type=int,
                   help="epochs run after --epochs, at 3x the evaluations (planner setting "
                        "extra_budget), while the plan fails the dense check (default 20; "
                        "0: the paper's fixed budget)")
    p.add_argument("--no-figures", action="store_true", help="skip paths.png/convergence.png")


def add_tracking_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--no-track", action="store_true",
                   help="plan only, do not dispatch the plan to trackers")
    p.add_argument("--disturbance", type=finite, default=None, metavar="DU",
                   help="bound of the trackers' velocity disturbance, m/s "
                        "(default: the largest the safety margin allows)")
    from common.tracking.disturbances import MODES
    p.add_argument("--disturbance-mode", choices=sorted(MODES), default="random",
                   help="random bounded disturbance, or worst case pushing away from the path")
    p.add_argument("--schedule-keeping", action="store_true",
                   help="trackers adjust speed within [v_min, v_max] to stay on schedule")
    p.add_argument("--gif", action="store_true", help="also write execution.gif")
    p.add_argument("--time-scale", type=finite, default=0.0,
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
    if args.extra_epochs is not None and args.extra_epochs < 0:
        raise ScenarioError("<command line>", "--extra-epochs", "must be >= 0")
    if args.seed is not None and args.seed < 0:
        raise ScenarioError("<command line>", "--seed", "must be >= 0")
    if getattr(args, "agent_wait", 1.0) <= 0:   # `mapp run` and `mapp-coordinator`
        raise ScenarioError("<command line>", "--agent-wait", "must be > 0 (seconds)")
    scenario = scenario.with_planner(seed=args.seed, schedule=args.schedule, epochs=args.epochs,
                                     evaluations=args.evaluations, extra_epochs=args.extra_epochs)
    check_run(scenario, str(args.scenario))   # what the run would allocate, before it starts
    return scenario
