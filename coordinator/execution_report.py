"""The report's `execution` block of a tracked run, whether it succeeded, and its summary line."""
from __future__ import annotations

import numpy as np

from common.tracking.clock import LEAD_S, lag_bound, stop_bound_s
from common.tracking.defaults import DEFAULT_LOOKAHEAD
from common.tracking.execution import Execution
from common.tracking.from_plan import TrackOptions

# Tolerance on "within the tube": the tube bound is asymptotic and the simulation discrete.
TUBE_TOL = 1e-3

def execution_summary(execution: Execution, options: TrackOptions, *, trackers: list,
                      poses: int, lost: list[str] | None = None,
                      bounds: tuple[float, float] | None = None) -> dict:
    """The report's `execution` block (docs/formats.md): the execution's metrics, the options
    it ran with, the clock, a fault and whether it succeeded. `bounds`: the largest lag bound
    and braking time of robots with acceleration limits (from_plan.clock_bounds)."""
    lag, brake = bounds if bounds is not None else (lag_bound(options.dt), 0.0)
    summary = execution.summary()
    summary.update({
        "disturbance_m_s": options.disturbance, "disturbance_mode": options.mode,
        "schedule_keeping": options.schedule_keeping, "time_scale": options.time_scale,
        "k_f": options.k_f, "poses_streamed": poses, "trackers": trackers,
    })
    for robot in summary["robots"]:
        robot["within_tube"] = robot["max_tube_deviation_m"] <= robot["tube_radius_m"] + TUBE_TOL
        # the body centre is within look-ahead + r_control of its path: the premise of the
        # separation guarantee (docs/tracking.md)
        robot["body_within_bound"] = (robot["max_body_deviation_m"]
                                      <= robot["tube_radius_m"] + DEFAULT_LOOKAHEAD + TUBE_TOL)
    arrivals = [r["arrival_time_s"] for r in summary["robots"]]
    planned_end = max(r["planned_time_s"] for r in summary["robots"])
    summary["time_cost_s"] = (max(arrivals) - planned_end if None not in arrivals else None)
    final_s = execution.plan_time[:, -1]
    summary["clock"] = {
        "shared": options.shared_clock, "lead_s": LEAD_S, "lag_bound_s": lag,
        "final_plan_time_s": float(final_s.min()), "final_time_s": float(execution.times[-1]),
        "held_fraction": [held_share(execution, i) for i in range(execution.n)],
        # the largest gap between two robots' progress the clock allowed (plan seconds)
        "max_progress_spread_s": execution.progress_spread(),
    }
    summary["fault"] = None
    if execution.fault is not None:
        k = int(np.searchsorted(execution.times, execution.fault["t"] - 1e-9))
        k = min(k, len(execution.times) - 1)
        summary["fault"] = {"last_progress_t": execution.fault["t"], **execution.fault,
                            "positions": [
            {"id": name, "x": float(execution.poses[i, k, 0]), "y": float(execution.poses[i, k, 1]),
             "psi": float(execution.poses[i, k, 2])} for i, name in enumerate(execution.names)]}
        summary["fault"]["lost"] = list(lost or [])
        # the last instant from which any robot still had a non-zero command: after it every
        # robot stood still
        moving = np.flatnonzero((~execution.held & ~execution.parked
                                 & (np.abs(execution.v_now) > 0)).any(axis=0))
        summary["fault"]["last_motion_t"] = (float(execution.times[moving[-1]] + options.dt)
                                             if len(moving) else 0.0)
        summary["fault"]["stop_bound_s"] = stop_bound_s(options.dt, ramp_s=brake)
    for robot in summary["robots"]:
        robot["record_from"] = "progress stream" if robot["id"] in (lost or []) else "tracker"
    summary["success"] = execution_failure(summary) is None
    return summary


def held_share(execution, robot: int | None = None) -> float:
    """Share of the steps a robot spent held by the clock while it had not yet parked."""
    rows = slice(None) if robot is None else slice(robot, robot + 1)
    active = ~execution.parked[rows]
    return float(execution.held[rows][active].mean()) if active.any() else 0.0


def execution_failure(summary: dict) -> str | None:
    """Why a tracked execution is not a success (None if it is): a body overlap, a robot
    outside its tube, or a fault stop."""
    if summary.get("collisions"):
        e = summary["collision_events"][0]
        return (f"bodies overlapped: {e['robots'][0]} and {e['robots'][1]} at "
                f"t = {e['t_start']:.2f} s (min distance {e['min_distance_m']:.3f} m)")
    fault = summary.get("fault")
    if fault:
        return (f"every robot stopped at t = {fault['t']:.2f} s on a fault of robot "
                f"{fault['robot']}: {fault['reason']}")
    outside = [r["id"] for r in summary["robots"] if not r["within_tube"]]
    if outside:
        return f"robot {outside[0]} left its tube"
    return None


def tracking_line(execution: dict) -> str:
    worst = max(r["max_tube_deviation_m"] - r["tube_radius_m"] for r in execution["robots"])
    late = max(abs((r["arrival_time_s"] or float("inf")) - r["planned_time_s"])
               for r in execution["robots"])
    separation = execution["min_separation_m"]   # None with a single robot
    separation = "n/a" if separation is None else f"{separation:.3f} m"
    cost = execution.get("time_cost_s")
    fault = execution.get("fault")
    return (f"tracked with Du = {execution['disturbance_m_s']:.4f} m/s "
            f"({execution['disturbance_mode']}): min separation "
            f"{separation}, collisions {execution['collisions']}, "
            f"worst tube excess {1000 * worst:+.1f} mm, worst arrival error {late:.2f} s"
            + (f", last arrival {cost:+.2f} s against the plan" if cost is not None else "")
            + (f"; STOPPED at t = {fault['t']:.2f} s: {fault['reason']}" if fault else ""))
