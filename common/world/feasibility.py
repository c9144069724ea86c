"""Refusing scenarios that no plan can solve, before anything starts.

`common.world.scenario` already refuses poses closer than rho to a wall or an obstacle and starts (or
goals) closer than rho_i + rho_j to each other. This adds what needs the robot's motion model:

* **no room to turn** (a robot that cannot turn on the spot: common.world.motion). A robot drives forward at v >= v_min with curvature <= omega_max / v, so
  it never turns tighter than R = v_min / omega_max. A path leaving pose p with heading h cannot
  enter the two circles of radius R tangent to h at p before it has left the disk of radius 2R
  about p, so it first leaves the disk of radius r < 2R through the arc of bearings within
  asin(r / 2R) of h. If that whole arc lies where the robot's centre may not be (closer than rho
  to a wall or an obstacle), every path out of p is blocked: the pose faces a wall without room
  to turn. The same holds for the goal with the heading reversed (the path into it, driven
  backwards in time). The check uses shapely's polygonal buffers, which lie inside the true
  ones, so the free space it sees is, if anything, larger than the true one: it never refuses a
  pose that has room.
* **unreachable goal.** The start and the goal lie in different connected parts of the free
  space of the robot's centre (the workspace shrunk by rho, minus the obstacles grown by rho).

Both are necessary conditions only: a scenario that passes may still have no plan.
"""
from __future__ import annotations

import math

import numpy as np
from shapely.geometry import LineString, Point, Polygon, box
from shapely.ops import unary_union

from common.world.model import Robot, Scenario
from common.world.motion import model_of

_ARC_POINTS = 64
_RADII = np.linspace(0.2, 1.9, 10)  # exit-disk radii, in turning radii (below 2 R)
_BEARING_SLACK = 0.02               # rad added to each side of the exit arc: refuse only surely
_QUAD_SEGS = 16
_LATTICE_MAX = 4_000_000            # corner points of a grid's refined clearance lattice


class Unplannable(ValueError):
    """A robot pose or pair that no plan can satisfy: `field` is e.g. ``robots[2].goal``."""

    def __init__(self, field: str, reason: str):
        super().__init__(field, reason)
        self.field = field
        self.reason = reason

    def __str__(self) -> str:
        return f"{self.field}: {self.reason}"


class _FreeSpace:
    """Where the centre of a robot of safety radius rho may be (polygons: shapely's)."""

    def __init__(self, scenario: Scenario, rho: float):
        ws = scenario.workspace
        self.scenario = scenario
        inner = box(ws.xmin + rho, ws.ymin + rho, ws.xmax - rho, ws.ymax - rho) \
            if min(ws.width, ws.height) > 2 * rho else Polygon()
        grown = [Polygon(p).buffer(rho, quad_segs=_QUAD_SEGS) for p in scenario.obstacles]
        self.region = inner.difference(unary_union(grown)) if grown else inner
        self.parts = list(getattr(self.region, "geoms", [self.region]))

    def has_room(self, arc: LineString) -> bool:
        return arc.intersects(self.region)

    def part_of(self, x: float, y: float) -> int | None:
        """The index of the connected part holding (x, y) (within 1 um: poses may sit exactly
        rho from a wall), or None."""
        point = Point(x, y)
        best = min(range(len(self.parts)), key=lambda k: self.parts[k].distance(point),
                   default=None)
        if best is None or self.parts[best].distance(point) > 1e-6:
            return None
        return best

    def blocker(self, x: float, y: float) -> str:
        """What the point (x, y) is closest to: a wall or obstacles[k]."""
        ws = self.scenario.workspace
        walls = {"xmin": x - ws.xmin, "xmax": ws.xmax - x, "ymin": y - ws.ymin,
                 "ymax": ws.ymax - y}
        wall, gap = min(walls.items(), key=lambda kv: kv[1])
        point = Point(x, y)
        near = [(Polygon(p).distance(point), k) for k, p in enumerate(self.scenario.obstacles)]
        if near and min(near)[0] < gap:
            return f"obstacles[{min(near)[1]}]"
        return f"the wall {wall}"


class _GridFreeSpace:
    """The same for a scenario with an occupancy grid, on the exact clearance (walls,
    polygons and blocked cells: common.world.obstacle_field). Both tests lean towards room:
    an arc has room if one of its points, `_ARC_POINTS` of them, has clearance rho less half
    their spacing (a free point between two has a sample that near); the free space's parts
    are those of the clearance lattice's points with clearance rho - step / sqrt(2), joined
    8-wise (the nearest point of every point of a free path is such a point, and consecutive
    ones are neighbours), so a start and goal in different parts are surely separated."""

    def __init__(self, scenario: Scenario, rho: float):
        from scipy import ndimage

        from common.world.obstacle_field import ObstacleField

        self.scenario = scenario
        self.rho = rho
        self.field = ObstacleField.of(scenario)
        # corners of the cells cut finer where a cell is large against rho (the threshold
        # rho - step / sqrt(2) should keep most of rho)
        res = self.field.occupancy.resolution
        refine = max(1, math.ceil(2.0 * res / (math.sqrt(2.0) * rho)))
        # ... but never to more lattice points than _LATTICE_MAX (cells of tens of metres
        # against a rho of centimetres): a coarser lattice's threshold keeps less of rho, so
        # the test leans further towards room, as it may
        cells = self.field.occupancy.cells.size
        refine = max(1, min(refine, math.isqrt(max(1, _LATTICE_MAX // max(cells, 1)))))
        xs, ys, values = self.field.corner_clearance(refine)
        self.x0, self.y0, self.h = xs[0], ys[0], res / refine
        open_ = values >= rho - self.h / math.sqrt(2.0)
        self.labels, _ = ndimage.label(open_, structure=np.ones((3, 3), bool))

    def has_room(self, arc: LineString) -> bool:
        pts = np.asarray(arc.coords)
        spacing = float(np.max(np.hypot(*np.diff(pts, axis=0).T), initial=0.0))
        return bool((self.field.clearance(pts) >= self.rho - 0.5 * spacing).any())

    def part_of(self, x: float, y: float) -> int | None:
        i = int(round((x - self.x0) / self.h))
        j = int(round((y - self.y0) / self.h))
        if not (0 <= i < self.labels.shape[0] and 0 <= j < self.labels.shape[1]):
            return None
        return int(self.labels[i, j]) or None

    def blocker(self, x: float, y: float) -> str:
        ws = self.scenario.workspace
        walls = {"xmin": x - ws.xmin, "xmax": ws.xmax - x, "ymin": y - ws.ymin,
                 "ymax": ws.ymax - y}
        wall, gap = min(walls.items(), key=lambda kv: kv[1])
        if float(self.field.obstacle_distance(np.array([[x, y]]))[0]) < gap:
            return "a blocked cell of the map" if self.field.cells is not None else "an obstacle"
        return f"the wall {wall}"


def exit_arc(x: float, y: float, heading: float, turning_radius: float, r: float) -> LineString:
    """The points at distance r from (x, y) through which a forward path of curvature at most
    1 / turning_radius first leaves the disk of radius r (r < 2 turning_radius)."""
    half = math.asin(min(1.0, r / (2.0 * turning_radius))) + _BEARING_SLACK
    bearings = heading + np.linspace(-half, half, _ARC_POINTS)
    return LineString(np.stack([x + r * np.cos(bearings), y + r * np.sin(bearings)], axis=1))


def _blocked_within(robot: Robot, pose, heading: float, free: _FreeSpace,
                    other) -> float | None:
    """The smallest exit radius at which every way out of `pose` (driving along `heading`) is
    blocked, or None if there is room. Radii beyond the distance to `other` (the other end of
    the robot's trip) are not asked: the path need not leave that disk."""
    R = robot.v_min / robot.omega_max
    reach = math.hypot(other[0] - pose[0], other[1] - pose[1])
    for r in _RADII * R:
        if r >= reach:
            break
        if not free.has_room(exit_arc(pose[0], pose[1], heading, R, r)):
            return float(r)
    return None


def free_space(scenario: Scenario, rho: float, spaces: dict) -> "_FreeSpace | _GridFreeSpace":
    """Where the centre of a robot of safety radius rho may be, one per rho in `spaces`."""
    if rho not in spaces:
        kind = _GridFreeSpace if scenario.grid is not None else _FreeSpace
        spaces[rho] = kind(scenario, rho)
    return spaces[rho]


def check_plannable(scenario: Scenario) -> None:
    """Raise `Unplannable` for the first robot that no plan can move (module docstring)."""
    spaces: dict[float, _FreeSpace | _GridFreeSpace] = {}
    for i, robot in enumerate(scenario.robots):
        rho = robot.safety_radius
        free = free_space(scenario, rho, spaces)
        R = robot.v_min / robot.omega_max
        # a robot that turns on the spot leaves (reaches) a pose along any heading
        ends = () if model_of(robot).turns_in_place else (
                ("start", robot.start, robot.start[2], robot.goal),
                ("goal", robot.goal, robot.goal[2] + math.pi, robot.start))
        for name, pose, heading, other in ends:
            r = _blocked_within(robot, pose, heading, free, other)
            if r is None:
                continue
            ahead = (pose[0] + r * math.cos(heading), pose[1] + r * math.sin(heading))
            way = "out of" if name == "start" else "into"
            raise Unplannable(
                f"robots[{i}].{name}",
                f"robot {robot.id!r} {name} ({pose[0]:g}, {pose[1]:g}) heading "
                f"{math.degrees(pose[2]):.1f} deg has no room to turn: at v_min = "
                f"{robot.v_min:g} m/s it turns on circles of radius v_min / omega_max = "
                f"{R:.4g} m at the tightest, and every way {way} this pose passes closer than "
                f"rho = {rho:g} m to {free.blocker(*ahead)} within {r:.3g} m of it")
        a = free.part_of(robot.start[0], robot.start[1])
        b = free.part_of(robot.goal[0], robot.goal[1])
        if a is None or b is None or a != b:
            raise Unplannable(
                f"robots[{i}].goal",
                f"robot {robot.id!r} goal ({robot.goal[0]:g}, {robot.goal[1]:g}) is not "
                f"reachable from its start ({robot.start[0]:g}, {robot.start[1]:g}): walls and "
                f"obstacles grown by rho = {rho:g} m separate them")
