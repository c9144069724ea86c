"""A constructive certificate that a scenario can be solved under the planner's model.

The model: every robot drives forward along one path at one constant speed v in
[v_min, v_max], with curvature at most omega_max / v, never closer than its safety radius rho to
a wall or obstacle, and, at every instant, never closer than rho_i + rho_j to another robot; a
robot that has arrived stays at its goal. No waiting, no departure times.

The certificate builds (on paper) a plan of that kind from turning circles. At v_min a robot can
drive a circle of radius R = v_min / omega_max forever: its body then stays inside the disk of
radius D = R + rho about the circle's centre (its *turning disk*). A robot can also move that
disk: drive straight, tangent to the circle, and circle around any point where the direction has
to change, which keeps the body inside the disks swept along the centre's path. So a robot whose
turning disk can slide from a circle through its start pose to a circle through its goal pose,
the rest of the world standing still, can get there; circling in place is how it waits (any
number of turns, any delay, speed still constant). The witness moves the robots one at a time:

* every robot starts circling on a free circle tangent to its start heading (left or right);
* in turn, one robot slides its disk to a circle tangent to its goal heading and stops at the
  goal, or, if its goal is not free yet, to a parking circle out of the way; meanwhile the
  robots that have not moved circle at their starts or parking places, and the finished ones
  stand at their goals;
* a circle is driven one way round (counter-clockwise on a left circle): arriving on a goal
  circle of the other rotation needs a place where the robot has room for both circles at once
  (a point with margin >= R), seen on one of its moves.

A slide is checked on a grid: the margin m(x) = min(clearance(x) - D_j, |x - o_k| - D_j - r_k
over the occupied disks (centre o_k, radius r_k) of the others) is 1-Lipschitz, so cells of
spacing h with m >= h/sqrt(2), connected 8-wise, join their centres by segments on which m >= 0;
the two end circles (exact clearance) are joined to a cell c when m(c) >= their distance to it.
The order is found greedily (goals first, parking when nothing can move). The witness turns on
circles TURN_FACTOR wider than the tightest and keeps CLEARANCE_MARGIN beyond every rho, so a
NURBS close to its arcs and segments, with the planner's margins, is feasible too. A scenario
the certificate accepts is solvable; one it rejects may still be (it is conservative: the
turning disk is wider than the body, one robot moves at a time).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage

from common.world.obstacle_field import ObstacleField
from common.world.model import Robot, Scenario

SLACK = 1e-6          # m, kept beyond every clearance the certificate relies on
POSE_MARGIN = 0.05    # m: starts (and goals) pairwise at least rho_i + rho_j + this apart
# The witness keeps room for the planner's own margins and for approximating its arcs and
# segments by a NURBS: it turns on circles this much wider than the tightest at v_min (the
# planner keeps 2 % below the curvature bound) and keeps this much beyond every rho.
TURN_FACTOR = 1.05
CLEARANCE_MARGIN = 0.01  # m
MAX_CELLS = 20000     # grid size bound: the step grows with the arena, but no further than
STEP_OF_DISK = 0.5    # this fraction of the smallest turning disk (a door of a map stays
CELLS_LIMIT = 500_000  # open), unless the grid would have more cells than this


@dataclass
class Certificate:
    ok: bool
    reason: str                                   # why not (empty when ok)
    moves: list[str] = field(default_factory=list)  # the witness, in order, for the record
    parked: int = 0                               # how many moves went to a parking circle
    steps: list["Step"] = field(default_factory=list)  # the same moves, for a plan to follow
    start_rotations: list[int] = field(default_factory=list)  # each robot's first circle: +1 left
    witness: "_Witness | None" = field(default=None, repr=False, compare=False)  # its grids

    def summary(self) -> str:
        if not self.ok:
            return f"not certified: {self.reason}"
        return (f"certified: one robot at a time, {len(self.moves)} moves, "
                f"{self.parked} to parking circles")


def turning_radius(robot: Robot) -> float:
    return robot.v_min / robot.omega_max


def circle_centres(pose, radius: float) -> dict[int, np.ndarray]:
    """The centres of the left (+1) and right (-1) circles of `radius` tangent to the pose."""
    x, y, h = pose
    left = np.array([-math.sin(h), math.cos(h)])
    return {side: np.array([x, y]) + side * radius * left for side in (1, -1)}


class _Space:
    def __init__(self, scenario: Scenario, disk: float):
        ws = scenario.workspace
        self.field = ObstacleField.of(scenario)
        area = ws.width * ws.height
        step = max(0.02, min(math.sqrt(area / MAX_CELLS), STEP_OF_DISK * disk),
                   math.sqrt(area / CELLS_LIMIT))
        self.step = step
        nx, ny = max(2, int(ws.width / step)), max(2, int(ws.height / step))
        xs = ws.xmin + (np.arange(nx) + 0.5) * ws.width / nx
        ys = ws.ymin + (np.arange(ny) + 0.5) * ws.height / ny
        self.gx, self.gy = np.meshgrid(xs, ys, indexing="ij")
        self.cells = np.stack([self.gx, self.gy], axis=-1)
        self.static = self.field.clearance(self.cells)
        # the grid is not square when the arena's sides are not multiples of the step
        self.lipschitz_slack = 0.5 * math.hypot(ws.width / nx, ws.height / ny)

    def clearance(self, point) -> float:
        return float(self.field.clearance(np.asarray(point, float)[None])[0])


@dataclass
class _Disk:
    centre: np.ndarray
    radius: float


@dataclass
class Step:
    """One move of the witness: robot `robot` slides its turning disk to `target` (a goal
    circle's centre, `side` +1 left / -1 right, or a parking circle's, side None) while the
    other robots' disks are `others` (robot index -> disk)."""
    robot: int
    target: np.ndarray
    side: int | None
    others: dict[int, _Disk]
    grid: tuple[np.ndarray, np.ndarray]   # the robot's margin grid then, and its free parts


class _Witness:
    def __init__(self, scenario: Scenario):
        self.sc = scenario
        self.R = [TURN_FACTOR * turning_radius(r) for r in scenario.robots]
        self.D = [self.R[i] + r.safety_radius + CLEARANCE_MARGIN
                  for i, r in enumerate(scenario.robots)]
        self.space = _Space(scenario, min(self.D))

    def free_circles(self, i: int, pose) -> dict[int, np.ndarray]:
        return {side: c for side, c in circle_centres(pose, self.R[i]).items()
                if self.space.clearance(c) >= self.D[i] + SLACK}

    def margin_grid(self, i: int, others: list[_Disk]) -> np.ndarray:
        m = self.space.static - self.D[i]
        for d in others:
            dist = np.hypot(self.space.gx - d.centre[0], self.space.gy - d.centre[1])
            np.minimum(m, dist - self.D[i] - d.radius, out=m)
        return m

    def margins(self, i: int, points: np.ndarray, others) -> np.ndarray:
        """Robot i's exact margin m at each of `points` (n, 2), the `others` standing."""
        m = self.space.field.clearance(points) - self.D[i]
        for d in others:
            m = np.minimum(m, np.hypot(*(points - d.centre).T) - self.D[i] - d.radius)
        return m

    def margin_at(self, i: int, point, others: list[_Disk]) -> float:
        return float(self.margins(i, np.asarray(point, float)[None], others)[0])

    def attached_cells(self, point, margin: np.ndarray, labels: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray]:
        """Flat indices of the free cells a circle centre at `point` joins by a segment with
        m >= 0, and the segments' lengths."""
        sp = self.space
        xs, ys = sp.gx[:, 0], sp.gy[0, :]
        reach = 3 * sp.step
        i0, i1 = np.searchsorted(xs, [point[0] - reach, point[0] + reach])
        j0, j1 = np.searchsorted(ys, [point[1] - reach, point[1] + reach])
        window = (slice(i0, i1), slice(j0, j1))
        d = np.hypot(sp.gx[window] - point[0], sp.gy[window] - point[1])
        near = (d <= reach) & (labels[window] > 0) & (margin[window] >= d + SLACK)
        ii, jj = np.nonzero(near)
        return (ii + i0) * labels.shape[1] + (jj + j0), d[ii, jj]

    def attach(self, point, margin: np.ndarray, labels: np.ndarray) -> set[int]:
        """Labels of the cells a circle centre at `point` joins by a segment with m >= 0."""
        cells, _ = self.attached_cells(point, margin, labels)
        return set(np.unique(labels.ravel()[cells]).tolist())


class _Refusal(Exception):
    """Why the certificate is refused before any robot moves (the Certificate's reason)."""


def certify(scenario: Scenario, finished: frozenset[int] = frozenset(),
            waiting: frozenset[int] = frozenset()) -> Certificate:
    """Whether the scenario is solvable by the one-robot-at-a-time witness (module docstring).
    Robots (indices) the witness does not move, for a fallback plan that keeps their
    co-evolved paths: `finished` ones stand at their goals, `waiting` ones at their starts."""
    try:
        _check_pose_spacing(scenario.robots)
        w = _Witness(scenario)
        start_sides, goal_sides = _free_end_circles(w, scenario.robots, finished | waiting)
        order = _GreedyOrder(w, start_sides, goal_sides, finished, waiting)
    except _Refusal as refusal:
        return Certificate(False, str(refusal))
    return order.run()


def _check_pose_spacing(robots) -> None:
    """Starts (and goals) pairwise at least rho_i + rho_j + POSE_MARGIN apart."""
    n = len(robots)
    for pose_name in ("start", "goal"):
        for j in range(n):
            for i in range(j):
                a, b = getattr(robots[i], pose_name), getattr(robots[j], pose_name)
                need = robots[i].safety_radius + robots[j].safety_radius + POSE_MARGIN
                if math.hypot(a[0] - b[0], a[1] - b[1]) < need:
                    raise _Refusal(f"{robots[i].id} and {robots[j].id}: {pose_name}s "
                                   f"closer than rho_i + rho_j + {POSE_MARGIN} m")


def _free_end_circles(w: _Witness, robots, still: frozenset[int] = frozenset()
                      ) -> tuple[list[dict], list[dict]]:
    """Every robot's free turning circles (side -> centre) at its start and at its goal (none
    for the robots in `still`, which the witness does not move)."""
    start_sides, goal_sides = [], []
    for i, r in enumerate(robots):
        if i in still:
            start_sides.append({})
            goal_sides.append({})
            continue
        s, g = w.free_circles(i, r.start), w.free_circles(i, r.goal)
        if not s:
            raise _Refusal(f"{r.id}: no free turning circle at the start")
        if not g:
            raise _Refusal(f"{r.id}: no free turning circle at the goal")
        start_sides.append(s)
        goal_sides.append(g)
    return start_sides, goal_sides


class _GreedyOrder:
    """The witness's moves, found greedily: a robot to its goal whenever one can get there,
    else one to a parking circle (module docstring). State: where every disk is now."""

    def __init__(self, w: _Witness, start_sides: list[dict], goal_sides: list[dict],
                 finished: frozenset[int] = frozenset(), waiting: frozenset[int] = frozenset()):
        self.w, self.robots = w, w.sc.robots
        self.n = n = len(self.robots)
        self.start_sides, self.goal_sides = start_sides, goal_sides
        still = finished | waiting
        # start on the side of a free goal circle when there is a choice: no switch needed then
        self.rotation = [next((side for side in s if side in g), next(iter(s))) if s else 0
                         for s, g in zip(start_sides, goal_sides)]
        # a robot the witness does not move stands at its pose (finished: the goal)
        self.occupied = [
            _Disk(np.array((self.robots[i].goal if i in finished else self.robots[i].start)[:2],
                           float), self.robots[i].safety_radius + CLEARANCE_MARGIN)
            if i in still else _Disk(start_sides[i][self.rotation[i]], w.D[i])
            for i in range(n)]
        for j in range(n):
            for i in range(j):
                if (np.hypot(*(self.occupied[i].centre - self.occupied[j].centre))
                        < self.occupied[i].radius + self.occupied[j].radius + SLACK):
                    raise _Refusal(f"{self.robots[i].id} and {self.robots[j].id}: start turning "
                                   "circles overlap")
        self.done = [i in still for i in range(n)]
        self.parked = [0] * n
        self.can_switch = [False] * n
        self.moves: list[str] = []
        self.steps: list[Step] = []
        self.structure = np.ones((3, 3))
        self.cache: dict = {}

    def run(self) -> Certificate:
        n, done = self.n, self.done
        while not all(done):
            if any(self.to_goal(j) for j in range(n) if not done[j]):
                continue
            # park a robot that has not parked yet, else one again (a bounded number of times)
            if any(self.park(j) for j in range(n) if not done[j] and not self.parked[j]):
                continue
            if len(self.moves) < 4 * n and any(self.park(j) for j in range(n) if not done[j]):
                continue
            stuck = [self.robots[j].id for j in range(n) if not done[j]]
            return Certificate(False, f"no robot of {', '.join(stuck)} can move on", self.moves,
                               sum(self.parked))
        return Certificate(True, "", self.moves, sum(self.parked), self.steps, self.rotation,
                           self.w)

    def _others(self, j: int) -> dict[int, _Disk]:
        return {k: self.occupied[k] for k in range(self.n) if k != j}

    def components(self, j: int) -> tuple[np.ndarray, np.ndarray]:
        """Robot j's margin grid and its connected parts, the others where they are now."""
        w = self.w
        others = [self.occupied[k] for k in range(self.n) if k != j]
        key = (j, tuple((float(d.centre[0]), float(d.centre[1]), d.radius) for d in others))
        if key not in self.cache:
            m = w.margin_grid(j, others)
            labels, _ = ndimage.label(m >= w.space.lipschitz_slack + SLACK,
                                      structure=self.structure)
            self.cache[key] = (m, labels)
        return self.cache[key]

    def slide(self, j: int, target) -> tuple[bool, bool]:
        """Whether robot j's disk can slide from where it is to `target`, the others standing
        still, and whether it passes a place with room for both rotations on the way."""
        w = self.w
        others = [self.occupied[k] for k in range(self.n) if k != j]
        if w.margin_at(j, target, others) < SLACK:
            return False, False
        m, labels = self.components(j)
        common = w.attach(self.occupied[j].centre, m, labels) & w.attach(target, m, labels)
        if not common:
            return False, False
        return True, any(m[labels == lab].max() >= w.R[j] + SLACK for lab in common)

    def goal_move(self, j: int) -> tuple[int, bool] | None:
        """The side of a goal circle robot j can reach now (with its rotation), or None."""
        for side, centre in self.goal_sides[j].items():
            ok, switch = self.slide(j, centre)
            if ok and (side == self.rotation[j] or self.can_switch[j] or switch):
                return side, switch
        return None

    def to_goal(self, j: int) -> bool:
        move = self.goal_move(j)
        if move is None:
            return False
        robot = self.robots[j]
        self.can_switch[j] = self.can_switch[j] or move[1]
        self.steps.append(Step(j, self.goal_sides[j][move[0]], move[0], self._others(j),
                               self.components(j)))
        self.occupied[j] = _Disk(np.array(robot.goal[:2], float),
                                 robot.safety_radius + CLEARANCE_MARGIN)
        self.done[j] = True
        self.moves.append(f"{robot.id} to its goal")
        return True

    def park(self, j: int) -> bool:
        """Move robot j to a free circle out of the way: among the reachable places (farthest
        from everyone's start and goal circles first, spread at least a disk apart), the first
        after which another robot can reach its goal; else the farthest."""
        m, labels = self.components(j)
        reach = self.w.attach(self.occupied[j].centre, m, labels)
        if not reach:
            return False
        chosen = self._first_helpful_spot(j, self._parking_spots(j, m, labels, reach))
        if chosen is None:
            return False
        cell, switch = chosen
        self.can_switch[j] = self.can_switch[j] or switch
        self.steps.append(Step(j, np.array(cell, float), None, self._others(j), (m, labels)))
        self.occupied[j] = _Disk(cell, self.w.D[j])
        self.parked[j] += 1
        self.moves.append(f"{self.robots[j].id} parks at ({cell[0]:.2f}, {cell[1]:.2f})")
        return True

    def _parking_spots(self, j: int, m: np.ndarray, labels: np.ndarray,
                       reach: set[int]) -> list[np.ndarray]:
        """Up to 12 cells robot j's disk reaches, farthest from the others' start and goal
        circles first, each at least a disk from the ones before."""
        w = self.w
        score = m.copy()
        for k in range(self.n):
            if k != j:
                for c in (*self.start_sides[k].values(), *self.goal_sides[k].values()):
                    dist = np.hypot(w.space.gx - c[0], w.space.gy - c[1]) - w.D[j] - w.D[k]
                    np.minimum(score, dist, out=score)
        flat = np.flatnonzero(np.isin(labels, list(reach)).ravel())
        order = flat[np.argsort(-score.ravel()[flat], kind="stable")]
        spots: list[np.ndarray] = []
        for idx in order:
            cell = w.space.cells.reshape(-1, 2)[idx]
            if all(np.hypot(*(cell - q)) >= w.D[j] for q in spots):
                spots.append(cell)
                if len(spots) >= 12:
                    break
        return spots

    def _first_helpful_spot(self, j: int, spots: list[np.ndarray]
                            ) -> tuple[np.ndarray, bool] | None:
        """(cell, switch) of the first spot robot j can slide to after which another robot can
        reach its goal, else of the first it can slide to; None if it reaches none."""
        here = self.occupied[j]
        chosen = None
        for cell in spots:
            ok, switch = self.slide(j, cell)
            if not ok:
                continue
            if chosen is None:
                chosen = (cell, switch)
            self.occupied[j] = _Disk(cell, self.w.D[j])
            helps = any(self.goal_move(k) is not None for k in range(self.n)
                        if k != j and not self.done[k])
            self.occupied[j] = here
            if helps:
                chosen = (cell, switch)
                break
        return chosen
