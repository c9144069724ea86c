"""`mapp-tracker`: drives one robot along its planned path with the robust vector field.

It waits for the coordinator to send it a robot's plan, then for the common start signal,
follows the path (built-in unicycle with a bounded velocity disturbance, or any `RobotModel`),
streams its pose on `mapp/<run>/pose/<robot>` and finally sends its whole record back.
Lockstep (time_scale 0) runs as fast as possible on the fixed grid k * dt, so a run is
deterministic; time_scale 1 is real time, 10 is ten times faster than real time.
With --ros2 it also publishes the robot's commands and plan as ROS 2 topics (ros2_output).
"""
from __future__ import annotations

import os
import socket
import sys
import time

from common.world.scenario import ScenarioError, scenario_from_dict
from common.tracking.clock import PROGRESS_EVERY, ProgressMonitor, SharedClock, monitored_progress
from common.tracking.execution import ExecutionStop
from common.tracking.from_plan import TrackOptions, load_model_factory, make_tracker
from common.tracking.records import record_to_wire
from common.tracking.simulation import simulate
from common.tracking.tracker import PathTracker
from common.wire import protocol as P
from common.wire.bus import Bus

from .ros2_output import Ros2Output, Ros2Settings, add_ros2_arguments, ros2_settings
from .worker import Worker, log, run_worker, worker_arguments

POSE_EVERY_S = 0.1  # simulated seconds between streamed poses


class ZenohClock:
    """The shared clock of one tracker process (common.tracking.clock): publishes its robot's progress
    every PROGRESS_EVERY steps on `clock/<robot>` and hears every other robot's.

    Lockstep: step k uses exactly the samples of step PROGRESS_EVERY * floor(k / PROGRESS_EVERY),
    as the in-process simulation does, and waits for one only when an older sample would hold
    the clock (a newer one can only hold it less). Real time: the latest sample heard. Either
    way a robot whose progress stops coming for `timeout` wall seconds, a `halt`, a `stop` or the
    coordinator's disappearance stops the execution (ExecutionStop)."""

    def __init__(self, service: "TrackerService", names: list[str], options: TrackOptions):
        self.service = service
        self.own = service.robot_id
        self.lockstep = options.time_scale <= 0
        self.timeout = options.fault_timeout_s
        self.clock = SharedClock(names, options.dt)
        self.monitor = ProgressMonitor(options.dt)
        self.pending: dict[str, list[tuple[int, float]]] = {n: [] for n in names}
        now = time.monotonic()
        self.heard_at = {n: now for n in names}   # wall instant of each robot's newest sample
        self.finished: set[str] = set()            # robots whose execution ended normally
        self.drivers = service.drivers
        for msg in service.early:
            if self._from_driver(msg):
                self.pending[msg["robot"]].append((int(msg["k"]), float(msg["progress"])))
        service.early = []
        self.early_halt = service.early_halt

    def __call__(self, k: int, t: float, trackers) -> tuple[float, list[float]]:
        tracker = trackers[0]
        if self.early_halt is not None:
            raise ExecutionStop(self.early_halt["robot"] or None, self.early_halt["reason"])
        try:
            sigma = monitored_progress(tracker, self.monitor)
        except ExecutionStop as exc:
            self.service.publish_halt(exc.fault["robot"], exc.fault["reason"], t)
            raise
        if k % PROGRESS_EVERY == 0:
            self.service.publish_progress(k, t, self.monitor.best, self.clock.s, tracker)
            self.clock.hear(self.own, k, self.monitor.best)
            self.heard_at[self.own] = time.monotonic()
        sample = PROGRESS_EVERY * (k // PROGRESS_EVERY)
        self._pump(0.0, t)
        self._feed(sample)
        if self.lockstep:
            waiting_since = time.monotonic()
            while True:
                missing = [r for r in self.clock.binding() if self.clock.known.get(
                    r, (-1, 0.0))[0] < sample]
                if not missing:
                    break
                if time.monotonic() - waiting_since > self.timeout:
                    self._fault(missing[0], f"no progress from robot {missing[0]} for "
                                            f"{self.timeout:g} s (lockstep step {k})", t)
                self._pump(0.05, t)
                self._feed(sample)
        else:
            now = time.monotonic()
            stale = [r for r, at in self.heard_at.items()
                     if now - at > self.timeout and r not in self.finished]
            if stale:
                self._fault(stale[0], f"no progress from robot {stale[0]} for "
                                      f"{self.timeout:g} s", t)
        return self.clock.advance(), [sigma]

    def _from_driver(self, msg: dict) -> bool:
        """A progress sample about another robot of this run, sent by the tracker driving it
        (anyone may halt the robots; only a robot's driver may let the clock advance)."""
        robot = msg["robot"]
        return (robot in self.pending and robot != self.own
                and self.drivers.get(robot, msg["sender"]) == msg["sender"])

    def _fault(self, robot: str, reason: str, t: float) -> None:
        self.service.publish_halt(robot, reason, t)
        raise ExecutionStop(robot, reason)

    def _feed(self, sample: int) -> None:
        for robot, items in self.pending.items():
            usable = [it for it in items if it[0] <= sample or not self.lockstep]
            for step, progress in sorted(usable):
                self.clock.hear(robot, step, progress)
            self.pending[robot] = [it for it in items if it not in usable]

    def _pump(self, timeout: float, t: float) -> None:
        """Take what arrived: progress samples, a halt, a stop; keep anything else for later."""
        svc = self.service
        item = svc.endpoint.receive(timeout)
        while item is not None:   # one at a time: what follows a stop stays queued
            msg = item.msg
            if item.tag == "coordinator":
                if not item.alive:
                    svc.coordinator_gone = True
                    raise ExecutionStop(None, "the coordinator is gone")
            elif item.tag in ("clock", "halt"):
                wanted = "halt" if item.tag == "halt" else "progress"
                if msg["type"] != wanted:
                    svc.drop(f"{msg['type']} on the {item.tag} key")
                elif item.tag == "halt":
                    raise ExecutionStop(msg["robot"] or None, msg["reason"])
                elif self._from_driver(msg):
                    self.pending[msg["robot"]].append((int(msg["k"]), float(msg["progress"])))
                    self.heard_at[msg["robot"]] = time.monotonic()
                    if msg.get("final") is True:
                        self.finished.add(msg["robot"])
            elif item.tag == "inbox":
                if msg["type"] == "stop":
                    svc.stopping = True
                    raise ExecutionStop(None, f"told to stop: {msg['reason']}")
                else:   # a plan or start while driving: not for this execution
                    svc.drop(f"{msg['type']} while driving")
            item = svc.endpoint.receive(0.0)


class TrackerService(Worker):
    role = "tracker"

    def __init__(self, bus: Bus, run: str, tracker_id: str, *,
                 model_factory=None, ros2: Ros2Settings | None = None, **kw):
        super().__init__(bus, run, tracker_id, **kw)
        self.model_factory = model_factory  # None: the built-in unicycle
        # ROS 2 topics are zenoh's own (rmw_zenoh): only on a zenoh bus
        self.ros2 = (Ros2Output(bus.session, ros2, f"mapp_tracker_{os.getpid()}")
                     if ros2 is not None else None)
        self.tracker: PathTracker | None = None
        self.robot_id: str | None = None
        self.robot_ids: list[str] = []
        self.options: TrackOptions | None = None
        self.last_best = 0.0                 # the progress this tracker published last
        self.drivers: dict[str, str] = {}    # robot id -> tracker id (from `start`)
        self.early: list[dict] = []          # progress heard before our own start
        self.early_halt: dict | None = None

    def inbox_key(self) -> str:
        return P.tracker_inbox(self.run, self.id)

    def alive_key(self) -> str:
        return P.tracker_alive(self.run, self.id)

    def extra_subscriptions(self) -> list[tuple[str, str]]:
        return [(P.clock(self.run), "clock"), (P.halt(self.run), "halt")]

    def on_tagged(self, tag: str, msg: dict) -> None:
        """Progress or a halt heard before this tracker's own start (its `start` came late):
        kept for the execution about to begin; a later plan clears them."""
        if tag == "clock" and msg["type"] == "progress" and self.tracker is not None:
            self.early.append(msg)
        elif tag == "halt" and msg["type"] == "halt" and self.tracker is not None:
            self.early_halt = msg

    def handlers(self) -> dict:
        return {"plan": self._on_plan, "start": self._on_start, "stop": self.on_stop}

    def _on_plan(self, msg: dict) -> None:
        try:
            scenario = scenario_from_dict(msg["scenario"], file="<plan message>")
            index = scenario.robot_index(msg["robot"])
            options = TrackOptions.from_wire(msg.get("options") or {})
            robot = scenario.robots[index]
            model = self.model_factory(robot) if self.model_factory else None
            if self.ros2 is not None and self.ros2.settings.odom:
                model = self.ros2.odometry_model(robot)
            self.tracker = make_tracker(robot, index, msg["entry"], options, model=model)
            if self.ros2 is not None:
                self.ros2.attach(robot, self.tracker, options)
        except (ScenarioError, ValueError, KeyError, TypeError) as exc:
            self.to_coordinator("error", reason=f"tracker {self.id}: unusable plan: {exc}")
            return
        self.robot_id, self.options = msg["robot"], options
        self.robot_ids = [r.id for r in scenario.robots]
        self.early, self.early_halt = [], None
        self.to_coordinator("ready", agent=self.id, pid=os.getpid(), host=socket.gethostname(),
                            robot=index)

    def _on_start(self, msg: dict) -> None:
        if self.tracker is None:
            self.to_coordinator("error", reason=f"tracker {self.id}: start before a plan")
            return
        self.t0 = float(msg["t0"])
        # which process drives which robot: progress is taken only from a robot's own driver
        drivers = msg.get("drivers")
        self.drivers = drivers if isinstance(drivers, dict) else {}
        delay = self.t0 - time.time()
        if delay > 0:
            time.sleep(min(delay, 10.0))  # the common start instant
        started = time.process_time()
        self.walls: list[float] = []
        execution = self._drive()
        if execution.fault is None and self.options.shared_clock:
            # its last word on the clock: a tracker still running (behind its pacing, in real
            # time) must not take this silence for a fault
            last_k = len(execution.times) - 1
            self.publish_progress(last_k + PROGRESS_EVERY, float(execution.times[-1]),
                                  self.last_best, float(execution.plan_time[0, -1]),
                                  self.tracker, final=True)
        real_time = self.options.time_scale > 0
        record = record_to_wire(execution, self.walls if real_time else None)
        fault = execution.fault
        if fault is not None and real_time and self.walls:
            # in real time the instant of the stop is when it happened, on the common time base
            fault = dict(fault, t=self.walls[min(len(self.walls), len(execution.times)) - 1])
        self.to_coordinator("tracked", robot=self.robot_id,
                            summary={"cpu_s": time.process_time() - started, "record": record,
                                     "fault": fault})
        self.tracker = None

    def _drive(self):
        """Step the robot on the grid k * dt at the shared clock's plan time; paced by the wall
        clock unless in lockstep."""
        opts = self.options
        stride = max(1, int(round(POSE_EVERY_S / opts.dt)))
        wall0 = time.monotonic()

        def on_step(k: int, t: float, poses) -> None:
            if opts.time_scale > 0:
                self.walls.append((time.time() - self.t0) * opts.time_scale)
                pause = wall0 + (t + opts.dt) / opts.time_scale - time.monotonic()
                if pause > 0:
                    time.sleep(pause)
            if k % stride == 0:
                self._publish_pose(t, poses[0])
            self.command_out(k, *self.tracker.last_command)

        clock = ZenohClock(self, self.robot_ids, opts) if opts.shared_clock else None
        try:
            return simulate([self.tracker], dt=opts.dt, t_max=opts.t_max, on_step=on_step,
                            clock=clock)
        finally:
            if self.ros2 is not None:   # at the goal, on a halt or a failure: the robot stops
                self.ros2.publish_cmd(self.robot_id, 0.0, 0.0)

    def command_out(self, k: int, t: float, v: float, omega: float) -> None:
        """The robot's command for step k, from t: the one place commands leave the tracker
        (the model has applied it already). The ROS 2 output publishes it; another bridge to
        a real robot hooks in here too."""
        if self.ros2 is not None:
            self.ros2.on_command(self.robot_id, k, v, omega)

    def publish_progress(self, k: int, t: float, progress: float, s: float,
                         tracker: PathTracker, final: bool = False) -> None:
        self.last_best = progress
        x, y, psi = tracker.model.pose
        o = tracker.last
        # w: when, in scaled seconds since the common start (t itself in lockstep)
        w = (time.time() - self.t0) * self.options.time_scale if self.options.time_scale > 0 \
            else t
        self.send(P.clock(self.run, self.robot_id), "progress", robot=self.robot_id, k=k,
                  progress=float(progress), t=t, w=float(w), s=float(s), x=float(x), y=float(y),
                  psi=float(psi), parked=bool(tracker.parked),
                  dev_ref=float(o.dev_ref) if o else 0.0,
                  dev_body=float(o.dev_body) if o else 0.0,
                  s_body=float(o.s_body) if o else 0.0, final=final)

    def publish_halt(self, robot: str | None, reason: str, t: float) -> None:
        log(f"tracker {self.id}: halt at t = {t:.2f} s: {reason}")
        self.send(P.halt(self.run), "halt", robot=robot or "", reason=reason, t=t)

    def serve(self) -> int:
        try:
            return super().serve()
        finally:
            if self.ros2 is not None:
                self.ros2.close()

    def _publish_pose(self, t: float, pose) -> None:
        self.send(P.pose(self.run, self.robot_id), "pose", lossy=True, robot=self.robot_id, t=t,
                  x=float(pose[0]), y=float(pose[1]), psi=float(pose[2]))


def main(argv: list[str] | None = None) -> int:
    p = worker_arguments("mapp-tracker", __doc__.splitlines()[0])
    p.add_argument("--model", default=os.environ.get("MAPP_TRACKER_MODEL") or None,
                   help="robot model factory 'package.module:function' taking the "
                                   "scenario robot and returning a RobotModel (default: the "
                                   "built-in unicycle simulation; env MAPP_TRACKER_MODEL)")
    add_ros2_arguments(p)
    args = p.parse_args(argv)
    try:
        factory = load_model_factory(args.model) if args.model else None
    except (ImportError, AttributeError, ValueError) as exc:
        log(f"mapp-tracker: --model: {exc}")
        return 2
    try:
        ros2 = ros2_settings(args)
        if ros2 is not None and ros2.odom and factory is not None:
            raise ValueError("--ros2-odom: the robot's odometry is the model; drop --model")
    except ValueError as exc:
        log(f"mapp-tracker: {exc}")
        return 2
    from common.compiled import CompiledUnavailable
    from common.tracking.nearest_segment import warm
    try:
        warm()   # fail here, not at the first control step
    except CompiledUnavailable as exc:
        log(f"mapp-tracker: {exc}")
        return 1
    return run_worker("mapp-tracker", args, lambda bus, run, worker_id, _previous: TrackerService(
        bus, run, worker_id, model_factory=factory, ros2=ros2, idle_timeout=args.idle_timeout))


if __name__ == "__main__":
    sys.exit(main())
