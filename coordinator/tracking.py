"""Dispatching a final plan to `mapp-tracker` processes and collecting the execution."""
from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np
import zenoh

from common import protocol as P
from common.tracking.from_plan import TrackOptions, margin_problems, safe_disturbance
from common.tracking.records import merge_records
from common.model import Scenario
from common.scenario import ScenarioError
from common.zsession import Inbox


class TrackingError(RuntimeError):
    pass


def track_inprocess(plan: dict, scenario: Scenario, options: TrackOptions, models=None):
    """The same execution without processes: every tracker simulated here, in lockstep, with
    the clock the tracker processes share (`models`: robot id -> RobotModel, for tests)."""
    from common.tracking.clock import LockstepClock
    from common.tracking.from_plan import make_tracker
    from common.tracking.simulation import simulate
    entries = {r["id"]: r for r in plan["robots"]}
    models = models or {}
    trackers = [make_tracker(robot, i, entries[robot.id], options, model=models.get(robot.id))
                for i, robot in enumerate(scenario.robots)]
    clock = (LockstepClock([r.id for r in scenario.robots], options.dt)
             if options.shared_clock else None)
    execution = simulate(trackers, dt=options.dt, t_max=options.t_max, clock=clock)
    return finish_summary(execution, options, trackers=[], poses=0), execution


def finish_summary(execution, options: TrackOptions, *, trackers: list, poses: int,
                   lost: list[str] | None = None) -> dict:
    from common.tracking.clock import LEAD_S, lag_bound, stop_bound_s
    summary = execution.summary()
    summary.update({
        "disturbance_m_s": options.disturbance, "disturbance_mode": options.mode,
        "schedule_keeping": options.schedule_keeping, "time_scale": options.time_scale,
        "k_f": options.k_f, "poses_streamed": poses, "trackers": trackers,
    })
    from common.tracking.defaults import DEFAULT_LOOKAHEAD
    for robot in summary["robots"]:
        robot["within_tube"] = robot["max_tube_deviation_m"] <= robot["tube_radius_m"] + TUBE_TOL
        # the body centre is within look-ahead + r_control of its path: the premise of the
        # separation guarantee (docs/tracking.md)
        robot["body_within_bound"] = (robot["max_body_deviation_m"]
                                      <= robot["tube_radius_m"] + DEFAULT_LOOKAHEAD + TUBE_TOL)
    arrivals = [r["arrival_time_s"] for r in summary["robots"]]
    planned_end = max(r["planned_time_s"] for r in summary["robots"])
    summary["time_cost_s"] = (max(arrivals) - planned_end if None not in arrivals else None)
    final_s = execution.plan_time[:, -1]
    summary["clock"] = {
        "shared": options.shared_clock, "lead_s": LEAD_S, "lag_bound_s": lag_bound(options.dt),
        "final_plan_time_s": float(final_s.min()), "final_time_s": float(execution.times[-1]),
        "held_fraction": [held_share(execution, i) for i in range(execution.n)],
        # the largest gap between two robots' progress the clock allowed (plan seconds)
        "max_progress_spread_s": execution.progress_spread(),
    }
    summary["fault"] = None
    if execution.fault is not None:
        k = int(np.searchsorted(execution.times, execution.fault["t"] - 1e-9))
        k = min(k, len(execution.times) - 1)
        summary["fault"] = {"last_progress_t": execution.fault["t"], **execution.fault,
                            "positions": [
            {"id": name, "x": float(execution.poses[i, k, 0]), "y": float(execution.poses[i, k, 1]),
             "psi": float(execution.poses[i, k, 2])} for i, name in enumerate(execution.names)]}
        summary["fault"]["lost"] = list(lost or [])
        # the last instant from which any robot still had a non-zero command: after it every
        # robot stood still
        moving = np.flatnonzero((~execution.held & ~execution.parked
                                 & (np.abs(execution.v_now) > 0)).any(axis=0))
        summary["fault"]["last_motion_t"] = (float(execution.times[moving[-1]] + options.dt)
                                             if len(moving) else 0.0)
        summary["fault"]["stop_bound_s"] = stop_bound_s(options.dt)
    for robot in summary["robots"]:
        robot["record_from"] = "progress stream" if robot["id"] in (lost or []) else "tracker"
    summary["success"] = execution_failure(summary) is None
    return summary


def held_share(execution, robot: int | None = None) -> float:
    """Share of the steps a robot spent held by the clock while it had not yet parked."""
    rows = slice(None) if robot is None else slice(robot, robot + 1)
    active = ~execution.parked[rows]
    return float(execution.held[rows][active].mean()) if active.any() else 0.0


def execution_failure(summary: dict) -> str | None:
    """Why a tracked execution is not a success (None if it is): a body overlap, a robot
    outside its tube, or a fault stop."""
    if summary.get("collisions"):
        e = summary["collision_events"][0]
        return (f"bodies overlapped: {e['robots'][0]} and {e['robots'][1]} at "
                f"t = {e['t_start']:.2f} s (min distance {e['min_distance_m']:.3f} m)")
    fault = summary.get("fault")
    if fault:
        return (f"every robot stopped at t = {fault['t']:.2f} s on a fault of robot "
                f"{fault['robot']}: {fault['reason']}")
    outside = [r["id"] for r in summary["robots"] if not r["within_tube"]]
    if outside:
        return f"robot {outside[0]} left its tube"
    return None


# Tolerance on "within the tube": the tube bound is asymptotic and the simulation discrete.
TUBE_TOL = 1e-3


class MarginError(ValueError):
    """The plan's safety radius does not cover the requested disturbance."""


def track_options(plan: dict, scenario: Scenario, disturbance: float | None, *,
                  mode: str = "random", schedule_keeping: bool = False,
                  time_scale: float = 0.0, shared_clock: bool = True) -> TrackOptions:
    entries = {r["id"]: r for r in plan["robots"]}
    speeds = [entries[r.id]["speed"] for r in scenario.robots]
    safe = safe_disturbance(list(scenario.robots), speeds, shared_clock=shared_clock)
    du = safe if disturbance is None else disturbance
    problems = margin_problems(list(scenario.robots), speeds, du, shared_clock=shared_clock)
    if problems:
        raise MarginError("; ".join(problems) + f" (largest safe Du for this plan: {safe:.4f} m/s)")
    from common.tracking.from_plan import departure
    t_max = max(r["travel_time"] + departure(r) for r in plan["robots"]) + 10.0
    return TrackOptions(disturbance=du, mode=mode, t_max=t_max, seed=plan["seed"],
                        schedule_keeping=schedule_keeping, time_scale=time_scale,
                        shared_clock=shared_clock)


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
        self.clock_guard = P.ReplayGuard()
        self.samples: dict[str, list[dict]] = {}   # robot -> its progress messages, in order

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
            elif tag == "clock":
                msg, _why = self.clock_guard.accept(payload, self.run)
                if msg is None or msg["type"] != "progress":
                    self.dropped += 1
                else:
                    self.samples.setdefault(msg["robot"], []).append(msg)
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
            s.declare_subscriber(P.clock(self.run), self.inbox.callback("clock")),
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
        drivers = {entry["id"]: tracker for tracker, entry in assignment.items()}
        for tracker in assignment:
            self._send(P.tracker_inbox(self.run, tracker), "start", t0=t0, drivers=drivers)
        budget = 60.0 + (options.t_max / options.time_scale if options.time_scale > 0 else
                         5.0 * options.t_max)
        done, fault, lost = self._collect_executions(assignment, budget, options)
        records = {}
        for tracker, msg in done.items():
            records[msg["robot"]] = msg["summary"]["record"]
            trackers[tracker]["cpu_s"] = msg["summary"].get("cpu_s")
            trackers[tracker]["fault"] = msg["summary"].get("fault")
        robots = {r.id: r for r in scenario.robots}
        for tracker in lost:
            rid = assignment[tracker]["id"]
            trackers.setdefault(tracker, {"id": tracker, "robot": rid})["lost"] = True
            records[rid] = self._record_from_stream(robots[rid], assignment[tracker], options)
        lost_robots = [assignment[t]["id"] for t in lost]
        if fault is not None and fault.get("robot") in lost_robots:
            # its tracker never reported: its last word is the last progress it published
            fault["last_progress_t"] = self._last_t(fault["robot"])
        order = [r["id"] for r in plan["robots"]]
        execution = merge_records([records[rid] for rid in order], fault=fault)
        return finish_summary(execution, options, trackers=list(trackers.values()),
                              poses=self.poses_received,
                              lost=[assignment[t]["id"] for t in lost]), execution

    def _halt(self, robot: str | None, reason: str, t: float) -> None:
        self._send(P.halt(self.run), "halt", robot=robot or "", reason=reason, t=t)

    def _last_t(self, robot: str) -> float:
        """When the robot's last progress was sent (scaled wall time in real time)."""
        samples = self.samples.get(robot)
        return float(samples[-1].get("w", samples[-1]["t"])) if samples else 0.0

    def _collect_executions(self, assignment: dict, budget: float, options: TrackOptions):
        """Every tracker's `tracked` message. A tracker that is lost (its token gone), a fault a
        tracker reports, or the budget running out halts every robot (a `halt` to all); the
        trackers still there then answer within a grace period, the others are lost and their
        records come from the progress stream. Returns (messages, fault, lost trackers)."""
        got: dict[str, dict] = {}
        fault = None
        lost: list[str] = []
        deadline = time.monotonic() + budget
        grace = options.fault_timeout_s + 10.0

        def declare(new_fault: dict) -> None:
            nonlocal fault, deadline
            if fault is None:
                fault = new_fault
                self._halt(fault["robot"], fault["reason"], fault["t"])
                deadline = min(deadline, time.monotonic() + grace)

        while len(got) + len(lost) < len(assignment):
            if time.monotonic() > deadline:
                missing = [t for t in assignment if t not in got and t not in lost]
                if fault is None:
                    rid = assignment[missing[0]]["id"]
                    declare({"robot": rid, "t": self._last_t(rid),
                             "reason": f"tracker {missing[0]} (robot {rid}) did not finish "
                                       f"within {budget:.0f} s"})
                    continue
                lost.extend(missing)
                break
            for msg in self._pump(0.1):
                if msg["type"] == "error":
                    raise TrackingError(msg["reason"])
                if msg["type"] == "tracked" and msg["sender"] in assignment:
                    got.setdefault(msg["sender"], msg)
                    reported = msg["summary"].get("fault")
                    if reported:
                        declare(dict(reported))
                        if reported.get("robot") == msg["robot"]:
                            # the robot's own tracker saw the fault first-hand: its instant
                            fault = dict(reported)
            for tracker in assignment:
                if tracker not in got and tracker not in lost and tracker not in self.alive:
                    lost.append(tracker)
                    rid = assignment[tracker]["id"]
                    declare({"robot": rid, "t": self._last_t(rid),
                             "reason": f"tracker {tracker} of robot {rid} was lost (its "
                                       f"process died or froze)"})
        return got, fault, lost

    def _record_from_stream(self, robot, entry: dict, options: TrackOptions) -> dict:
        """A lost tracker's record, from the progress it published (every PROGRESS_EVERY
        steps; each sample held to the next)."""
        from common.tracking.from_plan import departure
        from common.tracking.defaults import DEFAULT_LOOKAHEAD
        from common.tracking.margins import r_control
        samples = self.samples.get(robot.id) or [{
            "k": 0, "t": 0.0, "x": robot.start[0], "y": robot.start[1], "psi": robot.start[2],
            "progress": departure(entry), "s": 0.0, "dev_ref": 0.0, "dev_body": 0.0,
            "s_body": 0.0, "parked": False}]
        k_last = int(samples[-1]["k"])
        rows = []
        it = iter(samples)
        cur = next(it)
        nxt = next(it, None)
        for k in range(k_last + 1):
            while nxt is not None and int(nxt["k"]) <= k:
                cur, nxt = nxt, next(it, None)
            rows.append(cur)
        d = DEFAULT_LOOKAHEAD
        speed = float(entry["speed"])

        def col(name, default=0.0):
            return [float(r.get(name, default)) for r in rows]
        record = {
            "times": [k * options.dt for k in range(k_last + 1)],
            "name": robot.id,
            "poses": [[float(r["x"]), float(r["y"]), float(r["psi"])] for r in rows],
            "references": [[float(r["x"]) + d * np.cos(r["psi"]),
                            float(r["y"]) + d * np.sin(r["psi"])] for r in rows],
            "dev_ref": col("dev_ref"), "dev_body": col("dev_body"), "s_actual": col("s_body"),
            "s_plan": [min(max(speed * (float(r["s"]) - departure(entry)), 0.0),
                           float(entry["length"])) for r in rows],
            "v_now": [speed] * len(rows), "parked": [bool(r.get("parked")) for r in rows],
            "saturated": [False] * len(rows), "plan_time": col("s"),
            "held": [False] * len(rows), "progress": col("progress"),
            "radii": robot.radius, "planned_time": departure(entry) + float(entry["travel_time"]),
            "tube_radius": r_control(options.k_f, options.disturbance, speed),
            "saturated_fraction": 0.0,
        }
        if options.time_scale > 0:
            record["wall"] = [float(r.get("w", r["t"])) for r in rows]
        return record


def write_execution_figure(execution, plan: dict, scenario: Scenario, path: Path,
                           instants: int = 4) -> None:
    """Executed against planned paths, with robots drawn at a few instants (paper Fig. 1), and
    below them the shared clock: plan time s(t) against time, flat where robots waited."""
    from .figures import _save, draw_workspace, plt, robot_colours
    from common.validate import dense_curve
    times = execution.times
    picks = np.linspace(0, len(times) - 1, instants + 2)[1:-1].astype(int)
    fig = plt.figure(figsize=(4.2 * instants, 5.6))
    grid = fig.add_gridspec(2, instants, height_ratios=[3.3, 1.6], hspace=0.35)
    axes = [fig.add_subplot(grid[0, c]) for c in range(instants)]
    colours = robot_colours(execution.n)
    rho = max(r.safety_radius for r in scenario.robots)
    entries = {r["id"]: r for r in plan["robots"]}
    for ax, k in zip(axes, picks):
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
        ax.set_title(f"t = {times[k]:.1f} s, s = {execution.plan_time[:, k].min():.1f} s",
                     fontsize=9)
        ax.set_xlabel("")
        ax.set_ylabel("")
    clock_ax = fig.add_subplot(grid[1, :])
    for i, colour in enumerate(colours):
        clock_ax.plot(times, times - execution.plan_time[i], "-", color=colour, lw=1.2,
                      label=execution.names[i] if execution.n <= 8 else None)
    delay = times - execution.plan_time.min(axis=0)
    title = (f"shared clock: t - s(t), how far each tracker's plan time is behind time (rising "
             f"where robots waited for the most delayed one); {delay[-1]:.2f} s at the end; "
             f"moving robots held {100 * held_share(execution):.0f} % of their steps")
    if execution.fault is not None:
        clock_ax.axvline(execution.fault["t"], color="red", lw=1.2,
                         label=f"stop: {execution.fault.get('robot') or 'all'}")
        title += f"; STOPPED at t = {execution.fault['t']:.2f} s"
    clock_ax.set_xlabel("t (s)")
    clock_ax.set_ylabel("t - s (s)")
    clock_ax.set_title(title, fontsize=9)
    clock_ax.legend(fontsize=7, ncol=5, loc="upper left", frameon=False)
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
        title.set_text(f"{scenario.name}  t = {execution.times[k]:.1f} s  plan time "
                       f"s = {execution.plan_time[:, k].min():.1f} s")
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
    cost = execution.get("time_cost_s")
    fault = execution.get("fault")
    return (f"tracked with Du = {execution['disturbance_m_s']:.4f} m/s "
            f"({execution['disturbance_mode']}): min separation "
            f"{separation}, collisions {execution['collisions']}, "
            f"worst tube excess {1000 * worst:+.1f} mm, worst arrival error {late:.2f} s"
            + (f", last arrival {cost:+.2f} s against the plan" if cost is not None else "")
            + (f"; STOPPED at t = {fault['t']:.2f} s: {fault['reason']}" if fault else ""))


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
