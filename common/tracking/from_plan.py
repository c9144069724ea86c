"""From a plan to trackers: the options every tracker shares, the plan's margins, and one
robot's `PathTracker` for its plan entry (a `DiffDriveTracker` for an entry with `motions`)."""
from __future__ import annotations

import importlib
from dataclasses import asdict, dataclass
from typing import Callable

import numpy as np

from common.world.model import Robot
from common.plans.validate import dense_curve
from common.tracking.clock import clock_lag_m, lag_bound, robot_lag_bound
from common.tracking.defaults import DEFAULT_DT, DEFAULT_KF, DEFAULT_LOOKAHEAD
from common.tracking.disturbances import MODES, make_disturbance
from common.tracking.margins import (check_margin, max_safe_disturbance, r_control,
                                     ramp_allowance, turn_allowance)
from common.tracking.motions import DiffDriveTracker, motions_of
from common.tracking.path import SampledPath
from common.tracking.robot import RobotModel
from common.tracking.tracker import PathTracker

@dataclass(frozen=True)
class TrackOptions:
    disturbance: float = 0.0          # Du, m/s
    mode: str = "random"              # a name in disturbances.MODES
    k_f: float = DEFAULT_KF
    dt: float = DEFAULT_DT
    t_max: float = 60.0               # simulated seconds (all trackers share the grid)
    schedule_keeping: bool = False
    seed: int = 1
    time_scale: float = 0.0           # 0: lockstep (as fast as possible, deterministic)
    shared_clock: bool = True         # follow the plan at the common plan time (common.tracking.clock)
    fault_timeout_s: float = 0.0      # wall s without a robot's progress = fault (0: 10 lockstep,
                                      # 2 real time)

    def __post_init__(self):
        if self.fault_timeout_s <= 0:
            object.__setattr__(self, "fault_timeout_s", 10.0 if self.time_scale <= 0 else 2.0)

    def to_wire(self) -> dict:
        return asdict(self)

    @classmethod
    def from_wire(cls, data: dict) -> "TrackOptions":
        known = {k: data[k] for k in cls.__dataclass_fields__ if k in data}
        opts = cls(**known)
        if opts.mode not in MODES or not (opts.dt > 0 and opts.t_max > 0
                                                         and opts.disturbance >= 0):
            raise ValueError(f"bad track options {data!r}")
        return opts


def execution_lag_m(v: float, dt: float = DEFAULT_DT, shared_clock: bool = True,
                    a_max: float | None = None, du: float = 0.0) -> float:
    """The shared clock's lag bound as path length at speed v (0 without the clock); with
    a_max it includes the robot's braking lead (common.tracking.clock.ramp_lead_s)."""
    return clock_lag_m(v, dt, a_max=a_max, du=du) if shared_clock else 0.0


def _ramp_terms(robot: Robot, v: float, du: float, dt: float, shared_clock: bool
                ) -> tuple[float, float]:
    """(clock lag, ramp allowance) in metres that the margin books for `robot` at Du."""
    lag = execution_lag_m(v, dt, shared_clock, robot.a_max, du)
    ramp = 0.0 if robot.a_max is None else ramp_allowance(du, v, robot.a_max)
    return lag, ramp


def turn_seconds(entry: dict | None) -> tuple[float, float]:
    """(start turn, goal turn) seconds of a plan entry's motions; (0, 0) without (or None)."""
    motions = None if entry is None else motions_of(entry)
    return (0.0, 0.0) if motions is None else motions.turn_seconds


def _entries_for(robots: list[Robot], entries) -> list:
    """The plan entries aligned with `robots` (a list in robot order, or a plan's id -> entry
    mapping); None for every robot when not given."""
    if entries is None:
        return [None] * len(robots)
    if isinstance(entries, dict):
        return [entries.get(r.id) for r in robots]
    entries = list(entries)
    if len(entries) != len(robots):
        raise ValueError(f"{len(entries)} plan entries for {len(robots)} robots")
    return entries


def _safe_du(robot: Robot, v: float, k_f: float, dt: float, shared_clock: bool,
             turns: tuple[float, float] = (0.0, 0.0)) -> float:
    """The largest Du robot's safety radius covers (docs/tracking.md)."""
    body = robot.radius + DEFAULT_LOOKAHEAD
    if robot.a_max is None and turns == (0.0, 0.0):
        return max_safe_disturbance(k_f, v, body + execution_lag_m(v, dt, shared_clock),
                                    robot.safety_radius)

    # With a_max or turns the lag, the ramps and the turns' drift grow with Du: the largest
    # Du that fits, by bisection (every term is increasing in Du), rounded down.
    def fits(du: float) -> bool:
        lag, ramp = _ramp_terms(robot, v, du, dt, shared_clock)
        return (body + lag + ramp + turn_allowance(du, *turns) + r_control(k_f, du, v)
                <= robot.safety_radius)
    lo, hi = 0.0, max_safe_disturbance(k_f, v, body, robot.safety_radius)
    if not fits(lo):
        return 0.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if fits(mid) else (lo, mid)
    return lo


def safe_disturbance(robots: list[Robot], speeds: list[float], k_f: float = DEFAULT_KF, *,
                     dt: float = DEFAULT_DT, shared_clock: bool = True,
                     entries=None) -> float:
    """The largest Du that every robot's safety radius covers: radius + look-ahead d +
    r_control + clock lag (+ the ramps' terms with a_max, + the turns' drift of a diff-drive
    entry) <= rho (docs/tracking.md: then no two bodies touch). `entries`: the plan entries
    (in robot order, or by id) whose turns on the spot count; without them, none do."""
    return min(_safe_du(r, v, k_f, dt, shared_clock, turn_seconds(e))
               for r, v, e in zip(robots, speeds, _entries_for(robots, entries)))


def margin_problems(robots: list[Robot], speeds: list[float], du: float,
                    k_f: float = DEFAULT_KF, *, dt: float = DEFAULT_DT,
                    shared_clock: bool = True, entries=None) -> list[str]:
    """Why each robot's safety radius does not cover Du (empty: every one does); `entries`
    as for safe_disturbance."""
    out = []
    for r, v, e in zip(robots, speeds, _entries_for(robots, entries)):
        lag, ramp = _ramp_terms(r, v, du, dt, shared_clock)
        turns = turn_seconds(e)
        plain = r.a_max is None and turns == (0.0, 0.0)
        msg = check_margin(k_f, du, v, r.radius, r.safety_radius, robot=r.id,
                           lookahead=DEFAULT_LOOKAHEAD, lag=lag, ramp=ramp,
                           turn=turn_allowance(du, *turns),
                           safe_du=None if plain else _safe_du(r, v, k_f, dt, shared_clock,
                                                               turns))
        if msg:
            out.append(msg)
    return out


def clock_bounds(plan: dict, scenario, options: TrackOptions) -> tuple[float, float]:
    """(the largest plan-time gap the proof books for a robot, the longest braking v / a_max)
    of a plan's execution: (lag_bound(dt), 0) without acceleration limits."""
    entries = {r["id"]: r for r in plan["robots"]}
    lag, brake = lag_bound(options.dt), 0.0
    for r in scenario.robots:
        if r.a_max is not None and r.id in entries:
            v = float(entries[r.id]["speed"])
            lag = max(lag, robot_lag_bound(options.dt, v, r.a_max, options.disturbance))
            brake = max(brake, v / r.a_max)
    return lag, brake


def make_tracker(robot: Robot, index: int, entry: dict, options: TrackOptions,
                 model: RobotModel | None = None) -> PathTracker:
    """One robot's tracker. `model` replaces the built-in unicycle (e.g. a real robot's driver
    that applies (v, w) commands and reports its pose); the controller is the same."""
    dc = dense_curve(robot, entry, n=4000)
    path = SampledPath(dc.points, dc.arc)
    disturbance = make_disturbance(options.mode, options.disturbance, options.seed, index)
    kw = dict(k_f=options.k_f, omega_max=robot.omega_max,
              disturbance=disturbance, radius=robot.radius,
              safety_radius=robot.safety_radius, name=robot.id,
              schedule_keeping=options.schedule_keeping, v_min=robot.v_min
              if options.schedule_keeping else None,
              v_max=robot.v_max if options.schedule_keeping else None,
              model=model, departure=departure(entry), a_max=robot.a_max,
              alpha_max=robot.alpha_max)
    motions = motions_of(entry)
    if motions is None:   # the paper's robot: forward from the path's own start heading
        return PathTracker(path, float(entry["speed"]), **kw)
    # a diff-drive robot starts at its start pose and turns onto its path (common.tracking.motions)
    return DiffDriveTracker(path, float(entry["speed"]), motions=motions,
                            start_pose=tuple(robot.start), goal_heading=robot.goal[2], **kw)


def departure(entry: dict) -> float:
    """A plan entry's optional departure (s after t = 0 at which the robot leaves its start)."""
    value = float(entry.get("departure", 0.0) or 0.0)
    if not (value >= 0.0 and np.isfinite(value)):
        raise ValueError(f"robot {entry.get('id')!r}: departure {value!r} must be >= 0")
    return value


def load_model_factory(spec: str) -> Callable[[Robot], RobotModel]:
    """'package.module:function' -> function(robot) returning a RobotModel at robot.start."""
    module_name, _, attr = spec.partition(":")
    if not module_name or not attr:
        raise ValueError(f"--model {spec!r}: expected 'package.module:function'")
    return getattr(importlib.import_module(module_name), attr)
