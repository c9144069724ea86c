"""`simulate`: several trackers stepped in lockstep on the grid k * dt, with an optional clock."""
from __future__ import annotations

import math
from typing import Callable, Sequence

import numpy as np

from common.tracking.defaults import DEFAULT_DT
from common.tracking.execution import Execution, ExecutionStop
from common.tracking.tracker import Observation, PathTracker


def simulate(trackers: Sequence[PathTracker], dt: float = DEFAULT_DT,
             t_max: float | None = None,
             on_step: Callable[[int, float, np.ndarray], None] | None = None,
             clock: "Callable[[int, float, list], tuple[float, list[float]]] | None" = None
             ) -> Execution:
    """Run all trackers in lockstep from t = 0 to ``t_max`` (default: the longest planned time
    plus 5 s) with step ``dt``, recording every instant ``k dt``.

    ``clock(k, t, trackers) -> (s, progress)`` gives the plan time of step ``k`` and every
    robot's progress (common.tracking.clock); a robot moves in that step only if its progress is
    below s.
    It may raise :class:`ExecutionStop`: every robot then holds, the instant is recorded and
    the execution ends there with ``fault`` set.  Without a clock s = t and nobody is held.

    ``on_step(k, t, poses)`` runs after every recorded instant (poses (N, 3)): a tracker process
    paces real time and streams poses there."""
    if dt <= 0:
        raise ValueError("dt must be positive")
    trackers = list(trackers)
    if t_max is None:
        # a diff-drive robot's last motion may be a goal turn after its arrival
        t_max = max((getattr(tr, "finish_time_planned", tr.planned_time) for tr in trackers),
                    default=0.0) + 5.0
    K = int(math.ceil(t_max / dt - 1e-9))
    rec = _Record(len(trackers), K)
    fault = None
    last = K
    s_last = 0.0
    for k in range(K + 1):
        t = k * dt
        s = t if clock is None else s_last
        progress = None
        stop = k == K
        if clock is not None:
            try:
                s, progress = clock(k, t, trackers)
                s_last = s
            except ExecutionStop as exc:
                fault = dict(exc.fault, t=t)
                stop = True
        for i, tr in enumerate(trackers):
            if not stop:
                tr.step(t, dt, plan_time=s, hold=clock is not None and not progress[i] < s)
                o = tr.last
            else:
                o = tr.observe(t, plan_time=s)
                if k and not all(math.isfinite(c) for c in o.pose):
                    o = rec.last_seen(i, k, t, o)
            rec.write(i, k, o, s, None if progress is None else progress[i],
                      stopped=fault is not None, halted=stop and fault is not None)
        if on_step is not None:
            on_step(k, t, rec.poses[:, k])
        if stop:
            last = k
            break
    return rec.execution(trackers, np.round(np.arange(K + 1) * dt, 12), slice(0, last + 1),
                         fault)


class _Record:
    """The arrays a simulation fills, one row per robot, one column per instant."""

    def __init__(self, n: int, K: int):
        self.poses = np.zeros((n, K + 1, 3))
        self.refs = np.zeros((n, K + 1, 2))
        # dev_ref, dev_body, s_body, s_plan, v_now, plan time, progress
        self.rec = np.zeros((n, K + 1, 7))
        self.rec[:, :, 6] = np.nan
        self.parked = np.zeros((n, K + 1), dtype=bool)
        self.saturated = np.zeros((n, K + 1), dtype=bool)
        self.held = np.zeros((n, K + 1), dtype=bool)

    def last_seen(self, i: int, k: int, t: float, o: Observation) -> Observation:
        """A robot whose pose went bad stands where it was last seen."""
        return Observation(t, tuple(self.poses[i, k - 1]), tuple(self.refs[i, k - 1]),
                           *self.rec[i, k - 1, :4], o.parked, 0.0, False, True)

    def write(self, i: int, k: int, o: Observation, s: float, progress: float | None, *,
              stopped: bool, halted: bool) -> None:
        self.poses[i, k] = o.pose
        self.refs[i, k] = o.reference
        self.rec[i, k, :6] = (o.dev_ref, o.dev_body, o.s_body, o.s_plan,
                              0.0 if stopped else o.v_now, s)
        if progress is not None:
            self.rec[i, k, 6] = progress
        self.parked[i, k] = o.parked
        self.saturated[i, k] = o.saturated
        self.held[i, k] = o.held or halted

    def execution(self, trackers, times: np.ndarray, keep: slice, fault) -> Execution:
        """The Execution of the instants `keep`."""
        rec = self.rec
        names = [tr.name if tr.name is not None else str(i) for i, tr in enumerate(trackers)]
        return Execution(
            names=names, times=times[keep], poses=self.poses[:, keep],
            references=self.refs[:, keep], dev_ref=rec[:, keep, 0], dev_body=rec[:, keep, 1],
            s_actual=rec[:, keep, 2], s_plan=rec[:, keep, 3], v_now=rec[:, keep, 4],
            parked=self.parked[:, keep], saturated=self.saturated[:, keep],
            radii=np.array([tr.radius for tr in trackers]),
            planned_time=np.array([tr.planned_time for tr in trackers]),
            tube_radius=np.array([tr.tube_radius for tr in trackers]),
            saturated_fraction=np.array([tr.saturated_steps / max(tr.steps, 1)
                                         for tr in trackers]),
            plan_time=rec[:, keep, 5], held=self.held[:, keep], progress=rec[:, keep, 6],
            fault=fault, finish_time=_finish_times(trackers))


def _finish_times(trackers) -> np.ndarray | None:
    """When each robot's last motion ended (common.tracking.motions; nan: not ended, or a robot
    without motions), None if no robot has motions: the arrival is then the end."""
    if not any(hasattr(tr, "finished_at") for tr in trackers):
        return None
    out = []
    for tr in trackers:
        at = getattr(tr, "finished_at", None)
        out.append(np.nan if at is None else float(at))
    return np.array(out)
