"""A plan that follows the solvability certificate's witness: the planner's last resort when
the co-evolution ends without a feasible plan (planner setting `fallback`).

The witness (common.planner.fallback.certificate) moves one robot at a time: each robot's turning disk
(radius D = R + rho + margin about the centre of a circle of radius R it can drive at v_min)
slides through free space to a circle through its goal pose, or to a parking circle where it
circles until its way is clear. This module turns that proof into a plan of the mapp-plan/1
model, every robot at v_min:

* each slide becomes a path for the disk's centre: the shortest chain of grid cells the
  certificate found free, shortened where a straight segment is free too (checked exactly);
* the robot drives circles of radius R about the chain's corners, joined by their common
  tangents (the outer one keeps the rotation, the inner one, possible between centres at least
  2R apart, reverses it), the rotations chosen for the shortest path. Every point of such a
  path is within R of the centres' chain, so the body keeps rho from walls, obstacles and the
  other robots' disks;
* a robot waits at its start (its departure) until the robots before it have finished their
  moves, and at a parking circle by driving it round (whole turns) until its next move;
* the path is written exactly, as a rational quadratic NURBS (arcs and segments), so its
  curvature is 1/R everywhere it turns.

The result is slow (the robots move one at a time) but feasible by construction; it is still
judged by the dense check like any plan, and used only if that check passes.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from common.world.model import Scenario
from common.plans.ramp import SpeedProfile

from .arc_path import nurbs, robot_pieces, rotations
from .certificate import SLACK, Certificate, Step, _Witness, certify

MOVE_GAP = 0.2      # s between one robot's move ending and the next one's beginning


@dataclass
class SequentialPlan:
    """The plan's robot entries (mapp-plan/1), one robot at a time, and how it was made."""
    scenario: Scenario
    robots: list[dict]
    moves: int
    parked: int
    fixed: set[int]             # robots whose times stay: those that park

    @property
    def cost(self) -> float:
        return plan_cost(self.scenario, self.robots)

    def compacted(self) -> list[dict]:
        """The same paths with earlier departures where they stay clear
        (common.planner.fallback.departure_compaction); robots that park keep their times."""
        from .departure_compaction import compact_departures
        return compact_departures(self.scenario, self.robots, self.fixed)


def plan_cost(scenario: Scenario, entries: list[dict]) -> float:
    """alpha1 x the arrivals + alpha2 x (v - v_pref)^2, summed over the robots."""
    a1, a2 = scenario.planner.alpha1, scenario.planner.alpha2
    return float(sum(a1 * (e.get("departure", 0.0) + e["travel_time"])
                     + a2 * (e["speed"] - r.v_pref) ** 2
                     for e, r in zip(entries, scenario.robots)))


class _Mover:
    """Centre paths of one robot's slide, the others standing as the witness had them (its
    step's margin grid and free parts, as the certificate found them)."""

    def __init__(self, w: _Witness, step: Step):
        self.w, self.j = w, step.robot
        self.others = list(step.others.values())
        self.margin, self.free = step.grid

    def segment_free(self, a: np.ndarray, b: np.ndarray) -> bool:
        """Whether the disk's centre can move straight from a to b (1-Lipschitz margin,
        sampled finely enough to certify the stretches between samples)."""
        step = 0.25 * self.w.space.step
        n = max(2, int(math.ceil(np.hypot(*(b - a)) / step)) + 1)
        pts = a + np.linspace(0.0, 1.0, n)[:, None] * (b - a)
        gap = np.hypot(*(b - a)) / (n - 1)
        return bool(np.all(self.w.margins(self.j, pts, self.others) >= 0.5 * gap + SLACK))

    def _attached(self, point: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self.w.attached_cells(point, self.margin, self.free)

    def centre_path(self, a: np.ndarray, b: np.ndarray) -> list[np.ndarray] | None:
        """A chain of centres from a to b through free cells, shortened; None if none."""
        sp = self.w.space
        src, src_d = self._attached(a)
        dst, dst_d = self._attached(b)
        if not (src.size and dst.size):
            return None
        nx, ny = self.free.shape
        ncell = nx * ny
        free = (self.free > 0).ravel()
        ii, jj = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
        rows, cols, lens = [], [], []
        cells = sp.cells.reshape(-1, 2)
        for di, dj in ((1, 0), (0, 1), (1, 1), (1, -1)):
            i2, j2 = ii + di, jj + dj
            ok = (i2 < nx) & (j2 >= 0) & (j2 < ny)
            p = (ii * ny + jj)[ok]
            q = (i2 * ny + j2)[ok]
            keep = free[p] & free[q]
            p, q = p[keep], q[keep]
            rows.append(p)
            cols.append(q)
            lens.append(np.hypot(*(cells[p] - cells[q]).T))
        s, t = ncell, ncell + 1
        rows += [np.full(src.size, s), dst]
        cols += [src, np.full(dst.size, t)]
        lens += [src_d + 1e-9, dst_d + 1e-9]
        graph = coo_matrix((np.concatenate(lens), (np.concatenate(rows), np.concatenate(cols))),
                           shape=(ncell + 2, ncell + 2)).tocsr()
        dist, pred = dijkstra(graph, directed=False, indices=s, return_predecessors=True)
        if not np.isfinite(dist[t]):
            return None
        chain, k = [], pred[t]
        while k != s:
            chain.append(cells[k])
            k = pred[k]
        points = [np.asarray(a, float)] + chain[::-1] + [np.asarray(b, float)]
        return self._shorten(points)

    def switch_path(self, a: np.ndarray, b: np.ndarray, radius: float
                    ) -> list[np.ndarray] | None:
        """A chain from a to b through the reachable cell x with the most margin, where the
        rotation can reverse: centres x -/+ (R + e) u about it (its margin >= R + e keeps both
        disks free), joined by an inner tangent; None without such a cell."""
        src, _ = self._attached(a)
        if not src.size:
            return None
        reach = np.isin(self.free, np.unique(self.free.ravel()[src]))
        need = radius * (1.0 + 1e-3)
        roomy = np.flatnonzero((reach & (self.margin >= need + SLACK)).ravel())
        if not roomy.size:
            return None
        x = self.w.space.cells.reshape(-1, 2)[roomy[np.argmax(self.margin.ravel()[roomy])]]
        there, back = self.centre_path(a, x), self.centre_path(x, b)
        if there is None or back is None:
            return None
        come = x - there[-2] if len(there) > 1 else np.array([1.0, 0.0])
        u = np.array([-come[1], come[0]]) / max(float(np.hypot(*come)), 1e-12)
        return there + [x - need * u, x + need * u] + back

    def _shorten(self, points: list[np.ndarray]) -> list[np.ndarray]:
        """Skip corners while the straight segment past them is free (greedy, forward)."""
        out, i = [points[0]], 0
        while i < len(points) - 1:
            k = i + 1
            while k + 1 < len(points) and self.segment_free(points[i], points[k + 1]):
                k += 1
            out.append(points[k])
            i = k
        return out


def plan_sequentially(scenario: Scenario, certificate: Certificate | None = None,
                      keep: dict[int, dict] | None = None, keep_first: bool = True
                      ) -> SequentialPlan | None:
    """The witness's plan (module docstring), or None when the certificate refuses the
    scenario or a slide finds no path the robot can drive. `keep`: plan entries (robot index
    -> mapp-plan/1 entry) of robots whose paths stay as they are; the witness moves the others
    after the kept robots have all arrived (`keep_first`; certified with them finished), or
    before the kept robots leave, their departures put back by as long (certified with them
    waiting). A given `certificate` must be of that kind."""
    keep = keep or {}
    held = frozenset(keep)
    cert = certificate or (certify(scenario, finished=held) if keep_first
                           else certify(scenario, waiting=held))
    if not cert.ok or any(step.robot in keep for step in cert.steps):
        return None
    w = cert.witness
    robots = scenario.robots
    moving = [i for i in range(len(robots)) if i not in keep]
    start = {i: np.asarray(_start_centre(w, i, cert.start_rotations[i]), float) for i in moving}
    slides = _slides(w, cert.steps, start)
    if slides is None:
        return None
    goal_side = {s.robot: s.side for s in cert.steps if s.side is not None}
    pieces, step_ends = {}, [0] * len(cert.steps)
    for i in moving:
        r = robots[i]
        mine = [k for k, step in enumerate(cert.steps) if step.robot == i]
        chain, ends = _chain(start[i], [slides[k][1] for k in mine])
        rot = rotations(chain, w.R[i], cert.start_rotations[i], goal_side[i], r.start[2],
                         r.goal[2])
        for k in reversed(mine):            # no rotation fits: reverse it on one slide
            if rot is not None:
                break
            mover, path = slides[k]
            detour = mover.switch_path(path[0], path[-1], w.R[i])
            if detour is None:
                continue
            chain, ends = _chain(start[i], [detour if kk == k else slides[kk][1] for kk in mine])
            rot = rotations(chain, w.R[i], cert.start_rotations[i], goal_side[i], r.start[2],
                             r.goal[2])
        if rot is None or any(b <= a for a, b in zip(ends, ends[1:])):
            return None     # (a slide that ends where it began: the schedule cannot time it)
        pieces[i] = robot_pieces(chain, rot, w.R[i], r.start[2], r.goal[2])
        for k, end in zip(mine, ends):
            step_ends[k] = end
    begin = 0.0
    if keep_first:
        begin = max((_arrival(robots[i], e) + MOVE_GAP for i, e in keep.items()), default=0.0)
    entries = _schedule(scenario, w, cert.steps, step_ends, pieces, begin)
    if not keep_first and entries:
        later = max(_arrival(robots[i], e) for i, e in entries.items())
        keep = {i: dict(e, departure=e.get("departure", 0.0) + later + MOVE_GAP)
                for i, e in keep.items()}
    entries = [keep[i] if i in keep else entries[i] for i in range(len(robots))]
    parking = {s.robot for s in cert.steps if s.side is None}
    return SequentialPlan(scenario, entries, len(cert.steps), cert.parked, parking)


def _slides(w: _Witness, steps: list[Step], start: dict) -> list | None:
    """Per step of the witness: its _Mover and the chain of centres its robot slides along
    (None where one finds no path)."""
    where = dict(start)
    slides = []
    for step in steps:
        mover = _Mover(w, step)
        path = mover.centre_path(where[step.robot], np.asarray(step.target, float))
        if path is None:
            return None
        slides.append((mover, path))
        where[step.robot] = np.asarray(step.target, float)
    return slides


def _chain(start: np.ndarray, paths: list[list[np.ndarray]]) -> tuple[list, list[int]]:
    """One robot's slides joined into one chain of centres (repeats dropped), and the chain
    vertex each slide ends at."""
    chain, ends = [start], []
    for path in paths:
        chain.extend(c for c in path[1:] if np.hypot(*(c - chain[-1])) > 1e-9)
        ends.append(len(chain) - 1)
    return chain, ends


def _arrival(robot, entry: dict) -> float:
    """When a plan entry's robot arrives, by the dense check's own arc length."""
    from common.plans.validate import dense_curve
    return dense_curve(robot, entry).arrival


def _start_centre(w: _Witness, i: int, side: int) -> np.ndarray:
    return w.free_circles(i, w.sc.robots[i].start)[side]


def _schedule(scenario, w, steps: list[Step], step_ends: list[int], pieces: dict,
              clock: float) -> dict[int, dict]:
    """Departures and the turns at parking circles, one move after the other from `clock`
    on; the entries of the robots in `pieces`."""
    robots = scenario.robots
    speed = [r.v_min for r in robots]
    departure = [0.0] * len(robots)
    turns: list[dict[int, int]] = [{} for _ in robots]   # parking vertex -> whole extra turns
    arrived_at: list[float | None] = [None] * len(robots)
    at_vertex = [0] * len(robots)
    for step, b in zip(steps, step_ends):
        j = step.robot
        R, v, segs, a = w.R[j], speed[j], pieces[j], at_vertex[j]
        if arrived_at[j] is None:           # first move: leave the start now
            # (a robot that turns on the spot first stands for its turn)
            departure[j] = begin = max(clock, scenario.planner.hold_for(robots[j].id))
            length = R * segs[a][1].sweep
        else:                               # leave the parking circle at the next chance
            earliest = arrived_at[j] + R * segs[a][1].sweep / v
            period = 2 * math.pi * R / v
            turns[j][a] = max(0, math.ceil((clock - earliest) / period - 1e-12))
            begin = earliest + turns[j][a] * period
            length = 0.0
        length += sum(float(np.hypot(*(line.b - line.a))) for _, _, line in segs[a:b])
        length += sum(R * arc.sweep for _, arc, _ in segs[a + 1:b])
        if step.side is not None and b != a:   # to the goal: round its circle to the pose
            length += R * segs[b][1].sweep
        arrived_at[j] = begin + length / v
        clock = arrived_at[j] + MOVE_GAP
        at_vertex[j] = b
    entries = {}
    for i in pieces:
        r = robots[i]
        ctrl, wts, knots, length = nurbs(pieces[i], w.R[i], turns[i])
        entry = {"id": r.id, "degree": 2, "knots": knots, "control_points": ctrl,
                 "weights": wts, "speed": speed[i], "length": length,
                 "travel_time": SpeedProfile(length, speed[i], r.a_max).travel_time}
        if r.a_max is not None:   # the ramps its timing assumes (docs/formats.md)
            entry["a_max"] = r.a_max
        if departure[i] > 0.0:
            entry["departure"] = departure[i]
        entries[i] = entry
    return entries


