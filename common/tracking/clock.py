"""The shared execution clock: every tracker follows its plan at one common plan time s.

Pure computation, no I/O (the zenoh side is agent_worker/tracker_service.py, the rule and its
proof docs/tracking.md, the messages docs/protocol.md).

Progress of robot i: the plan time its position corresponds to,
``sigma_i = departure_i + s_body_i / v_i`` (``s_body`` the arc length of the body centre's nearest
path point; ``inf`` once parked at the goal: the plan holds it there for every later s). A
diff-drive robot in its start turn is at its start (``departure_i``), in its goal turn parked
(``inf``); its turns move while s advances (common.tracking.motions).

The clock of one tracker, step k (``known_j`` = the newest progress sample of robot j this
tracker has: j's running maximum at some past step, so never more than BACKSLIDE_S above j's
progress now):

    s_k = min(s_{k-1} + dt, min_j known_j + LEAD_S)

and robot i moves during step k (at its planned speed, the field unchanged) only if
``sigma_i < s_k``; otherwise it holds (v = 0, w = 0). So s never runs faster than the tracker's
own step clock (real time, or the lockstep grid), every robot stays within ``lag_bound(dt)`` of
plan time of every other, and a message that is late, lost or repeated only makes ``known_j``
smaller, which only holds robots back.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from common.tracking.execution import ExecutionStop

LEAD_S = 0.04        # how far (plan seconds) s may run ahead of the least progress known
BACKSLIDE_S = 0.01   # progress may fall back this much below its running maximum, no more
STEP_FACTOR = 4.0    # one step may advance a robot's progress by at most this many dt
BURST_STEPS = 20     # steps a measured pose may lag and then catch up at once (odometry >= 1 / (20 dt))
PROGRESS_EVERY = 2   # steps between progress samples (lockstep exchanges them exactly)


def lag_bound(dt: float, lead: float = LEAD_S) -> float:
    """Largest plan-time gap between any two robots' progress (seconds): the clock's lead over
    the least known progress, plus one step of progress, plus the allowed fall-back."""
    return lead + STEP_FACTOR * dt + BACKSLIDE_S


def ramp_lead_s(v: float, a_max: float | None, du: float = 0.0) -> float:
    """Plan seconds a robot with an acceleration limit may get ahead of its clock beyond one
    step: it is told to stop once its progress reaches s, and braking from v at a_max it covers
    v^2 / (2 a_max) more, plus what the disturbance adds while it brakes (Du v / a_max), at most
    v / (2 a_max) + Du / a_max of plan time at the plan's cruise speed v (0 without a limit; on
    the plan's own ramps the robot is no faster than the plan there). Every tracker checks it
    (ProgressMonitor.update): a robot farther ahead is a fault, so the bound the proof uses is
    checked, not inferred."""
    if a_max is None:
        return 0.0
    return v / (2.0 * a_max) + abs(du) / a_max


def robot_lag_bound(dt: float, v: float, a_max: float | None = None, du: float = 0.0,
                    lead: float = LEAD_S) -> float:
    """The plan-time gap the separation proof books for a robot (docs/tracking.md): the
    lag bound, plus its braking lead with a_max."""
    return lag_bound(dt, lead) + ramp_lead_s(v, a_max, du)


def clock_lag_m(v: float, dt: float, lead: float = LEAD_S, a_max: float | None = None,
                du: float = 0.0) -> float:
    """The lag bound as distance along a path travelled at v: what the safety margin must cover."""
    if a_max is None:
        return v * lag_bound(dt, lead)
    return v * robot_lag_bound(dt, v, a_max, du, lead)


MIN_PROGRESS_RATE = 0.5   # plan seconds per second a moving robot makes at least (docs/tracking.md)


def stop_bound_s(dt: float, lead: float = LEAD_S, ramp_s: float = 0.0) -> float:
    """Simulated seconds within which every robot stands still once a robot's progress stops
    coming: the others' clocks stay within `lead` of its last progress, and a robot reaches its
    clock (at most lead + lag bound of plan time ahead) at MIN_PROGRESS_RATE or faster; a robot
    with an acceleration limit then brakes, for at most `ramp_s` (the largest v / a_max)."""
    return (lead + lag_bound(dt, lead)) / MIN_PROGRESS_RATE + ramp_s


class ProgressFault(RuntimeError):
    """A robot's own progress broke the clock's assumptions (NaN pose, jump, slide back)."""


@dataclass
class ProgressMonitor:
    """Checks one robot's own progress every step and publishes its running maximum.

    A pose that is not finite, a move longer than STEP_FACTOR steps at the robot's top speed, a
    progress step larger than STEP_FACTOR * dt (each plus the steps, up to BURST_STEPS, since
    the pose last changed and that it had not changed before), or a fall of more than
    BACKSLIDE_S below the running maximum are faults: the clock's bound would not hold."""
    dt: float
    best: float = -math.inf
    last_xy: tuple | None = None
    unchanged: int = 0    # steps since the pose last changed
    lagged: int = 0       # the steps it had not changed before that

    def update(self, sigma: float, pose, max_speed: float = math.inf,
               ahead_of: float | None = None, jump: float = 0.0) -> float:
        """Check one progress sample; `jump` (plan s) more is allowed once, where the robot
        says so (a diff-drive robot's drive begins up to its start turn's drift along its path:
        common.tracking.motions)."""
        if not all(math.isfinite(float(c)) for c in pose):
            raise ProgressFault(f"pose is not finite: {tuple(float(c) for c in pose)}")
        # A late odometry sample may be followed at once by the next: that one covers the
        # steps the late one waited too.
        burst = min(self.unchanged + self.lagged, BURST_STEPS)
        if self.last_xy is not None:
            moved = math.hypot(pose[0] - self.last_xy[0], pose[1] - self.last_xy[1])
            # A measured pose (odometry at its own rate) arrives in bursts: it may cover the
            # steps since it last changed, up to BURST_STEPS of them.
            allowed = (STEP_FACTOR + burst) * max_speed * self.dt
            if moved > allowed:
                raise ProgressFault(f"pose jumped by {moved:.3f} m in one step (at most "
                                    f"{allowed:.3f} m)")
            if moved == 0.0:
                self.unchanged += 1
            else:
                self.unchanged, self.lagged = 0, self.unchanged
        self.last_xy = (float(pose[0]), float(pose[1]))
        if math.isnan(sigma):
            raise ProgressFault("progress is NaN")
        if math.isfinite(self.best) and math.isfinite(sigma):
            if sigma > self.best + (STEP_FACTOR + burst) * self.dt + jump + 1e-9:
                raise ProgressFault(f"progress jumped by {sigma - self.best:.3f} s of plan time "
                                    f"in one step (at most {(STEP_FACTOR + burst) * self.dt:.3f} s)")
            if sigma < self.best - BACKSLIDE_S:
                raise ProgressFault(f"progress fell back by {self.best - sigma:.3f} s of plan "
                                    f"time (at most {BACKSLIDE_S:.3f} s)")
        if ahead_of is not None and math.isfinite(sigma) and sigma > ahead_of + jump + 1e-9:
            # a braking robot (a_max) that overran its clock by more than the lead booked
            raise ProgressFault(f"progress {sigma:.3f} s is ahead of the clock by more than its "
                                f"braking lead allows (at most {ahead_of:.3f} s)")
        self.best = max(self.best, sigma)
        return self.best


@dataclass
class SharedClock:
    """One tracker's view of the clock: the latest progress heard from every robot and s."""
    robots: list[str]
    dt: float
    lead: float = LEAD_S
    s: float = 0.0
    known: dict = field(default_factory=dict)   # robot -> (sample step, progress)
    steps: int = 0

    def hear(self, robot: str, step: int, progress: float) -> None:
        """A progress sample; older or equal samples (late, repeated) change nothing."""
        if robot not in self.robots or not isinstance(progress, (int, float)):
            return
        old = self.known.get(robot)
        if old is None or step > old[0]:
            # progress is a running maximum at the sender; max() keeps it so here too
            self.known[robot] = (step, max(float(progress), old[1]) if old else float(progress))

    def least_known(self) -> float:
        """The smallest latest-known progress; -inf while a robot was never heard from."""
        if len(self.known) < len(self.robots):
            return -math.inf
        return min(p for _, p in self.known.values())

    def limit(self) -> float:
        return self.least_known() + self.lead

    def binding(self) -> list[str]:
        """Robots whose known progress would hold s below s + dt at the next advance."""
        if not self.steps:
            return []
        return [r for r in self.robots
                if self.known.get(r, (0, -math.inf))[1] + self.lead < self.s + self.dt]

    def advance(self) -> float:
        """s for this step: s_0 = 0, then one dt more unless the least known progress holds it
        (never backwards)."""
        if self.steps:
            self.s = max(self.s, min(self.s + self.dt, self.limit()))
        self.steps += 1
        return self.s


def monitored_progress(tracker, monitor: ProgressMonitor) -> float:
    """A tracker's progress, checked; ExecutionStop (naming the robot) on a fault."""
    try:
        sigma = tracker.progress()
        du = float(getattr(tracker.disturbance, "du", 0.0))
        top = max(tracker.v, tracker.v_max) + du
        a_max = getattr(tracker, "a_max", None)
        ahead_of = None
        if a_max is not None and tracker.steps:   # its clock's s of the last step + the lead
            # a robot waiting for its departure stands where the plan has it at the departure
            # (its progress is the departure time): the lead counts from then
            ahead_of = (max(tracker.plan_time, tracker.departure) + STEP_FACTOR * monitor.dt
                        + ramp_lead_s(tracker.v, a_max, du))
        jump = getattr(tracker, "progress_jump_s", 0.0)
        monitor.update(sigma, tracker.model.pose, top, ahead_of, jump)
    except ProgressFault as exc:
        raise ExecutionStop(tracker.name, f"robot {tracker.name}: {exc}") from None
    return sigma


class LockstepClock:
    """The clock of an in-process lockstep execution: every PROGRESS_EVERY steps each robot's
    progress sample is known to all at once, exactly what the tracker processes exchange."""

    def __init__(self, names: list[str], dt: float, lead: float = LEAD_S):
        self.names = list(names)
        self.clock = SharedClock(self.names, dt, lead)
        self.monitors = [ProgressMonitor(dt) for _ in self.names]

    def __call__(self, k: int, t: float, trackers) -> tuple[float, list[float]]:
        progress = [monitored_progress(tr, m) for tr, m in zip(trackers, self.monitors)]
        if k % PROGRESS_EVERY == 0:
            for name, m in zip(self.names, self.monitors):
                self.clock.hear(name, k, m.best)
        return self.clock.advance(), progress
