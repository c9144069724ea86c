"""How a path leaves its start and reaches its goal: the two orientation points of each end.

The paper (eq. 4) puts both orientation points on the pose's heading line, at 2/3 lambda and
lambda with lambda = 2 x the robot's radius, so the curve drives straight for a while before
it can turn. That is right where the robot has room ahead of it (every pose of the paper's
scenarios) and wrong where it has not:

* a pose facing a wall or an obstacle a few centimetres beyond rho: the straight stretch runs
  at the wall and the turn that must follow brushes it (boxes and near-walls instances ended
  2-4 mm short of rho there, the free points being half a metre away);
* a goal with a wall just behind it: the curve must arrive along the heading from behind, so
  with lambda cut to the room behind the goal it came in from the front and doubled back (a
  cusp, "the path doubles back", 2-4 cm from the goal);
* a short trip (two large robots swapping over 1.5 m with lambda 0.6 m): the straight
  stretches take up most of it, leaving no room to bend apart.

So where the straight room along the heading (backwards from a goal) is shorter than lambda
plus a turn's diameter at v_min, or that length exceeds half the start-goal distance, the end
*turns*: the first orientation point stays on the heading line (the heading at the pose is
kept exactly) and the second moves onto a turn, to the side the other pose lies on (on a short
trip to the robot's right at both ends: one rule for everyone, so robots swapping places turn
apart, as the seed plan's bends do), else to the other side. The turns of `_TURNS` are tried
at radii from the turning radius at v_pref down to v_min (on a short trip from v_min up, so
that the turn stays on the robot's side of the trip), each judged on the spline it gives
near the pose (clear of walls and obstacles, curvature within the bound at that speed). A pose
with room for none of them tries tighter radii at v_min, then a grid of turns (`_grid_turn`),
at last keeping only rho + separation margin near the pose; if none fits, lambda is cut to the
straight room as before. Elsewhere nothing changes.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

from common.planner.constraints import clearance_needed
from common.world.model import PlannerConfig, Robot

_ARC_SLACK = (1.25, 1.0)  # R = this x v / (omega_max (1 - curvature_margin)), widest first
# A pose with room for none of those tries these radii at v_min (x v_min / omega) last: every
# candidate is judged on its own spline's curvature, so R is only where the search looks, and
# the splines of a tighter R still keep the bound on the wide turns of `_TURNS`
_LAST_SLACK = (0.9, 0.8, 0.7)
_ARC_CLEAR = 0.005        # m beyond rho + separation_margin the turning curve must keep (the
#                           free points bend it too); the grid's last try keeps only the rest
# (tangent distance, turn, distance of the second point) in units of R, tried in this order:
# wide quarter and eighth turns (their splines peak at about 1.17 / R and 1.02 / R), then
# tighter ones for poses with less room; each is judged on its spline (_turning_points)
_TURNS = ((1.0, np.pi / 2, 1.6), (0.5, np.pi / 4, 1.6), (0.5, np.pi / 2, 1.0),
          (0.3, np.pi / 2, 1.0), (0.5, np.pi / 4, 1.0))


class Ends(NamedTuple):
    """A robot's orientation points: (2, 2) arrays for the start and the goal, inner point
    (next to the free points) last; the two ends' outward headings at their inner points (the
    direction the path runs there, away from its pose: the start's heading, the goal's heading
    + pi, or along the turn's last leg for a turned end); and the ends ("start", "goal") that
    needed a turn but had room for none, the last resorts' included (the paper's points
    there, lambda cut)."""
    start: np.ndarray
    goal: np.ndarray
    outward: tuple[float, float]
    tight: tuple[str, ...]


def orientation_points(robot: Robot, config: PlannerConfig, clearance) -> Ends:
    """The orientation points of both ends of a robot's path (`Ends`).

    `clearance(points (M, 2)) -> (M,)` is the obstacle field's distance to walls and obstacles.
    The other pose (the goal seen from the start, and the other way round) picks the side of a
    turn."""
    full = 2.0 * robot.radius
    need = clearance_needed(robot.safety_radius, config)
    omega = (1.0 - config.curvature_margin) * robot.omega_max
    speeds = [v for v in (robot.v_pref, robot.v_min) for _ in _ARC_SLACK]
    radii = [slack * v / omega for v, slack in zip(speeds, _ARC_SLACK * 2)]
    room = full + 2.0 * _ARC_SLACK[0] * robot.v_min / omega   # lambda, then a turn at v_min
    trip = float(np.hypot(robot.goal[0] - robot.start[0], robot.goal[1] - robot.start[1]))
    short = room > 0.5 * trip     # the straight stretches would take up most of the trip
    out, outward, tight = [], [], []
    for name, (x, y, h), sign, other in (("start", robot.start, 1.0, robot.goal),
                                         ("goal", robot.goal, -1.0, robot.start)):
        p = np.array([x, y])
        d = sign * np.array([np.cos(h), np.sin(h)])   # the way the path runs from this end
        turned = None
        if config.turning_ends and (short or not _clear_ahead(p, d, clearance, need, room)):
            # a short trip turns to the robot's right at both ends (one rule for everyone, so
            # that two robots swapping places turn apart: the seed plan's bends do the same)
            side = (-1.0 if sign > 0 else 1.0) if short else None
            # ... and tries the tightest turns first: a wide one reaches past the middle of
            # the trip, into the other end's (and a swapping partner's) way
            order = slice(None, None, -1) if short else slice(None)
            other_p = np.asarray(other[:2], float)
            turned = _turning_points(p, d, radii[order], speeds[order], omega, clearance,
                                     need + _ARC_CLEAR, other_p, config, side)
            if turned is None and not short:   # the last resorts: tighter radii, the grid
                turned = _turning_points(p, d, [k * robot.v_min / omega for k in _LAST_SLACK],
                                         [robot.v_min] * len(_LAST_SLACK), omega, clearance,
                                         need + _ARC_CLEAR, other_p, config, side)
                for keep in (_ARC_CLEAR, 0.0):   # the grid, at last without the 5 mm
                    if turned is None:
                        turned = _grid_turn(p, d, robot, omega, clearance, need + keep, config)
                if turned is None:
                    tight.append(name)
        if turned is None:
            lam = _straight_lambda(p, d, clearance, need, full)
            near = p + (2.0 / 3.0) * lam * d
            turned = np.stack([near, near + (1.0 / 3.0) * lam * d])   # eq. 4's arithmetic
            outward.append(h if sign > 0 else h + np.pi)
        else:
            leg = turned[1] - turned[0]
            outward.append(float(np.arctan2(leg[1], leg[0])))
        out.append(turned)
    return Ends(out[0], out[1], (outward[0], outward[1]), tuple(tight))


def _clear_ahead(p, d, clearance, need, reach) -> bool:
    u = np.linspace(0.0, reach, 61)[1:]
    return bool(np.all(clearance(p + u[:, None] * d) >= need))


def _straight_lambda(p, d, clearance, need, full) -> float:
    """lambda on the heading line: `full`, cut to half of how far the robot can drive straight
    keeping `need`, but not below a tenth of `full`."""
    u = np.linspace(0.0, 1.0, 41)[:, None] * full
    clear = clearance(p + u * d) >= need
    blocked = np.flatnonzero(~clear[1:])
    lam = full if blocked.size == 0 else 0.5 * float(u[blocked[0], 0])
    return max(lam, 0.1 * full)


def _turning_points(p, d, radii, speeds, omega, clearance, need, other, config,
                    side: float | None = None) -> np.ndarray | None:
    """The two orientation points of the first turn of `_TURNS` (at the given radii, on the
    other pose's side first) that keeps clear and within the curvature bound at its speed
    (`_judge`), or None."""
    left = np.array([-d[1], d[0]])
    if side is None:
        side = 1.0 if float(np.dot(other - p, left)) >= 0.0 else -1.0
    # every turn on both sides, in the order they are tried
    tangent, turn, spread = (np.repeat(a, 2) for a in np.array(_TURNS).T)
    sides = np.tile([side, -side], len(_TURNS))
    for radius, v in zip(radii, speeds):
        corner, second, ok, _ = _judge(p, d, radius, tangent, turn, spread, sides, clearance,
                                       need, omega / v, config)
        if ok.any():
            k = int(np.argmax(ok))
            return np.stack([corner[k], second[k]])
    return None


# The last resort's grid (units of R at v_min): tangent distance, turn, distance of the second
# point; judged on the spline within 2 R of the pose at least, the most clearance wins
_GRID = (np.arange(0.1, 1.61, 0.1), np.radians(np.arange(15.0, 181.0, 15.0)),
         np.arange(0.4, 2.41, 0.2))


def _grid_turn(p, d, robot: Robot, omega, clearance, need, config) -> np.ndarray | None:
    """A turn for a pose with room for none of `_TURNS`: the candidate of `_GRID` (both
    sides) that keeps the curvature bound at v_min with the most clearance, judged within
    2 R of the pose at least, or None."""
    radius = robot.v_min / omega
    tangent, turn, spread, side = (a.ravel() for a in np.meshgrid(*_GRID, (1.0, -1.0),
                                                                   indexing="ij"))
    corner, second, ok, margin = _judge(p, d, radius, tangent, turn, spread, side, clearance,
                                        need, omega / robot.v_min, config,
                                        window=2.0 * radius)
    if not ok.any():
        return None
    k = int(np.argmax(np.where(ok, margin, -np.inf)))
    return np.stack([corner[k], second[k]])


def _judge(p, d, radius, tangent, turn, spread, side, clearance, need, kappa_max, config,
           window: float = 0.0):
    """Candidate turns (`_turn_points`, K of them) judged on the spline each gives near p
    (within 1.2 x its second point's distance, and at least `window`): its corners and second
    points (K, 2), whether it keeps `need` from walls and obstacles and bends at most
    `kappa_max` there (K,), and the clearance it keeps beyond `need` (K,)."""
    corner, second, points = _turn_points(p, d, radius, tangent, turn, spread, side, config)
    smp = _basis(config).evaluate(points, np.ones(points.shape[:2]))
    xy = smp.points                                                   # (K, S, 2)
    reach = np.maximum(1.2 * np.hypot(*(second - p).T), window)
    near = np.hypot(xy[..., 0] - p[0], xy[..., 1] - p[1]) <= reach[:, None]
    margin = np.full(near.shape, np.inf)
    margin[near] = clearance(xy[near]) - need
    margin = margin.min(axis=1)
    kappa = np.where(near, smp.curvature(), 0.0).max(axis=1)
    return corner, second, (margin >= 0.0) & (kappa <= kappa_max), margin


def _turn_points(p, d, radius, tangent, turn, spread, side, config):
    """Candidate turns (arrays of K values each, or scalars): the corner on the heading line,
    the second point `spread` R along a turn of `turn` to `side`, and the control points
    (K, Np, 2) of the spline they give near p (p, as many copies as the encoding has, the two
    points, then points continuing along the turned heading, as free points would)."""
    tangent, turn, spread, side = np.broadcast_arrays(*(np.atleast_1d(np.asarray(a, float))
                                                        for a in (tangent, turn, spread, side)))
    n_control, c = config.n_control, config.pose_copies
    left = np.array([-d[1], d[0]])
    r = (spread * radius)[:, None]
    sn, cs, sd = np.sin(turn)[:, None], np.cos(turn)[:, None], side[:, None]
    corner = p + (tangent * radius)[:, None] * d
    second = p + sd * r * left + r * (sn * d - sd * cs * left)
    heading = cs * d + sd * sn * left
    points = np.empty((len(turn), n_control, 2))
    points[:, :c] = p
    points[:, c], points[:, c + 1] = corner, second
    steps = np.arange(1, n_control - c - 1)[None, :, None] * 2.0 * radius
    points[:, c + 2:] = second[:, None] + steps * heading[:, None]
    return corner, second, points


_BASES: dict = {}


def _basis(config: PlannerConfig):
    """The planner's spline basis for this layout (150 samples), built once per layout."""
    from common.curves.nurbs import NurbsBasis

    key = (config.degree, config.n_control, config.clamped_knots)
    if key not in _BASES:
        _BASES[key] = NurbsBasis.over_moving_domain(config.n_control, config.degree, 150,
                                                    config.clamped_knots)
    return _BASES[key]
