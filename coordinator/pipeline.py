"""One run, the same stages for `mapp run` and `mapp-coordinator`: plan (the dense check
decides "feasible", once, in build_plan), track, then build the report once and write it."""
from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from common.planner.coevolution import Coevolution
from common.world.model import Scenario
from common.process import peak_rss_mb
from common.world.scenario import ScenarioError
from common.tracking.execution import Execution
from common.plans.motions import finish_time
from common.tracking.from_plan import (TrackOptions, margin_problems,
                                       safe_disturbance)

from .execution_report import execution_failure
from .outputs import build_plan, build_report, write_outputs
from .tracker_pool import InProcessTrackers, TrackerPool


@dataclass
class RunResult:
    """A run as it goes through the stages: the plan, how it was made, its execution."""
    coevo: Coevolution
    plan: dict
    transport: str
    agents: list[dict]
    coordinator: dict                 # this process: pid, peak memory, CPU seconds
    dropped: dict = field(default_factory=dict)
    events: list[str] = field(default_factory=list)
    messages: dict | None = None      # transport statistics (zenoh)
    extra: dict = field(default_factory=dict)   # more report fields (e.g. a benchmark's)
    execution_summary: dict | None = None       # the report's `execution` block
    execution: Execution | None = None
    refusal: str | None = None        # why tracking was refused (safety margin)
    report: dict | None = None        # built once, by finish_run
    seconds: dict = field(default_factory=dict)   # stage -> wall seconds (time_spent)

    @property
    def feasible(self) -> bool:
        return self.plan["feasible"]

    @property
    def execution_failure(self) -> str | None:
        """Why the tracked execution failed (None: it succeeded, or there was none)."""
        if self.execution is None:
            return None
        return execution_failure(self.execution_summary)


def execution_exit(result: RunResult, prog: str, note: Callable[[str], None]) -> int | None:
    """The exit code a run's execution gives (docs/formats.md): 2 when the disturbance was
    refused, 4 when the tracked execution failed, None otherwise."""
    if result.refusal:
        note(f"{prog}: not tracked: {result.refusal}")
        return 2
    if result.execution_failure:
        note(f"{prog}: execution failed: {result.execution_failure}")
        return 4
    return None


def planned(coevo: Coevolution, *, transport: str, agents: list[dict], dropped: dict | None = None,
            events: list[str] | None = None, messages: dict | None = None) -> RunResult:
    """The result of the planning stage: the plan (dense-checked) of a finished co-evolution."""
    began = time.perf_counter()
    plan = build_plan(coevo)
    checked = time.perf_counter() - began
    coordinator = {"pid": os.getpid(), "max_rss_mb": peak_rss_mb(), "cpu_s": time.process_time()}
    return RunResult(coevo, plan, transport, agents, coordinator, dict(dropped or {}),
                     list(events or []), messages, seconds={"check": checked})


def time_spent(result: RunResult) -> dict:
    """report.json's `time`: where a run's wall time went, in seconds (docs/formats.md)."""
    s = result.seconds
    history = result.coevo.history
    epochs = history[-1].wall_s if history else 0.0
    budgeted = result.coevo.scenario.planner.epochs
    within = next((h.wall_s for h in reversed(history) if h.epoch <= budgeted), 0.0)
    return {"planning_s": s.get("planning"),
            "start_s": None if "planning" not in s else max(
               0.0, s["planning"] - epochs - s.get("check", 0.0)),
            "epochs_s": epochs,
            "extra_epochs_s": epochs - within,
            "check_s": s.get("check"),
            "tracking_s": s.get("tracking")}


def time_words(spent: dict) -> str:
    """The progress line's words for time_spent: the stages that took any time."""
    names = (("start_s", "start-up"), ("epochs_s", "epochs"), ("extra_epochs_s", "of them extra"),
             ("check_s", "dense check and fallback"), ("tracking_s", "tracking"))
    parts = [f"{label} {spent[key]:.2f} s" for key, label in names
             if spent.get(key) is not None and (key != "extra_epochs_s" or spent[key] > 0)]
    return ", ".join(parts)


# --- the tracking stage ----------------------------------------------------------------------
@dataclass
class TrackSettings:
    disturbance: float | None
    mode: str
    schedule_keeping: bool
    gif: bool
    time_scale: float = 0.0


def track_settings(args) -> TrackSettings | None:
    """The tracking flags (add_tracking_arguments), checked; None with --no-track."""
    if args.disturbance is not None and not args.disturbance >= 0:
        raise ScenarioError("<command line>", "--disturbance", "must be >= 0 (m/s)")
    if not args.time_scale >= 0:
        raise ScenarioError("<command line>", "--time-scale", "must be >= 0")
    if args.no_track:
        return None
    return TrackSettings(args.disturbance, args.disturbance_mode, args.schedule_keeping,
                         args.gif, args.time_scale)


class MarginError(ValueError):
    """The plan cannot be tracked as asked: its safety radii do not cover the requested
    disturbance, or its execution would be beyond common.world.limits."""


def tracking_size_problem(n: int, t_max: float) -> str | None:
    """Why tracking n robots for t_max seconds is beyond the limits (its record, n x steps,
    and its separation check, pairs x steps), or None."""
    from common.tracking.defaults import DEFAULT_DT
    from common.world import limits
    steps = t_max / DEFAULT_DT
    cause = f"{n} robots x {limits.size_text(round(steps))} steps of {DEFAULT_DT:g} s"
    reason = (limits.exceeded("tracked_robot_steps", n * steps, cause, "make")
              or limits.exceeded("tracked_pair_steps", n * (n - 1) / 2 * steps, cause, "make"))
    return reason and f"{reason} (--no-track plans without tracking)"


def track_options(plan: dict, scenario: Scenario, disturbance: float | None, *,
                  mode: str = "random", schedule_keeping: bool = False,
                  time_scale: float = 0.0, shared_clock: bool = True) -> TrackOptions:
    """The options of a plan's execution; MarginError if the margins do not cover Du (None:
    the largest Du they cover)."""
    entries = {r["id"]: r for r in plan["robots"]}
    speeds = [entries[r.id]["speed"] for r in scenario.robots]
    # the entries: a diff-drive robot's turns on the spot drift too (from_plan.turn_seconds)
    safe = safe_disturbance(list(scenario.robots), speeds, shared_clock=shared_clock,
                            entries=entries)
    du = safe if disturbance is None else disturbance
    problems = margin_problems(list(scenario.robots), speeds, du, shared_clock=shared_clock,
                               entries=entries)
    if problems:
        raise MarginError("; ".join(problems) + f" (largest safe Du for this plan: {safe:.4f} m/s)")
    horizon = max(finish_time(r) for r in plan["robots"])   # arrivals, or goal turns' ends
    # trackers run a few per cent late under a disturbance: room for that on long plans
    t_max = horizon + max(10.0, 0.1 * horizon)
    problem = tracking_size_problem(len(scenario.robots), t_max)
    if problem:
        raise MarginError(problem)
    return TrackOptions(disturbance=du, mode=mode, t_max=t_max, seed=plan["seed"],
                        schedule_keeping=schedule_keeping, time_scale=time_scale,
                        shared_clock=shared_clock)


def track(result: RunResult, scenario: Scenario, settings: TrackSettings | None,
          trackers: TrackerPool | None = None, progress=None) -> RunResult:
    """Execute a feasible plan (in process without `trackers`); refuse a disturbance the
    margins do not cover. Nothing without settings (--no-track) or a feasible plan."""
    if settings is None or not result.feasible:
        return result
    try:
        options = track_options(result.plan, scenario, settings.disturbance, mode=settings.mode,
                                schedule_keeping=settings.schedule_keeping,
                                time_scale=settings.time_scale)
    except MarginError as exc:
        result.refusal = str(exc)
        result.execution_summary = {"refused": str(exc)}
        return result
    if progress is not None:
        progress.note(f"tracking {len(scenario.robots)} robots: Du = {options.disturbance:.4f} m/s "
                      f"({options.mode}), {options.t_max:.0f} s of motion"
                      + (" in lockstep" if options.time_scale <= 0 else
                         f" at {options.time_scale:g}x real time"))
    trackers = trackers or InProcessTrackers()
    began = time.perf_counter()
    result.execution_summary, result.execution = trackers.execute(result.plan, scenario, options)
    result.seconds["tracking"] = time.perf_counter() - began
    result.dropped.update(trackers.dropped_messages())
    return result


# --- the report and the files ----------------------------------------------------------------
def finish_run(result: RunResult, scenario: Scenario, out: Path, *, started: float,
               figures: bool = True, gif: bool = False) -> RunResult:
    """Build the report once, from the finished result, and write plan.json, report.json and
    the figures."""
    result.report = build_report(
        result.coevo, result.plan, agents=result.agents, started=started,
        transport=result.transport, dropped=result.dropped, events=result.events,
        messages=result.messages, coordinator=result.coordinator,
        execution=result.execution_summary, extra={**result.extra, "time": time_spent(result)})
    write_outputs(out, result.plan, result.report)
    if figures:
        write_figures(result, scenario, out, gif=gif)
    return result


def write_figures(result: RunResult, scenario: Scenario, out: Path, *, gif: bool = False) -> None:
    """paths.png, convergence.png and, when tracked, execution.png (and execution.gif)."""
    from .figures import plot_convergence, plot_paths
    plot_paths(result.plan, scenario, out / "paths.png", failures=result.report.get("failures"))
    plot_convergence(result.report["history"], out / "convergence.png",
                     title=f"{scenario.name}: convergence (seed {scenario.planner.seed}, "
                           f"{result.coevo.schedule})")
    if result.execution is not None:
        from .execution_figures import write_execution_figure, write_execution_gif
        write_execution_figure(result.execution, result.plan, scenario, out / "execution.png")
        if gif:
            write_execution_gif(result.execution, result.plan, scenario, out / "execution.gif")


def run_pipeline(plan: Callable[[], RunResult], scenario: Scenario, out: Path, *,
                 settings: TrackSettings | None, started: float, progress,
                 trackers: TrackerPool | None = None, planned_hook: Callable[[], None] | None = None,
                 figures: bool = True) -> RunResult:
    """plan() -> track -> report and files. `planned_hook()` runs between planning and
    tracking (`mapp run` lets its agents go there; the cluster keeps them until the files
    are written: a deployment may end as soon as they exit)."""
    result = plan()
    # from the command's start: a zenoh run starts its router and agents before plan()
    result.seconds["planning"] = time.perf_counter() - started
    if planned_hook is not None:
        planned_hook()
    gif = settings is not None and settings.gif
    try:
        track(result, scenario, settings, trackers, progress)
    except BaseException:
        # a failed or interrupted execution does not lose the plan
        finish_run(result, scenario, out, started=started, figures=figures, gif=gif)
        raise
    return finish_run(result, scenario, out, started=started, figures=figures, gif=gif)
