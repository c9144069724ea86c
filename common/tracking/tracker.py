"""`PathTracker`: one robot following one planned path with the robust vector field.

Which point is bounded
----------------------
A unicycle is not a single integrator, but the point ``q = p + d (cos psi, sin psi)`` a
look-ahead ``d`` in front of the body centre ``p`` is, exactly, under the feedback linearisation
``v_cmd = cos(psi) ux + sin(psi) uy``, ``w_cmd = (-sin(psi) ux + cos(psi) uy) / d`` -- as long as
``|w_cmd| <= omega_max`` (no saturation).  Therefore:

* the *reference point* ``q`` is what follows the field, and its deviation (``dev_ref``) is what
  the tube bound ``r_control`` applies to;
* the *body centre* ``p`` is within ``d`` of ``q``; its deviation (``dev_body``) is reported too.
  On a straight path under a steady cross-track push the body sits about ``d Du / v`` further out
  than ``q``; on a curve of radius ``R`` it cuts the corner by about ``d^2 / (2R)``.  A strictly
  conservative margin is ``radius + d + r_control`` (``check_margin(..., lookahead=d)``).

To make the *body centre* (the point the planner models) start and rest at the planned poses,
the reference point follows the planned path extended straight past the goal by ``d`` along the
final tangent.  The robot starts with its centre at the path start (so ``q`` is ``d`` down the
path) and ends with its centre on the goal, heading along the final tangent.

Parking
-------
The robot *parks* once ``q`` has reached the end along the path (remaining arc length <=
``goal_tol``) and is within ``park_radius`` of the end point (default ``goal_tol + r_control``:
under a disturbance the reference point is only guaranteed to be inside the tube, and a
worst-case push would keep it at the tube's edge forever).  Without disturbance that is within
``goal_tol`` of the goal.  A parked robot commands zero speeds from then on, and the disturbance
is no longer applied (a robot with stopped wheels does not drift).  Arrival time = first parked
instant.

Acceleration limits
-------------------
With ``a_max`` (m/s^2) the speed scale of the field ramps: towards ``v`` (or ``v_now``) while
the robot may go, towards 0 while the clock holds it, before its departure and once parked, by
at most ``a_max dt`` a step; the goal's brake distance becomes ``v^2 / (2 a_max)`` (the field's
constant deceleration is then a_max).  Progress and the planned arc length follow the plan's
ramped profile (common.plans.ramp).  With ``alpha_max`` (rad/s^2) the turn-rate command moves by
at most ``alpha_max dt`` a step, and the linear one by ``a_max dt``: the commands sent never change
faster than the limits, and the built-in unicycle applies the same limits.  A robot stands
(zero command, no disturbance) only once both commands have reached 0.  Without the limits
nothing of this applies: commands are ``v`` or 0 as before.

Speed and schedule keeping
--------------------------
Plain tracking moves at the constant planned speed ``v``.  With ``schedule_keeping=True`` the
commanded speed is ``v_now = clip(v + k_s (s_plan - s_body), v_min, v_max)`` where
``s_plan = min(v (s - departure), L)`` at the plan time ``s`` (the shared clock,
common.tracking.clock; ``s = t`` without it) and ``s_body`` is the arc length of the body centre's
nearest path point.  The tube bound then holds with ``v_now`` in place of ``v``: a slower robot
has a *wider* tube ``r_control(k_f, Du, v_min)`` (:func:`min_speed_for_margin` gives the slowest
speed that still fits a safety radius), and a faster robot needs ``omega = v_now kappa`` on a
curve of curvature ``kappa`` -- the planner only checked ``kappa <= omega_max / v``, so
``v_max > v`` can saturate the turn rate on the tightest curves.  Defaults: ``v_min = max(0.5 v,
min_speed_for_margin)`` when a safety radius and Du are known (else ``0.5 v``), ``v_max = v``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

from common.tracking.defaults import (DEFAULT_BRAKE_DISTANCE, DEFAULT_GOAL_TOL, DEFAULT_KF, DEFAULT_KS,
                       DEFAULT_LOOKAHEAD)
from common.plans.ramp import SpeedProfile
from common.tracking.disturbances import Disturbance, DisturbanceContext, NoDisturbance
from common.tracking.field import _field
from common.tracking.margins import min_speed_for_margin, r_control, ramp_allowance
from common.tracking.path import SampledPath
from common.tracking.robot import RobotModel, Unicycle


@dataclass(frozen=True)
class Observation:
    """State of one tracker at time ``t`` (before the step from ``t``)."""
    t: float
    pose: tuple[float, float, float]
    reference: tuple[float, float]
    dev_ref: float       # distance of the reference point to the (extended) reference path
    dev_body: float      # distance of the body centre to the planned path
    s_body: float        # arc length of the body centre's nearest point on the planned path
    s_plan: float        # planned arc length at the plan time (min(v t, L) without a clock)
    parked: bool
    v_now: float         # speed scale used by the field for the step from t
    saturated: bool = False  # |w_cmd| > omega_max for the step from t
    held: bool = False   # zero command for the step from t (the clock, or before departure)


class PathTracker:
    """One robot following one planned path with the robust vector field.

    ``path``: a :class:`SampledPath` or points (M, 2) (then ``s`` may give the arc lengths).
    The robot (``model``, default a :class:`Unicycle` with ``omega_max``) starts with its centre at
    the path start, heading along the start tangent (or ``start_pose``).  See the module docstring
    for the reference point, the path end, parking and schedule keeping.
    """

    def __init__(self, path: SampledPath | Any, v: float, *, k_f: float = DEFAULT_KF,
                 d: float = DEFAULT_LOOKAHEAD, omega_max: float = 0.8,
                 model: RobotModel | None = None, disturbance: Disturbance | None = None,
                 s: Any = None, radius: float = 0.055, safety_radius: float | None = None,
                 name: str | None = None, schedule_keeping: bool = False,
                 v_min: float | None = None, v_max: float | None = None, k_s: float = DEFAULT_KS,
                 brake_distance: float = DEFAULT_BRAKE_DISTANCE,
                 goal_tol: float = DEFAULT_GOAL_TOL, park: bool = True,
                 park_radius: float | None = None,
                 start_pose: Sequence[float] | None = None, departure: float = 0.0,
                 a_max: float | None = None, alpha_max: float | None = None):
        if v <= 0 or k_f <= 0 or d <= 0:
            raise ValueError(f"v, k_f and d must be positive (v={v}, k_f={k_f}, d={d})")
        self.path = path if isinstance(path, SampledPath) else SampledPath(path, s)
        self.ref_path = self.path.extended(d)
        self.v = float(v)
        self.k_f = float(k_f)
        self.d = float(d)
        self.omega_max = float(omega_max)
        self.disturbance = disturbance if disturbance is not None else NoDisturbance()
        self.radius = float(radius)
        self.safety_radius = safety_radius
        self.name = name
        self.schedule_keeping = bool(schedule_keeping)
        du = float(getattr(self.disturbance, "du", 0.0))
        if v_min is None:
            v_min = 0.5 * self.v
            if safety_radius is not None and du > 0:
                v_min = max(v_min, min(self.v, min_speed_for_margin(k_f, du, radius,
                                                                    safety_radius)))
        self.v_min = float(v_min)
        self.v_max = float(self.v if v_max is None else v_max)
        if self.v_min > self.v_max:
            raise ValueError(f"v_min {self.v_min} > v_max {self.v_max}")
        self.k_s = float(k_s)
        self.a_max = None if a_max is None else float(a_max)
        self.alpha_max = None if alpha_max is None else float(alpha_max)
        if (self.a_max is not None and not self.a_max > 0) or (
                self.alpha_max is not None and not self.alpha_max > 0):
            raise ValueError(f"a_max and alpha_max must be positive (a_max={a_max}, "
                             f"alpha_max={alpha_max})")
        self.brake = float(brake_distance)
        if self.a_max is not None:   # the field's brake decelerates at a_max
            self.brake = max(self.brake, self.v * self.v / (2.0 * self.a_max))
        self._u = 0.0                # the field's speed scale, ramped (a_max only)
        self.plan_time = 0.0         # the plan time of the last step (the clock's s)
        self.goal_tol = float(goal_tol)
        self.park = bool(park)
        if model is None:
            if start_pose is None:
                x0, y0 = self.path.points[0]
                psi0 = self.path.start_heading
            else:
                x0, y0, psi0 = start_pose
            model = Unicycle(x0, y0, psi0, omega_max=self.omega_max, a_max=self.a_max,
                             alpha_max=self.alpha_max)
        self.model = model
        # the model the field steers: the robot itself, or for a reversed drive its
        # ReversedBody (DiffDriveTracker); commands sent are the robot's own (sign: -1 reversed)
        self.drive_model: RobotModel = model
        self.sign = 1.0
        self.departure = float(departure)   # plan time at which the robot leaves its start
        self.profile = SpeedProfile(self.path.length, self.v, self.a_max)
        if self.a_max is None:
            self.planned_time = self.departure + self.path.length / self.v
        else:
            self.planned_time = self.departure + self.profile.travel_time
        self.parked = False
        self.saturated_steps = 0
        self.steps = 0
        self._hint_ref = 0
        self._hint_body = 0
        self._prev_ref: float | None = None
        self._goal_ref = (float(self.ref_path.points[-1, 0]), float(self.ref_path.points[-1, 1]))
        self.last: Observation | None = None
        self.last_command: tuple[float, float, float] = (0.0, 0.0, 0.0)  # (t, v, w) sent last
        self.park_radius = (self.goal_tol + self.tube_radius if park_radius is None
                            else float(park_radius))

    def _robot_pose(self, pose):
        """The robot's own pose of a pose of the steered model (heading - pi reversed)."""
        if self.sign > 0:
            return pose
        x, y, psi = pose
        return (x, y, psi - math.pi if psi > 0.0 else psi + math.pi)

    def _body_nearest(self, x: float, y: float) -> tuple[int, float, float]:
        # The body centre is within d of the reference point, so its nearest point is a short
        # descent from the reference point's (the two paths share indices up to the goal).  This
        # keeps the two searches on the same branch of the path.
        hint = min(self._hint_ref, self.path.nseg - 1)
        ib, fb, d2b = self.path._nearest_raw(x, y, hint, None)
        self._hint_body = ib
        return ib, fb, d2b

    def _check_park(self, qx: float, qy: float, s_ref: float) -> None:
        if (self.park and not self.parked and s_ref >= self.ref_path.length - self.goal_tol
                and math.hypot(qx - self._goal_ref[0], qy - self._goal_ref[1])
                <= self.park_radius):
            self.parked = True

    @property
    def tube_radius(self) -> float:
        """``r_control`` at the slowest speed the field may use (``v``, or ``v_min`` with
        schedule keeping) and the disturbance bound."""
        du = float(getattr(self.disturbance, "du", 0.0))
        vv = min(self.v, self.v_min) if self.schedule_keeping else self.v
        tube = r_control(self.k_f, du, vv)
        if self.a_max is not None:   # drift while ramping (common.tracking.margins)
            tube += ramp_allowance(du, self.v, self.a_max)
        return tube

    def s_plan(self, plan_time: float) -> float:
        """Planned arc length at plan time ``plan_time`` (at the start until the departure)."""
        if self.a_max is not None:
            return self.profile.arc_at(plan_time - self.departure)
        return min(max(self.v * (plan_time - self.departure), 0.0), self.path.length)

    def progress(self) -> float:
        """The plan time the robot's position corresponds to: departure + s_body / v (with
        a_max: the time the ramped profile reaches s_body; ``inf`` once parked: the plan keeps
        it at its goal for every later plan time)."""
        if self.parked:
            return math.inf
        x, y, _psi = self.drive_model.pose
        ib, fb, _d2 = self._body_nearest(x, y)
        sl = self.path._sl
        if self.a_max is not None:
            return self.departure + self.profile.time_at(sl[ib] + fb * (sl[ib + 1] - sl[ib]))
        return self.departure + (sl[ib] + fb * (sl[ib + 1] - sl[ib])) / self.v

    @property
    def limited(self) -> bool:
        """Whether the commands ramp (a_max or alpha_max given)."""
        return self.a_max is not None or self.alpha_max is not None

    def _hold(self, t, dt, pose, q, dev_ref, dev_body, s_body, s_plan):
        """Zero command for one step; stopped wheels do not drift (no disturbance)."""
        self.last = Observation(t, self._robot_pose(pose), q, dev_ref, dev_body, s_body,
                                s_plan, self.parked, 0.0, False, True)
        self.last_command = (t, 0.0, 0.0)
        self.drive_model.apply(0.0, 0.0, dt, (0.0, 0.0))
        return self.model.pose

    def step(self, t: float, dt: float, plan_time: float | None = None,
             hold: bool = False) -> tuple[float, float, float]:
        """Observe at ``t``, command, advance the model by ``dt``; returns the new pose.

        ``plan_time`` (default ``t``) is where the plan stands (the shared clock); ``hold``
        commands zero speeds for this step (the clock holds the robot); before its departure
        the robot holds too."""
        plan_time = t if plan_time is None else plan_time
        if self.limited:
            return self._step_limited(t, dt, plan_time, hold)
        x, y, psi, c, sn, qx, qy, dev_body, s_body, s_plan = self._locate(plan_time)
        if hold or plan_time < self.departure:
            self.steps += 1
            ir, fr, d2r = self.ref_path._nearest_raw(qx, qy, self._hint_ref, self._prev_ref)
            self._hint_ref, self._prev_ref = ir, math.sqrt(d2r)
            return self._hold(t, dt, (x, y, psi), (qx, qy), math.sqrt(d2r), dev_body, s_body,
                              s_plan)
        v_now = self._scheduled_speed(s_plan, s_body)
        (ux, uy, i, _f, D, s_ref, cx, cy, nx, ny, tx, ty) = _field(
            self.ref_path, qx, qy, self._hint_ref, self._prev_ref, self.k_f, v_now, self.brake)
        self._hint_ref = i
        self._prev_ref = D
        self._check_park(qx, qy, s_ref)
        self.steps += 1
        if self.parked:
            self.last = Observation(t, self._robot_pose((x, y, psi)), (qx, qy), D, dev_body,
                                    s_body, s_plan, True, v_now, False)
            self.last_command = (t, 0.0, 0.0)
            self.drive_model.apply(0.0, 0.0, dt, (0.0, 0.0))
            return self.model.pose
        v_cmd, w_cmd, sat = self._command(ux, uy, c, sn)
        self.last = Observation(t, self._robot_pose((x, y, psi)), (qx, qy), D, dev_body, s_body,
                                s_plan, False, v_now, sat)
        du = self.disturbance(DisturbanceContext(t, dt, (x, y), (qx, qy), (cx, cy), (nx, ny),
                                                 (tx, ty), D))
        self.last_command = (t, self.sign * v_cmd, w_cmd)
        self.drive_model.apply(v_cmd, w_cmd, dt, du)
        return self.model.pose

    def _locate(self, plan_time: float):
        """Pose, heading's cosine and sine, the tracked point ahead of the body, and the body
        centre on the planned path (its deviation and arc length: metrics, schedule keeping)
        against where the plan stands."""
        x, y, psi = self.drive_model.pose
        c, sn = math.cos(psi), math.sin(psi)
        qx, qy = x + self.d * c, y + self.d * sn
        ib, fb, d2b = self._body_nearest(x, y)
        sl = self.path._sl
        s_body = sl[ib] + fb * (sl[ib + 1] - sl[ib])
        return x, y, psi, c, sn, qx, qy, math.sqrt(d2b), s_body, self.s_plan(plan_time)

    def _scheduled_speed(self, s_plan: float, s_body: float) -> float:
        """The speed scale: the plan's speed, or with schedule keeping that corrected by how
        far the body is behind the plan, within [v_min, v_max]."""
        if not self.schedule_keeping:
            return self.v
        v = self.v + self.k_s * (s_plan - s_body)
        return self.v_min if v < self.v_min else (self.v_max if v > self.v_max else v)

    def _command(self, ux: float, uy: float, c: float, sn: float):
        """The unicycle command (v, omega) of the field's velocity at the tracked point, the
        turn rate saturated at omega_max (counted)."""
        v_cmd = c * ux + sn * uy
        w_cmd = (-sn * ux + c * uy) / self.d
        sat = abs(w_cmd) > self.omega_max
        if sat:
            self.saturated_steps += 1
            w_cmd = self.omega_max if w_cmd > 0 else -self.omega_max
        return v_cmd, w_cmd, sat

    def _step_limited(self, t: float, dt: float, plan_time: float, hold: bool):
        """`step` with acceleration limits: the speed scale and the commands ramp (module
        docstring); the robot stands only once its commands are 0."""
        self.plan_time = plan_time
        x, y, psi, c, sn, qx, qy, dev_body, s_body, s_plan = self._locate(plan_time)
        go = not (hold or plan_time < self.departure or self.parked)
        if not go:
            target = 0.0
        else:
            target = self._scheduled_speed(s_plan, s_body)
        if self.a_max is not None:
            step_v = self.a_max * dt
            u = min(max(target, self._u - step_v), self._u + step_v)
            u = max(u, 0.0)
        else:
            u = target
        self._u = u
        _t, last_v, last_w = self.last_command
        last_v = self.sign * last_v    # in the steered robot's frame
        self.steps += 1
        if u == 0.0 and last_v == 0.0 and last_w == 0.0:   # standing: as a plain hold
            ir, fr, d2r = self.ref_path._nearest_raw(qx, qy, self._hint_ref, self._prev_ref)
            self._hint_ref, self._prev_ref = ir, math.sqrt(d2r)
            if self.parked or not go:
                return self._hold(t, dt, (x, y, psi), (qx, qy), math.sqrt(d2r), dev_body,
                                  s_body, s_plan)
        (ux, uy, i, _f, D, s_ref, cx, cy, nx, ny, tx, ty) = _field(
            self.ref_path, qx, qy, self._hint_ref, self._prev_ref, self.k_f, u, self.brake)
        self._hint_ref = i
        self._prev_ref = D
        self._check_park(qx, qy, s_ref)
        v_cmd, w_cmd, sat = self._command(ux, uy, c, sn)
        if self.a_max is not None:
            v_cmd = min(max(v_cmd, last_v - self.a_max * dt), last_v + self.a_max * dt)
        elif not go:
            v_cmd = 0.0
        if self.alpha_max is not None:
            w_cmd = min(max(w_cmd, last_w - self.alpha_max * dt), last_w + self.alpha_max * dt)
        elif not go and u == 0.0:
            w_cmd = 0.0
        moving = v_cmd != 0.0 or w_cmd != 0.0
        # a braking robot is not held: its command is not zero yet (held_fraction, last motion)
        self.last = Observation(t, self._robot_pose((x, y, psi)), (qx, qy), D, dev_body, s_body,
                                s_plan, self.parked, u, sat, not moving)
        du = (self.disturbance(DisturbanceContext(t, dt, (x, y), (qx, qy), (cx, cy), (nx, ny),
                                                  (tx, ty), D)) if moving else (0.0, 0.0))
        self.last_command = (t, self.sign * v_cmd, w_cmd)
        self.drive_model.apply(v_cmd, w_cmd, dt, du)
        return self.model.pose

    def observe(self, t: float, plan_time: float | None = None) -> Observation:
        """Observation at ``t`` without moving (used for the last instant of a simulation)."""
        plan_time = t if plan_time is None else plan_time
        x, y, psi = self.drive_model.pose
        qx, qy = x + self.d * math.cos(psi), y + self.d * math.sin(psi)
        ib, fb, d2b = self._body_nearest(x, y)
        i, f, d2 = self.ref_path._nearest_raw(qx, qy, self._hint_ref, self._prev_ref)
        sl = self.path._sl
        s_body = sl[ib] + fb * (sl[ib + 1] - sl[ib])
        rl = self.ref_path._sl
        self._check_park(qx, qy, rl[i] + f * (rl[i + 1] - rl[i]))
        v_now = self.last.v_now if self.last is not None else self.v
        return Observation(t, self._robot_pose((x, y, psi)), (qx, qy), math.sqrt(d2),
                           math.sqrt(d2b), s_body, self.s_plan(plan_time), self.parked, v_now)
