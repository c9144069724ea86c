"""Robot models a tracker drives: the `RobotModel` interface and the built-in unicycle."""
from __future__ import annotations

import math
from typing import Protocol, Sequence, runtime_checkable


@runtime_checkable
class RobotModel(Protocol):
    """A robot driven by a linear and an angular speed command, perturbed by a velocity ``du``."""

    @property
    def pose(self) -> tuple[float, float, float]: ...

    def apply(self, v_cmd: float, w_cmd: float, dt: float, disturbance: Sequence[float]) -> None:
        ...


class Unicycle:
    """``x' = v cos psi + du_x``, ``y' = v sin psi + du_y``, ``psi' = w``, ``|w| <= omega_max``,
    and with ``a_max`` / ``alpha_max`` ``|v' | <= a_max``, ``|w'| <= alpha_max`` (per step).

    Integrated exactly for inputs held constant over the step (zero-order hold).
    """

    def __init__(self, x: float = 0.0, y: float = 0.0, psi: float = 0.0,
                 omega_max: float = math.inf, v_max: float = math.inf,
                 a_max: float | None = None, alpha_max: float | None = None):
        self.x = float(x)
        self.y = float(y)
        self.psi = float(psi)
        self.omega_max = float(omega_max)
        self.v_max = float(v_max)
        self.last_v = 0.0
        self.last_w = 0.0
        # a base's acceleration limits (None: none): what it applies moves from the last
        # applied speeds by at most a_max dt and alpha_max dt, whatever is commanded
        self.a_max = a_max
        self.alpha_max = alpha_max

    @property
    def pose(self) -> tuple[float, float, float]:
        return (self.x, self.y, self.psi)

    def apply(self, v_cmd: float, w_cmd: float, dt: float, disturbance: Sequence[float]) -> None:
        vm, wm = self.v_max, self.omega_max
        v = -vm if v_cmd < -vm else (vm if v_cmd > vm else v_cmd)
        w = -wm if w_cmd < -wm else (wm if w_cmd > wm else w_cmd)
        if self.a_max is not None:
            v = min(max(v, self.last_v - self.a_max * dt), self.last_v + self.a_max * dt)
        if self.alpha_max is not None:
            w = min(max(w, self.last_w - self.alpha_max * dt), self.last_w + self.alpha_max * dt)
        psi = self.psi
        if abs(w * dt) < 1e-9:
            c, s_ = math.cos(psi + 0.5 * w * dt), math.sin(psi + 0.5 * w * dt)
            self.x += v * c * dt
            self.y += v * s_ * dt
        else:
            p2 = psi + w * dt
            self.x += v / w * (math.sin(p2) - math.sin(psi))
            self.y -= v / w * (math.cos(p2) - math.cos(psi))
        self.x += disturbance[0] * dt
        self.y += disturbance[1] * dt
        p = psi + w * dt
        if p > math.pi or p <= -math.pi:
            p = (p + math.pi) % (2.0 * math.pi) - math.pi
        self.psi = p
        self.last_v = v
        self.last_w = w


class ReversedBody:
    """A robot driven backwards, seen as the forward robot the field steers: its heading is the
    robot's + pi and a linear command v reaches the robot as -v (the turn rate is the same).
    The reference point a look-ahead 'ahead' of this virtual robot is behind the real body."""

    def __init__(self, robot: RobotModel):
        self.robot = robot

    @property
    def pose(self) -> tuple[float, float, float]:
        x, y, psi = self.robot.pose
        p = psi + math.pi
        return (x, y, p - 2.0 * math.pi if p > math.pi else p)

    def apply(self, v_cmd: float, w_cmd: float, dt: float, disturbance: Sequence[float]) -> None:
        self.robot.apply(-v_cmd, w_cmd, dt, disturbance)
