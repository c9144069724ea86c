"""`Execution`: the recorded lockstep execution of several trackers and its metrics
(deviations, arrivals, separations, collisions), and `ExecutionStop`, the stop of all robots."""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


class ExecutionStop(RuntimeError):
    """Every robot must stop now: ``fault`` says which robot caused it and why."""

    def __init__(self, robot: str | None, reason: str):
        super().__init__(reason)
        self.fault = {"robot": robot, "reason": reason}


@dataclass
class Execution:
    """Recorded lockstep execution of several trackers.

    Arrays are indexed ``[robot, time]``.  ``dev_ref``: reference point to the reference path
    (what the tube bound ``r_control`` applies to); ``dev_body``: body centre to the planned path.
    """
    names: list[str]
    times: np.ndarray          # (T,)
    poses: np.ndarray          # (N, T, 3) body centre x, y, heading
    references: np.ndarray     # (N, T, 2) reference points
    dev_ref: np.ndarray        # (N, T)
    dev_body: np.ndarray       # (N, T)
    s_actual: np.ndarray       # (N, T) arc length of the body centre's nearest path point
    s_plan: np.ndarray         # (N, T)
    v_now: np.ndarray          # (N, T)
    parked: np.ndarray         # (N, T) bool
    saturated: np.ndarray      # (N, T) bool: turn rate clipped for the step from that instant
    radii: np.ndarray          # (N,)
    planned_time: np.ndarray   # (N,)
    tube_radius: np.ndarray    # (N,) r_control of each tracker
    saturated_fraction: np.ndarray  # (N,) share of steps with |w_cmd| > omega_max
    plan_time: np.ndarray | None = None   # (N, T) the clock s each tracker followed (None: s = t)
    held: np.ndarray | None = None        # (N, T) bool: zero command for the step from that instant
    progress: np.ndarray | None = None    # (N, T) plan time of each position (inf parked; nan: no clock)
    fault: dict | None = None             # why the execution stopped early (None: it did not)
    # (N,) when each robot's last motion ended (a diff-drive robot's goal turn after it parked;
    # nan: not yet); None when no robot has motions after parking (the report as before)
    finish_time: np.ndarray | None = None
    _sep: tuple | None = field(default=None, repr=False)

    def __post_init__(self):
        if self.plan_time is None:
            self.plan_time = np.tile(self.times, (self.n, 1))
        if self.held is None:
            self.held = np.zeros(self.poses.shape[:2], dtype=bool)
        if self.progress is None:
            self.progress = np.full(self.poses.shape[:2], np.nan)

    def progress_spread(self) -> float:
        """Largest plan-time gap between two robots' positions over the run (nan without a
        clock). A robot at its start is where the plan has it for any plan time up to its
        progress, a parked one for any after its planned arrival: the gap is taken between those
        intervals."""
        if self.n < 2 or np.isnan(self.progress).all():
            return 0.0 if self.n < 2 else float("nan")
        p = self.progress
        at_start = self.s_actual <= 1e-9
        # a parked robot stands where the plan has it from the progress it parked at
        last_finite = np.where(np.isfinite(p), p, -np.inf)
        np.maximum.accumulate(last_finite, axis=1, out=last_finite)
        lo = np.where(at_start, 0.0, np.where(np.isinf(p), last_finite, p))
        hi = np.where(np.isinf(p), np.inf, p)
        gap = 0.0
        for i in range(self.n):
            for j in range(i + 1, self.n):
                g = np.maximum(np.maximum(lo[j] - hi[i], lo[i] - hi[j]), 0.0)
                gap = max(gap, float(np.nanmax(g)))
        return gap

    @property
    def n(self) -> int:
        return len(self.names)

    def max_deviation_ref(self, t_from: float = 0.0) -> np.ndarray:
        m = self.times >= t_from
        return self.dev_ref[:, m].max(axis=1) if m.any() else np.zeros(self.n)

    def max_deviation_body(self, t_from: float = 0.0) -> np.ndarray:
        m = self.times >= t_from
        return self.dev_body[:, m].max(axis=1) if m.any() else np.zeros(self.n)

    @property
    def arrival_time(self) -> np.ndarray:
        """First time each robot was parked at its goal (within goal_tol, stopped); nan if never."""
        out = np.full(self.n, np.nan)
        for i in range(self.n):
            k = np.flatnonzero(self.parked[i])
            if len(k):
                out[i] = self.times[k[0]]
        return out

    @property
    def arrival_error(self) -> np.ndarray:
        return self.arrival_time - self.planned_time

    @property
    def timing_drift(self) -> np.ndarray:
        """Per robot max |s_actual - s_plan| (metres of along-track error)."""
        return np.abs(self.s_actual - self.s_plan).max(axis=1)

    def _separations(self):
        if self._sep is None:
            n = self.n
            xy = self.poses[:, :, :2]
            best = (math.inf, None, None)
            events = []
            instants = 0
            per_t = np.full(len(self.times), np.inf)
            for i in range(n):
                for j in range(i + 1, n):
                    dist = np.hypot(*(xy[i] - xy[j]).T)
                    np.minimum(per_t, dist, out=per_t)
                    k = int(np.argmin(dist))
                    if dist[k] < best[0]:
                        best = (float(dist[k]), (i, j), float(self.times[k]))
                    hit = dist < self.radii[i] + self.radii[j]
                    if hit.any():
                        instants += int(hit.sum())
                        edges = np.flatnonzero(np.diff(np.concatenate([[0], hit.astype(int),
                                                                       [0]])))
                        for a, b in zip(edges[::2], edges[1::2]):
                            events.append({
                                "robots": (self.names[i], self.names[j]), "pair": (i, j),
                                "t_start": float(self.times[a]), "t_end": float(self.times[b - 1]),
                                "instants": int(b - a),
                                "min_distance_m": float(dist[a:b].min()),
                            })
            self._sep = (best, events, instants, per_t)
        return self._sep

    @property
    def min_separation(self) -> float:
        """Smallest body-centre distance between any two robots over the run (inf if N < 2)."""
        return self._separations()[0][0]

    @property
    def min_separation_pair(self) -> tuple[int, int] | None:
        return self._separations()[0][1]

    @property
    def min_separation_time(self) -> float | None:
        return self._separations()[0][2]

    @property
    def separation(self) -> np.ndarray:
        """(T,) smallest pairwise body-centre distance at each instant."""
        return self._separations()[3]

    @property
    def collisions(self) -> list[dict]:
        """Contiguous intervals where two centres were closer than r_i + r_j."""
        return self._separations()[1]

    @property
    def collision_instants(self) -> int:
        """Number of (pair, instant) samples in collision."""
        return self._separations()[2]

    def summary(self) -> dict:
        """JSON-friendly metrics (the report's ``execution`` block)."""
        at = self.arrival_time
        dr, db, drift = self.max_deviation_ref(), self.max_deviation_body(), self.timing_drift
        ms = self.min_separation
        return {
            "min_separation_m": None if math.isinf(ms) else ms,
            "collisions": len(self.collisions),
            "collision_instants": self.collision_instants,
            "collision_events": [{k: (list(v) if isinstance(v, tuple) else v)
                                  for k, v in e.items()} for e in self.collisions],
            "dt_s": float(self.times[1] - self.times[0]) if len(self.times) > 1 else None,
            "robots": [{
                "id": self.names[i],
                "max_tube_deviation_m": float(dr[i]),
                "max_body_deviation_m": float(db[i]),
                "tube_radius_m": float(self.tube_radius[i]),
                "arrival_time_s": None if np.isnan(at[i]) else float(at[i]),
                "planned_time_s": float(self.planned_time[i]),
                "timing_drift_m": float(drift[i]),
                "saturated_fraction": float(self.saturated_fraction[i]),
                **({} if self.finish_time is None else {
                    "finish_time_s": (None if np.isnan(self.finish_time[i])
                                      else float(self.finish_time[i]))}),
            } for i in range(self.n)],
        }
