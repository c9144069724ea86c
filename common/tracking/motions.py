"""A diff-drive robot's motions as its tracker performs them: a turn on the spot at its start,
its curve driven forward or in reverse, a turn on the spot at its goal (the plan entry's
`motions`, docs/formats.md), and `DiffDriveTracker`, the `PathTracker` that does them.

The drive is the PathTracker's, unchanged: in reverse the field steers the robot's
`ReversedBody` (heading + pi, linear command negated), so the vector field and the feedback
linearisation run on a virtual forward robot whose look-ahead point is behind the real body.
A turn sends v = 0 and a turn rate within omega_max, ramped by alpha_max if the robot has it;
the disturbance acts while the wheels turn (the body drifts, common.tracking.margins.
turn_allowance) and not while the robot stands.
"""
from __future__ import annotations

import math
from typing import Sequence

from common.plans.motions import EntryMotions, checked_motions
from common.world.motion import wrap
from common.tracking.disturbances import DisturbanceContext
from common.tracking.margins import turn_allowance
from common.tracking.path import SampledPath
from common.tracking.robot import ReversedBody
from common.tracking.tracker import Observation, PathTracker

TURN_TOL = 1e-3   # rad: a turn is done within this of its heading (and its rate stoppable)
START, DRIVE, GOAL, DONE = "start turn", "drive", "goal turn", "done"


# a plan entry's motions, as the dense check reads them (None: none, the paper's robot)
Motions = EntryMotions
motions_of = checked_motions


def turn_rate(remaining: float, last_w: float, omega_max: float, alpha_max: float | None,
              dt: float) -> float:
    """The turn-rate command of one step that turns by `remaining` rad soonest and stops
    there: at most omega_max, no more than reaches the heading in this step, and with alpha_max
    within alpha_max dt of `last_w` and no faster than still stops in time (braking from w by
    alpha_max dt a step turns w^2 / (2 alpha) + w dt / 2 more)."""
    e = abs(remaining)
    w = min(omega_max, e / dt)
    if alpha_max is not None:
        w = min(w, alpha_max * (math.sqrt(0.25 * dt * dt + 2.0 * e / alpha_max) - 0.5 * dt))
    w = math.copysign(w, remaining)
    if alpha_max is not None:
        w = min(max(w, last_w - alpha_max * dt), last_w + alpha_max * dt)
    return w


class DiffDriveTracker(PathTracker):
    """A diff-drive robot's tracker: its start turn, its drive (forward or reversed), its goal
    turn; PathTracker's options otherwise.

    ``start_pose`` is the robot's (its own heading: the start turn turns it onto the path),
    ``goal_heading`` the heading its goal turn ends on. Phases: the start turn (the robot is at
    its start: progress = departure, as a robot waiting to leave), the drive (PathTracker, its
    progress along the path), the goal turn and done (parked: progress inf). A turn moves only
    while the plan time is past its planned start and the clock advances (s above the s of the
    step before), so a clock that stops (a fault) stops a turn as it stops a drive; once done it
    hands over with a turn rate the next command can take to 0."""

    def __init__(self, path: SampledPath, v: float, *, motions: Motions,
                 start_pose: Sequence[float], goal_heading: float, **kw):
        self.motions = motions   # first: the tube (and so the park radius) counts the turns
        super().__init__(path, v, start_pose=start_pose, **kw)
        if motions.reverse:
            self.drive_model = ReversedBody(self.model)
            self.sign = -1.0
        self.goal_heading = float(goal_heading)
        self.phase = START if motions.start_turn is not None else DRIVE
        self._turned = 0.0            # rad turned in the current turn
        self._turn_angle = 0.0        # rad the current turn must turn
        self._last_psi = float(self.model.pose[2])
        self._last_s = -math.inf      # plan time of the step before
        self.turn_times: dict[str, tuple[float, float]] = {}   # phase -> (first, last moving t)
        self.finished_at: float | None = None   # t the last motion ended (None: not yet)
        self.progress_jump_s = 0.0    # one step's allowed progress jump (common.tracking.clock)
        self._drive_progressed = False
        if self.phase == START:
            self._begin_turn(motions.start_turn.angle, self._drive_heading(0))

    # --- what the turns aim at --------------------------------------------------------------
    def _drive_heading(self, end: int) -> float:
        """The robot's own heading along its drive at the path's start (0) or end (-1)."""
        tangent = self.path.start_heading if end == 0 else self._end_heading()
        return wrap(tangent + (math.pi if self.motions.reverse else 0.0))

    def _end_heading(self) -> float:
        p = self.path.points
        return math.atan2(p[-1, 1] - p[-2, 1], p[-1, 0] - p[-2, 0])

    def _begin_turn(self, angle: float, target: float) -> None:
        """Turn by `angle` as planned, corrected to end exactly on `target` (the heading the
        robot has may differ a little from the one the plan assumed)."""
        psi = float(self.model.pose[2])
        self._turn_angle = angle + wrap(target - (psi + angle))
        self._turned = 0.0
        self._last_psi = psi

    @property
    def tube_radius(self) -> float:
        """PathTracker's tube, widened by the drift of the turns (the start turn's once here:
        its second share in the margin is the clock's, common.tracking.margins)."""
        du = float(getattr(self.disturbance, "du", 0.0))
        start_s, goal_s = self.motions.turn_seconds
        return super().tube_radius + du * (start_s + goal_s)

    @property
    def finish_time_planned(self) -> float:
        """Plan time at which the robot's last motion ends."""
        g = self.motions.goal_turn
        return self.planned_time if g is None else max(self.planned_time, g.start) + g.duration

    # --- the clock --------------------------------------------------------------------------
    def progress(self) -> float:
        if self.phase == START:
            self.progress_jump_s = 0.0
            return self.departure
        if self.phase in (GOAL, DONE):
            self.progress_jump_s = 0.0
            return math.inf
        sigma = super().progress()
        # the drive's first progress: the body may have drifted along the path while it
        # turned (at most Du T_start): one jump of that much is no fault
        if not self._drive_progressed and self.motions.start_turn is not None:
            du = float(getattr(self.disturbance, "du", 0.0))
            self.progress_jump_s = turn_allowance(du, self.motions.start_turn.duration) / self.v
        else:
            self.progress_jump_s = 0.0
        self._drive_progressed = True
        return sigma

    # --- stepping ---------------------------------------------------------------------------
    def step(self, t: float, dt: float, plan_time: float | None = None,
             hold: bool = False) -> tuple[float, float, float]:
        plan_time = t if plan_time is None else plan_time
        advancing = plan_time > self._last_s
        self._last_s = plan_time
        if self.phase == DRIVE and self.parked and self.last_command[1:] == (0.0, 0.0):
            g = self.motions.goal_turn
            if g is None:
                self.phase, self.finished_at = DONE, t
            else:
                self.phase = GOAL
                self._begin_turn(g.angle, self.goal_heading)
        if self.phase == DRIVE:
            return super().step(t, dt, plan_time, hold)
        if self.phase == DONE:
            self.plan_time = plan_time
            self.steps += 1
            return self._turn_step(t, dt, plan_time, 0.0)
        turn = self.motions.start_turn if self.phase == START else self.motions.goal_turn
        w = 0.0
        remaining = self._turn_angle - self._turned
        last_w = self.last_command[2]
        stoppable = self.alpha_max is None or abs(last_w) <= self.alpha_max * dt + 1e-12
        if abs(remaining) <= TURN_TOL and stoppable:   # done: hand over
            if self.phase == START:
                self.phase = DRIVE
                return super().step(t, dt, plan_time, hold)
            self.phase, self.finished_at = DONE, t
        elif plan_time >= turn.start - 1e-9 and advancing:
            w = turn_rate(remaining, last_w, self.omega_max, self.alpha_max, dt)
        elif self.alpha_max is not None:   # paused: brake at alpha_max
            w = min(max(0.0, last_w - self.alpha_max * dt), last_w + self.alpha_max * dt)
        self.plan_time = plan_time
        self.steps += 1
        return self._turn_step(t, dt, plan_time, w)

    def _turn_step(self, t: float, dt: float, plan_time: float, w: float):
        """One step of a turn (or of standing, w = 0): observe, command (0, w), apply."""
        o = self._turn_observation(t, plan_time, held=w == 0.0)
        self.last = o
        if w != 0.0:
            key = self.phase
            first = self.turn_times.get(key, (t, t))[0]
            self.turn_times[key] = (first, t + dt)
            (x, y), q = o.pose[:2], o.reference
            ctx = self._turn_context(t, dt, (x, y), q)
            du = self.disturbance(ctx)
        else:
            du = (0.0, 0.0)
        self.last_command = (t, 0.0, w)
        self.model.apply(0.0, w, dt, du)
        psi = float(self.model.pose[2])
        self._turned += wrap(psi - self._last_psi)
        self._last_psi = psi
        return self.model.pose

    def _turn_point(self, x: float, y: float) -> tuple[float, float]:
        """The point the drive tracks (or tracked) at this end of the path: a look-ahead along
        the drive's heading there, wherever the robot's own heading points while it turns."""
        end = 0 if self.phase == START else -1
        tangent = self.path.start_heading if end == 0 else self._end_heading()
        return x + self.d * math.cos(tangent), y + self.d * math.sin(tangent)

    def _turn_observation(self, t: float, plan_time: float, held: bool) -> Observation:
        x, y, psi = self.model.pose
        qx, qy = self._turn_point(x, y)
        ib, fb, d2b = self._body_nearest(x, y)
        ir, fr, d2r = self.ref_path._nearest_raw(qx, qy, self._hint_ref, self._prev_ref)
        sl = self.path._sl
        s_body = sl[ib] + fb * (sl[ib + 1] - sl[ib])
        return Observation(t, (x, y, psi), (qx, qy), math.sqrt(d2r), math.sqrt(d2b), s_body,
                           self.s_plan(plan_time), self.parked, 0.0, False, held)

    def _turn_context(self, t, dt, xy, q) -> DisturbanceContext:
        """The disturbance's view while turning: the path's frame at the tracked point."""
        i, f, d2 = self.ref_path._nearest_raw(q[0], q[1], self._hint_ref, self._prev_ref)
        pts = self.ref_path.points
        a, b = pts[i], pts[min(i + 1, len(pts) - 1)]
        cx, cy = a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1])
        seg = math.hypot(b[0] - a[0], b[1] - a[1]) or 1.0
        tx, ty = (b[0] - a[0]) / seg, (b[1] - a[1]) / seg
        dist = math.sqrt(d2)
        nx, ny = ((cx - q[0]) / dist, (cy - q[1]) / dist) if dist > 1e-12 else (0.0, 0.0)
        return DisturbanceContext(t, dt, xy, q, (cx, cy), (nx, ny), (tx, ty), dist)

    def observe(self, t: float, plan_time: float | None = None) -> Observation:
        if self.phase == DRIVE:
            return super().observe(t, plan_time)
        plan_time = t if plan_time is None else plan_time
        return self._turn_observation(t, plan_time, held=True)
