"""One robot's execution record as plain lists (the `tracked` message, or rebuilt from the
progress stream of a lost tracker), and the merge of the robots' records on the common time
grid k * dt into one `Execution` for the report's metrics."""
from __future__ import annotations

import math

import numpy as np

from common.tracking.defaults import DEFAULT_LOOKAHEAD
from common.tracking.execution import Execution
from common.tracking.from_plan import departure
from common.plans.ramp import SpeedProfile
from common.tracking.margins import r_control, ramp_allowance

_ARRAYS = ("poses", "references", "dev_ref", "dev_body", "s_actual", "s_plan", "v_now",
           "parked", "saturated", "plan_time", "held", "progress")
_SCALARS = ("radii", "planned_time", "tube_radius", "saturated_fraction")


def record_to_wire(execution: Execution, wall: list[float] | None = None) -> dict:
    """One robot's record as plain lists (for a message). `wall`: when each instant was
    observed, in scaled seconds since the common start (real time only)."""
    out = {name: getattr(execution, name)[0].tolist() for name in _ARRAYS}
    out.update({name: float(getattr(execution, name)[0]) for name in _SCALARS})
    out["times"] = execution.times.tolist()
    out["name"] = execution.names[0]
    if wall is not None:
        out["wall"] = list(wall[:len(out["times"])])
    if execution.finish_time is not None:   # a diff-drive robot's goal turn's end (nan: none)
        out["finish_time"] = float(execution.finish_time[0])
    return out


def on_wall_grid(record: dict, dt: float, end: float) -> dict:
    """A real-time record resampled on the grid k * dt of scaled wall time: at each instant the
    state its tracker had reached by then (a tracker that fell behind its pacing drove a robot
    that was, in wall time, slower). Robots are compared where they were at the same moment."""
    wall = np.asarray(record["wall"], dtype=float)
    n = len(wall)
    grid = np.round(np.arange(int(math.ceil(end / dt - 1e-9)) + 1) * dt, 12)
    idx = np.clip(np.searchsorted(wall, grid + 1e-9, side="right") - 1, 0, n - 1)
    out = dict(record)
    for name in _ARRAYS:
        out[name] = np.asarray(record[name])[:n][idx]
    after = grid > wall[-1] + 1e-9      # its record had ended: the robot stood still since
    out["v_now"] = np.where(after, 0.0, out["v_now"])
    out["held"] = np.where(after, True, out["held"])
    out["times"] = grid
    return out


def merge_records(records: list[dict], fault: dict | None = None) -> Execution:
    """Robots' records (same time grid k * dt) -> one Execution. A record that ends early (its
    robot stopped on a fault) is continued by holding its last instant: a stopped robot stays
    where it stood, with zero speed."""
    if all("wall" in r and len(r["wall"]) for r in records):
        end = max(float(r["wall"][-1]) for r in records)
        dt = float(records[0]["times"][1] - records[0]["times"][0])
        records = [on_wall_grid(r, dt, end) for r in records]
    longest = max(records, key=lambda r: len(r["times"]))
    times = np.asarray(longest["times"], dtype=float)
    n_t = len(times)

    def padded(r, name):
        a = np.asarray(r[name])
        if len(a) >= n_t:
            return a[:n_t]
        tail = np.repeat(a[-1:], n_t - len(a), axis=0)
        if name == "v_now":
            tail = np.zeros_like(tail)
        elif name == "held":
            tail = np.ones_like(tail)
        return np.concatenate([a, tail])

    arrays = {name: np.stack([padded(r, name) for r in records]) for name in _ARRAYS}
    for name in ("parked", "saturated", "held"):
        arrays[name] = arrays[name].astype(bool)
    scalars = {name: np.array([float(r[name]) for r in records]) for name in _SCALARS}
    finish = (np.array([float(r.get("finish_time", np.nan)) for r in records])
              if any("finish_time" in r for r in records) else None)
    return Execution(names=[r["name"] for r in records], times=times, **arrays, **scalars,
                     fault=fault, finish_time=finish)


def record_from_progress(samples: list[dict], robot, entry: dict, options) -> dict:
    """A lost tracker's record, from the `progress` messages it published (every
    PROGRESS_EVERY steps; each sample held to the next). `robot`: the scenario's Robot,
    `entry`: its plan entry, `options`: the TrackOptions of the execution."""
    samples = samples or [{
        "k": 0, "t": 0.0, "x": robot.start[0], "y": robot.start[1], "psi": robot.start[2],
        "progress": departure(entry), "s": 0.0, "dev_ref": 0.0, "dev_body": 0.0,
        "s_body": 0.0, "parked": False}]
    k_last = int(samples[-1]["k"])
    rows = []
    it = iter(samples)
    cur = next(it)
    nxt = next(it, None)
    for k in range(k_last + 1):
        while nxt is not None and int(nxt["k"]) <= k:
            cur, nxt = nxt, next(it, None)
        rows.append(cur)
    d = DEFAULT_LOOKAHEAD
    speed = float(entry["speed"])
    profile = SpeedProfile(float(entry["length"]), speed, robot.a_max)

    def col(name, default=0.0):
        return [float(r.get(name, default)) for r in rows]
    record = {
        "times": [k * options.dt for k in range(k_last + 1)],
        "name": robot.id,
        "poses": [[float(r["x"]), float(r["y"]), float(r["psi"])] for r in rows],
        "references": [[float(r["x"]) + d * np.cos(r["psi"]),
                        float(r["y"]) + d * np.sin(r["psi"])] for r in rows],
        "dev_ref": col("dev_ref"), "dev_body": col("dev_body"), "s_actual": col("s_body"),
        "s_plan": ([min(max(speed * (float(r["s"]) - departure(entry)), 0.0),
                        float(entry["length"])) for r in rows] if robot.a_max is None else
                   [float(profile.arc_at(float(r["s"]) - departure(entry))) for r in rows]),
        "v_now": [speed] * len(rows), "parked": [bool(r.get("parked")) for r in rows],
        "saturated": [False] * len(rows), "plan_time": col("s"),
        "held": [False] * len(rows), "progress": col("progress"),
        "radii": robot.radius, "planned_time": departure(entry) + float(entry["travel_time"]),
        "tube_radius": r_control(options.k_f, options.disturbance, speed) + (
            0.0 if robot.a_max is None
            else ramp_allowance(options.disturbance, speed, robot.a_max)),
        "saturated_fraction": 0.0,
    }
    if options.time_scale > 0:
        record["wall"] = [float(r.get("w", r["t"])) for r in rows]
    return record
