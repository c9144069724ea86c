"""Robot models that fail on purpose, for the execution-fault tests.

`mapp-tracker --model fault_models:from_env` (or MAPP_TRACKER_MODEL) with
MAPP_TEST_FAULT = "ROBOT:KIND:AFTER_S": robot ROBOT reports a NaN pose (KIND nan) or jumps 0.3 m
sideways (KIND jump) once AFTER_S seconds of simulated time have passed; every other robot is
the plain unicycle. "ROBOT:drift:AFTER_S:VX:VY": from then on, while its wheels turn, ROBOT also
slides at (VX, VY) m/s in the world frame (a slope, slipping wheels): a disturbance the
trackers do not know of and that no safety margin was planned for.
"""
from __future__ import annotations

import math
import os

from common.tracking.robot import Unicycle


class DriftingUnicycle(Unicycle):
    def __init__(self, robot, after_s: float, drift: tuple[float, float]):
        super().__init__(*robot.start, omega_max=robot.omega_max)
        self.after_s = after_s
        self.drift = drift
        self.elapsed = 0.0

    def apply(self, v_cmd, w_cmd, dt, disturbance):
        self.elapsed += dt
        if self.elapsed > self.after_s and v_cmd != 0.0:
            disturbance = (disturbance[0] + self.drift[0], disturbance[1] + self.drift[1])
        super().apply(v_cmd, w_cmd, dt, disturbance)


class FailingUnicycle(Unicycle):
    def __init__(self, robot, kind: str, after_s: float):
        super().__init__(*robot.start, omega_max=robot.omega_max)
        self.kind = kind
        self.after_s = after_s
        self.elapsed = 0.0
        self.failed = False

    def apply(self, v_cmd, w_cmd, dt, disturbance):
        super().apply(v_cmd, w_cmd, dt, disturbance)
        self.elapsed += dt
        if not self.failed and self.elapsed >= self.after_s:
            self.failed = True
            if self.kind == "jump":
                self.x += 0.3 * -math.sin(self.psi)
                self.y += 0.3 * math.cos(self.psi)

    @property
    def pose(self):
        if self.failed and self.kind == "nan":
            return (math.nan, math.nan, self.psi)
        return (self.x, self.y, self.psi)


def from_env(robot):
    target, kind, after, *drift = os.environ["MAPP_TEST_FAULT"].split(":")
    if robot.id != target:
        return Unicycle(*robot.start, omega_max=robot.omega_max)
    if kind == "drift":
        return DriftingUnicycle(robot, float(after), (float(drift[0]), float(drift[1])))
    return FailingUnicycle(robot, kind, float(after))
