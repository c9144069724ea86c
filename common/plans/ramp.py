"""A plan's speed profile along its path: constant speed, or ramped by the robot's a_max.

Without `a_max` a robot drives its path at the constant plan speed v from its departure on (the
paper's timing). With `a_max` the plan's promise is the trapezoid (docs/formats.md): from rest at
the departure it accelerates at a_max to v, cruises, and decelerates at a_max to rest at the
goal; a path too short to reach v (length < v^2 / a_max) is a triangle with top speed
sqrt(a_max length). Travel time: length / v + v / a_max (trapezoid), 2 sqrt(length / a_max)
(triangle).

How far the ramped schedule is behind the constant-speed one: at every instant the arc length of
the trapezoid is within ``v^2 / (2 a_max)`` of min(v t, length) (the gap opens during the
acceleration, stays while cruising and closes during the deceleration; for a triangle it is at
most length / 2 < v^2 / (2 a_max)). A path is 1-Lipschitz in its arc length, so the ramped
position is within `schedule_gap` of the constant-speed position: the planner keeps that much
more separation per robot (common.planner.constraints.separation_needed) and the dense check
checks the ramped schedule itself (common.plans.validate).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


def schedule_gap(speed, a_max: float | None):
    """Largest distance along the path between the ramped and the constant-speed schedule of
    the same speed and departure (m): v^2 / (2 a_max); 0 without a limit. Arrays broadcast."""
    if a_max is None:
        return 0.0
    return speed * speed / (2.0 * a_max)


@dataclass(frozen=True)
class SpeedProfile:
    """Arc length against time since departure for a path of `length` at plan speed `speed`,
    ramped at `a_max` (None: constant speed)."""
    length: float
    speed: float
    a_max: float | None = None

    @property
    def top_speed(self) -> float:
        """The cruise speed: v, or sqrt(a_max length) on a path too short to reach it."""
        if self.a_max is None:
            return self.speed
        return min(self.speed, math.sqrt(self.a_max * self.length))

    @property
    def ramp_time(self) -> float:
        """Seconds of each ramp (0 without a limit)."""
        return 0.0 if self.a_max is None else self.top_speed / self.a_max

    @property
    def ramp_length(self) -> float:
        """Arc length of each ramp."""
        return 0.0 if self.a_max is None else 0.5 * self.top_speed * self.ramp_time

    @property
    def travel_time(self) -> float:
        if self.a_max is None:
            return self.length / self.speed
        vp = self.top_speed
        if vp <= 0.0:
            return 0.0
        return 2.0 * self.ramp_time + (self.length - 2.0 * self.ramp_length) / vp

    def arc_at(self, tau):
        """Arc length at time `tau` after the departure (at the start before, at the goal
        after the arrival); floats or arrays."""
        tau = np.asarray(tau, dtype=float)
        L, v = self.length, self.speed
        if self.a_max is None:
            out = np.clip(v * tau, 0.0, L)
        else:
            a, vp, t1, d1, T = self.a_max, self.top_speed, self.ramp_time, self.ramp_length, \
                self.travel_time
            t = np.clip(tau, 0.0, T)
            out = np.where(t < t1, 0.5 * a * t * t,
                           np.where(t <= T - t1, d1 + vp * (t - t1),
                                    L - 0.5 * a * (T - t) * (T - t)))
            out = np.clip(out, 0.0, L)
        return float(out) if out.ndim == 0 else out

    def time_at(self, arc: float) -> float:
        """Time after the departure at which the profile reaches arc length `arc` (the
        inverse of arc_at on [0, length])."""
        L = self.length
        arc = min(max(float(arc), 0.0), L)
        if self.a_max is None:
            return arc / self.speed
        a, vp, t1, d1, T = (self.a_max, self.top_speed, self.ramp_time, self.ramp_length,
                            self.travel_time)
        if arc < d1:
            return math.sqrt(2.0 * arc / a)
        if arc <= L - d1:
            return t1 + (arc - d1) / vp
        return T - math.sqrt(max(0.0, 2.0 * (L - arc) / a))

    def speed_at(self, tau: float) -> float:
        """Planned speed at time `tau` after the departure."""
        if self.a_max is None:
            return self.speed if 0.0 <= tau < self.travel_time else 0.0
        T = self.travel_time
        if not 0.0 <= tau <= T:
            return 0.0
        return min(self.top_speed, self.a_max * tau, self.a_max * (T - tau))
