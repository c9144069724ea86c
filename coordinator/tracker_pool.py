"""Tracker pools: the trackers a plan is executed by, behind one interface (as `AgentPool` is
for the agents): `InProcessTrackers` simulates every robot here, in lockstep, with the clock the
tracker processes share; `BusTrackerPool` hands each robot's plan to a `mapp-tracker` process
over a bus (common.wire.bus) and merges their records. Either returns the report's execution block and the `Execution`.
"""
from __future__ import annotations

import time
from typing import Callable, Protocol

from common.world.model import Scenario
from common.tracking.clock import LockstepClock
from common.tracking.execution import Execution
from common.tracking.from_plan import TrackOptions, clock_bounds, make_tracker
from common.tracking.records import merge_records, record_from_progress
from common.tracking.simulation import simulate
from common.wire import protocol as P
from common.wire.bus import Bus
from common.wire.endpoint import Endpoint

from .execution_report import execution_summary


class TrackingError(RuntimeError):
    """The execution cannot go on: too few trackers, one lost before it started, an error."""


class TrackerPool(Protocol):
    def execute(self, plan: dict, scenario: Scenario,
                options: TrackOptions) -> tuple[dict, Execution]:
        """Execute the plan; (the report's execution block, the merged execution)."""

    def dropped_messages(self) -> dict:
        """Messages dropped on the way, for the report's dropped_messages (none in process)."""


def track_inprocess(plan: dict, scenario: Scenario, options: TrackOptions, models=None):
    """The same execution without processes: every tracker simulated here, in lockstep, with
    the clock the tracker processes share (`models`: robot id -> RobotModel, for tests)."""
    entries = {r["id"]: r for r in plan["robots"]}
    models = models or {}
    trackers = [make_tracker(robot, i, entries[robot.id], options, model=models.get(robot.id))
                for i, robot in enumerate(scenario.robots)]
    clock = (LockstepClock([r.id for r in scenario.robots], options.dt)
             if options.shared_clock else None)
    execution = simulate(trackers, dt=options.dt, t_max=options.t_max, clock=clock)
    return execution_summary(execution, options, trackers=[], poses=0,
                             bounds=clock_bounds(plan, scenario, options)), execution


class InProcessTrackers:
    """The reference tracker pool: every tracker is an object in this process."""

    def __init__(self, models=None):
        self.models = models

    def execute(self, plan: dict, scenario: Scenario,
                options: TrackOptions) -> tuple[dict, Execution]:
        return track_inprocess(plan, scenario, options, self.models)

    def dropped_messages(self) -> dict:
        return {}


class BusTrackerPool:
    """Finds one `mapp-tracker` per robot by liveliness, hands out plans, starts them together."""

    def __init__(self, bus: Bus, run: str, *, wait: float = 60.0,
                 on_tick: Callable[[], None] | None = None):
        self.run = run
        self.wait = wait
        self.on_tick = on_tick or (lambda: None)
        self.endpoint = Endpoint(bus, run, "coordinator")
        self.told_stop = False   # every tracker was sent "stop" (after an execution)
        self.alive: list[str] = []
        self.poses_received = 0
        self.samples: dict[str, list[dict]] = {}   # robot -> its progress messages, in order

    @property
    def dropped(self) -> int:
        return self.endpoint.dropped

    def dropped_messages(self) -> dict:
        return {"tracking": self.dropped}

    def _send(self, key: str, mtype: str, **body) -> None:
        self.endpoint.send(key, mtype, **body)

    def _pump(self, timeout: float) -> list[dict]:
        self.on_tick()
        out = []
        for item in self.endpoint.drain(timeout):
            if item.tag == "alive":
                tracker = P.last_segment(item.key, 2)
                if item.alive and tracker not in self.alive:
                    self.alive.append(tracker)
                elif not item.alive and tracker in self.alive:
                    self.alive.remove(tracker)
            elif item.tag == "pose":
                self.poses_received += 1
            elif item.tag == "clock":
                if item.msg["type"] != "progress":
                    self.endpoint.drop(f"{item.msg['type']} on the clock key")
                else:
                    self.samples.setdefault(item.msg["robot"], []).append(item.msg)
            else:
                out.append(item.msg)
        return out

    def execute(self, plan: dict, scenario: Scenario,
                options: TrackOptions) -> tuple[dict, Execution]:
        ep = self.endpoint
        ep.listen(P.coordinator_inbox(self.run), "inbox")
        ep.listen(P.pose(self.run), "pose", decode=False)
        # progress comes from the trackers on a key of its own: its order against their inbox
        # messages is unknown, so it has a replay guard of its own
        ep.listen(P.clock(self.run), "clock", guard=P.ReplayGuard())
        ep.watch(P.tracker_alive(self.run), "alive")
        try:
            return self._execute(plan, scenario, options)
        finally:
            for tracker in self.alive:
                self._send(P.tracker_inbox(self.run, tracker), "stop", reason="execution done")
            self.told_stop = True
            ep.close()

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
            records[rid] = record_from_progress(self.samples.get(rid), robots[rid],
                                                assignment[tracker], options)
        lost_robots = [assignment[t]["id"] for t in lost]
        if fault is not None and fault.get("robot") in lost_robots:
            # its tracker never reported: its last word is the last progress it published
            fault["last_progress_t"] = self._last_t(fault["robot"])
        order = [r["id"] for r in plan["robots"]]
        execution = merge_records([records[rid] for rid in order], fault=fault)
        return execution_summary(execution, options, trackers=list(trackers.values()),
                                 poses=self.poses_received, lost=lost_robots,
                                 bounds=clock_bounds(plan, scenario, options)), execution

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
