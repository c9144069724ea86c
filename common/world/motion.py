"""A robot's motion model: what it can do, asked by the planner, the checks and the trackers.

Two models (a robot's `model` field; docs/formats.md):

* `Unicycle`, the paper's: it drives forward at one constant speed v in [v_min, v_max] along a
  path of curvature at most omega_max / v, and never turns on the spot.
* `DiffDrive`: the same unicycle that may also stop and turn on the spot (|omega| <= omega_max,
  ramped by alpha_max if given) at its start and its goal, and, with `reverse`, drive its path
  backwards (at a speed in [v_min, v_reverse_max], default v_max).

A model answers: the speeds it may drive in a direction, how long a turn on the spot of an
angle takes, whether it can leave (reach) a pose along another heading than the pose's own, and
a lower bound on its trip. A new model (a car with a fixed minimum turning radius, say) is one
more class here and its name in `common.world.model.MOTION_MODELS`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from common.world.model import Robot

FORWARD, REVERSE = "forward", "reverse"
TURN_TOLERANCE = 1e-9   # relative: a turn's duration may undercut its minimum by this much


def wrap(angle: float) -> float:
    """An angle in (-pi, pi]."""
    a = math.fmod(angle + math.pi, 2.0 * math.pi)
    if a <= 0.0:
        a += 2.0 * math.pi
    return a - math.pi


@dataclass(frozen=True)
class Unicycle:
    """The paper's forward-only robot."""
    robot: Robot
    name = "unicycle"
    turns_in_place = False

    @property
    def directions(self) -> tuple[str, ...]:
        return (FORWARD,)

    def speeds(self, direction: str = FORWARD) -> tuple[float, float]:
        """(slowest, fastest) speed along a path driven in `direction`."""
        if direction != FORWARD:
            raise ValueError(f"robot {self.robot.id!r} ({self.name}) cannot drive {direction}")
        return self.robot.v_min, self.robot.v_max

    def turn_time(self, angle: float) -> float:
        """Seconds to turn on the spot by `angle` (inf: it cannot)."""
        return 0.0 if angle == 0.0 else math.inf

    def trip_bound_s(self, distance: float, turn: float) -> float:
        """A lower bound on the time of a trip of straight-line `distance` whose heading must
        change by `turn` (wrapped); the Dubins bound (common.bounds) is tighter for this
        model and used instead."""
        return distance / self.robot.v_max


@dataclass(frozen=True)
class DiffDrive(Unicycle):
    """A unicycle that may also turn on the spot and, with `reverse`, drive backwards."""
    name = "diff-drive"
    turns_in_place = True

    @property
    def directions(self) -> tuple[str, ...]:
        return (FORWARD, REVERSE) if self.robot.reverse else (FORWARD,)

    def speeds(self, direction: str = FORWARD) -> tuple[float, float]:
        r = self.robot
        if direction == FORWARD:
            return r.v_min, r.v_max
        if direction == REVERSE and r.reverse:
            return r.v_min, (r.v_reverse_max if r.v_reverse_max is not None else r.v_max)
        raise ValueError(f"robot {r.id!r} cannot drive {direction} (reverse = false)")

    def turn_time(self, angle: float) -> float:
        """|angle| / omega_max, or with alpha_max the time of a turn ramped from rest to rest
        (a trapezoid, a triangle if the turn is too short to reach omega_max)."""
        a, w = abs(angle), self.robot.omega_max
        alpha = self.robot.alpha_max
        if a == 0.0:
            return 0.0
        if alpha is None:
            return a / w
        if a >= w * w / alpha:
            return a / w + w / alpha
        return 2.0 * math.sqrt(a / alpha)

    def trip_bound_s(self, distance: float, turn: float) -> float:
        """No faster than the straight line at the fastest speed, nor than turning the whole
        heading change on the spot (a path may share it, so the larger of the two)."""
        fastest = max(self.speeds(d)[1] for d in self.directions)
        return max(distance / fastest, abs(wrap(turn)) / self.robot.omega_max)


_MODELS = {Unicycle.name: Unicycle, DiffDrive.name: DiffDrive}


def model_of(robot: Robot) -> Unicycle:
    """The motion model of `robot` (its `model` field)."""
    return _MODELS[robot.model](robot)
