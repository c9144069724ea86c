"""Dispatching a final plan to `mapp-tracker` processes and collecting the execution."""
from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np
import zenoh

from common import protocol as P
from common.execution import TrackOptions, margin_problems, merge_records, safe_disturbance
from common.model import Scenario
from common.scenario import ScenarioError
from common.zsession import Inbox


class TrackingError(RuntimeError):
    pass


def track_inprocess(plan: dict, scenario: Scenario, options: TrackOptions):
    """The same execution without processes: every tracker simulated here, in lockstep."""
    from common.execution import make_tracker
    from common.tracking import simulate
    entries = {r["id"]: r for r in plan["robots"]}
    trackers = [make_tracker(robot, i, entries[robot.id], options)
                for i, robot in enumerate(scenario.robots)]
    execution = simulate(trackers, dt=options.dt, t_max=options.t_max)
    return finish_summary(execution, options, trackers=[], poses=0), execution


def finish_summary(execution, options: TrackOptions, *, trackers: list, poses: int) -> dict:
    summary = execution.summary()
    summary.update({
        "disturbance_m_s": options.disturbance, "disturbance_mode": options.mode,
        "schedule_keeping": options.schedule_keeping, "time_scale": options.time_scale,
        "k_f": options.k_f, "poses_streamed": poses, "trackers": trackers,
    })
    for robot in summary["robots"]:
        robot["within_tube"] = robot["max_tube_deviation_m"] <= robot["tube_radius_m"] + TUBE_TOL
    return summary


# Tolerance on "within the tube": the tube bound is asymptotic and the simulation discrete.
TUBE_TOL = 1e-3


class MarginError(ValueError):
    """The plan's safety radius does not cover the requested disturbance."""


def track_options(plan: dict, scenario: Scenario, disturbance: float | None, *,
                  mode: str = "random", schedule_keeping: bool = False,
                  time_scale: float = 0.0) -> TrackOptions:
    speeds = [r["speed"] for r in plan["robots"]]
    safe = safe_disturbance(list(scenario.robots), speeds)
    du = safe if disturbance is None else disturbance
    problems = margin_problems(list(scenario.robots), speeds, du)
    if problems:
        raise MarginError("; ".join(problems) + f" (largest safe Du for this plan: {safe:.4f} m/s)")
    t_max = max(r["travel_time"] for r in plan["robots"]) + 10.0
    return TrackOptions(disturbance=du, mode=mode, t_max=t_max, seed=plan["seed"],
                        schedule_keeping=schedule_keeping, time_scale=time_scale)


class TrackerPool:
    """Finds one tracker per robot by liveliness, hands out plans, starts them together."""

    def __init__(self, session: zenoh.Session, run: str, *, wait: float = 60.0,
                 on_tick: Callable[[], None] | None = None):
        self.session = session
        self.run = run
        self.wait = wait
        self.on_tick = on_tick or (lambda: None)
        self.inbox = Inbox()
        self.guard = P.ReplayGuard()
        self.told_stop = False   # every tracker was sent "stop" (after an execution)
        self.seq = 0
        self.alive: list[str] = []
        self.poses_received = 0
        self.dropped = 0

    def _send(self, key: str, mtype: str, **body) -> None:
        self.seq += 1
        self.session.put(key, P.encode(mtype, self.run, "coordinator", self.seq, **body),
                         congestion_control=P.RELIABLE)

    def _pump(self, timeout: float) -> list[dict]:
        self.on_tick()
        out = []
        item = self.inbox.get(timeout)
        while item is not None:
            tag, key, kind, payload = item
            if tag == "alive":
                tracker = P.last_segment(key, 2)
                if kind == zenoh.SampleKind.PUT and tracker not in self.alive:
                    self.alive.append(tracker)
                elif kind != zenoh.SampleKind.PUT and tracker in self.alive:
                    self.alive.remove(tracker)
            elif tag == "pose":
                self.poses_received += 1
            else:
                msg, _why = self.guard.accept(payload, self.run)
                if msg is None:
                    self.dropped += 1
                else:
                    out.append(msg)
            item = self.inbox.get(0.0)
        return out

    def execute(self, plan: dict, scenario: Scenario, options: TrackOptions) -> tuple[dict, object]:
        s = self.session
        entities = [
            s.declare_subscriber(P.coordinator_inbox(self.run), self.inbox.callback("inbox")),
            s.declare_subscriber(P.pose(self.run), self.inbox.callback("pose")),
            s.liveliness().declare_subscriber(P.tracker_alive(self.run),
                                              self.inbox.callback("alive"), history=True),
        ]
        try:
            return self._execute(plan, scenario, options)
        finally:
            for tracker in self.alive:
                self._send(P.tracker_inbox(self.run, tracker), "stop", reason="execution done")
            self.told_stop = True
            for e in reversed(entities):
                e.undeclare()

    def _collect(self, mtype: str, senders, deadline: float, what: str) -> dict[str, dict]:
        """One `mtype` message from every tracker in `senders` before `deadline`; an error
        message from any of them ends the execution, and so does a tracker that is lost (its
        liveliness token gone: the process died, or froze past the zenoh lease) before it
        answered - its robot's motion cannot be completed by another."""
        got: dict[str, dict] = {}
        while len(got) < len(senders):
            if time.monotonic() > deadline:
                raise TrackingError(f"only {len(got)} of {len(senders)} trackers {what}")
            for msg in self._pump(0.1):
                if msg["type"] == "error":
                    raise TrackingError(msg["reason"])
                if msg["type"] == mtype and msg["sender"] in senders:
                    got.setdefault(msg["sender"], msg)
            lost = [t for t in senders if t not in got and t not in self.alive]
            if lost:
                raise TrackingError(f"tracker {lost[0]} was lost before it {what}")
        return got

    def _execute(self, plan, scenario, options):
        n = len(plan["robots"])
        deadline = time.monotonic() + self.wait
        while len(self.alive) < n:
            if time.monotonic() > deadline:
                raise TrackingError(f"only {len(self.alive)} of {n} trackers appeared within "
                                    f"{self.wait:.0f} s")
            self._pump(0.1)
        assignment = dict(zip(self.alive, plan["robots"]))
        scenario_dict = plan["scenario"]
        for tracker, entry in assignment.items():
            self._send(P.tracker_inbox(self.run, tracker), "plan", robot=entry["id"],
                       entry=entry, scenario=scenario_dict, options=options.to_wire())
        ready = self._collect("ready", assignment, deadline, "ready")
        trackers = {t: {"id": t, "pid": m["pid"], "host": m["host"], "robot": assignment[t]["id"]}
                    for t, m in ready.items()}
        t0 = time.time() + 0.3
        for tracker in assignment:
            self._send(P.tracker_inbox(self.run, tracker), "start", t0=t0)
        budget = 60.0 + (options.t_max / options.time_scale if options.time_scale > 0 else
                         5.0 * options.t_max)
        done = self._collect("tracked", assignment, time.monotonic() + budget,
                             f"finished within {budget:.0f} s")
        records = {}
        for tracker, msg in done.items():
            records[msg["robot"]] = msg["summary"]["record"]
            trackers[tracker]["cpu_s"] = msg["summary"].get("cpu_s")
        order = [r["id"] for r in plan["robots"]]
        execution = merge_records([records[rid] for rid in order])
        return finish_summary(execution, options, trackers=list(trackers.values()),
                              poses=self.poses_received), execution


def write_execution_figure(execution, plan: dict, scenario: Scenario, path: Path,
                           instants: int = 4) -> None:
    """Executed against planned paths, with robots drawn at a few instants (paper Fig. 1)."""
    from .figures import _save, draw_workspace, plt, robot_colours
    from common.validate import dense_curve
    times = execution.times
    picks = np.linspace(0, len(times) - 1, instants + 2)[1:-1].astype(int)
    fig, axes = plt.subplots(1, instants, figsize=(4.2 * instants, 3.3), squeeze=False)
    colours = robot_colours(execution.n)
    rho = max(r.safety_radius for r in scenario.robots)
    entries = {r["id"]: r for r in plan["robots"]}
    for ax, k in zip(axes[0], picks):
        draw_workspace(ax, scenario, rho)
        for i, (robot, colour) in enumerate(zip(scenario.robots, colours)):
            planned = dense_curve(robot, entries[robot.id], n=800).points
            ax.plot(planned[:, 0], planned[:, 1], "--", color=colour, lw=0.9)
            done = execution.poses[i, : k + 1]
            ax.plot(done[:, 0], done[:, 1], "-", color=colour, lw=1.6)
            x, y, psi = execution.poses[i, k]
            ax.add_patch(plt.Circle((x, y), robot.safety_radius, color=colour, alpha=0.18))
            ax.add_patch(plt.Circle((x, y), robot.radius, color=colour, alpha=0.9))
            ax.plot([x, x + robot.radius * np.cos(psi)], [y, y + robot.radius * np.sin(psi)],
                    color="black", lw=1)
        ax.set_title(f"t = {times[k]:.1f} s", fontsize=9)
        ax.set_xlabel("")
        ax.set_ylabel("")
    fig.suptitle(f"{scenario.name}: executed (solid) vs planned (dashed); disks: body and "
                 f"safety radius; min separation {execution.min_separation:.3f} m")
    _save(fig, path)


def write_execution_gif(execution, plan: dict, scenario: Scenario, path: Path,
                        frames: int = 60) -> None:
    from matplotlib.animation import FuncAnimation, PillowWriter
    from .figures import draw_workspace, plt, robot_colours
    from common.validate import dense_curve
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    rho = max(r.safety_radius for r in scenario.robots)
    draw_workspace(ax, scenario, rho)
    colours = robot_colours(execution.n)
    entries = {r["id"]: r for r in plan["robots"]}
    bodies = []
    for robot, colour in zip(scenario.robots, colours):
        planned = dense_curve(robot, entries[robot.id], n=800).points
        ax.plot(planned[:, 0], planned[:, 1], "--", color=colour, lw=0.8)
        bodies.append(ax.add_patch(plt.Circle((0, 0), robot.safety_radius, color=colour,
                                              alpha=0.5)))
    title = ax.set_title("")
    picks = np.linspace(0, len(execution.times) - 1, frames).astype(int)

    def draw(f):
        k = picks[f]
        for i, body in enumerate(bodies):
            body.center = tuple(execution.poses[i, k, :2])
        title.set_text(f"{scenario.name}  t = {execution.times[k]:.1f} s")
        return bodies + [title]

    anim = FuncAnimation(fig, draw, frames=frames, blit=False)
    tmp = path.with_name(f".{path.name}.tmp.gif")
    anim.save(tmp, writer=PillowWriter(fps=12))
    plt.close(fig)
    tmp.replace(path)


# --- the tracking stage of a run (mapp run and mapp-coordinator) -------------------------------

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
        raise ScenarioError("<command line>", "--disturbance", "must be >= 0")
    if not args.time_scale >= 0:
        raise ScenarioError("<command line>", "--time-scale", "must be >= 0")
    if args.no_track:
        return None
    return TrackSettings(args.disturbance, args.disturbance_mode, args.schedule_keeping,
                         args.gif, args.time_scale)


def tracking_line(execution: dict) -> str:
    worst = max(r["max_tube_deviation_m"] - r["tube_radius_m"] for r in execution["robots"])
    late = max(abs((r["arrival_time_s"] or float("inf")) - r["planned_time_s"])
               for r in execution["robots"])
    separation = execution["min_separation_m"]   # None with a single robot
    separation = "n/a" if separation is None else f"{separation:.3f} m"
    return (f"tracked with Du = {execution['disturbance_m_s']:.4f} m/s "
            f"({execution['disturbance_mode']}): min separation "
            f"{separation}, collisions {execution['collisions']}, "
            f"worst tube excess {1000 * worst:+.1f} mm, worst arrival error {late:.2f} s")


def plan_and_track(result, scenario, track: TrackSettings | None, tracker_pool=None,
                   progress=None):
    """Tracking stage: refuse an unsafe disturbance, else execute (processes or in-process)."""
    if track is None or not result.plan["feasible"]:
        return result
    try:
        options = track_options(result.plan, scenario, track.disturbance, mode=track.mode,
                                schedule_keeping=track.schedule_keeping,
                                time_scale=track.time_scale)
    except MarginError as exc:
        result.refusal = str(exc)
        result.report["execution"] = {"refused": str(exc)}
        return result
    if progress is not None:
        progress.note(f"tracking {len(scenario.robots)} robots: Du = {options.disturbance:.4f} m/s "
                      f"({options.mode}), {options.t_max:.0f} s of motion"
                      + (" in lockstep" if options.time_scale <= 0 else
                         f" at {options.time_scale:g}x real time"))
    if tracker_pool is None:
        summary, execution = track_inprocess(result.plan, scenario, options)
    else:
        summary, execution = tracker_pool.execute(result.plan, scenario, options)
        result.report["dropped_messages"]["tracking"] = tracker_pool.dropped
    result.report["execution"] = summary
    result.execution = execution
    return result
