"""Independent dense check of a plan (`mapp validate`).

It rebuilds every curve from the plan's own fields (degree, knots, control points, weights),
samples it far more densely than the planner does, and certifies what happens between samples:
distances are 1-Lipschitz in position, so a sample at distance d certifies d - gap/2 for the
stretch up to half way to its neighbours; curvature is bounded between samples by
common.plans.curvature_bound. Nothing here reuses the planner's samples. What each kind
guarantees: docs/formats.md, `mapp validate`.

The motion checked is the plan's promise (docs/formats.md): robot i stands at its start until
its `departure` (absent: 0), drives its curve at its constant speed (with the robot's `a_max`:
ramped at a_max from rest and to rest, common.plans.ramp), and stands at its goal once it
arrives; the separation check covers every instant until the last robot arrives. A diff-drive
robot's entry may add `motions` (docs/formats.md): a turn on the spot before its departure and
one after its arrival, and its curve driven in reverse; it stands as a disk while it turns, so
the separation check is the same, and the checks of its headings, speed and turn windows follow
its motions (`motions_of`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from common.plans.plan import PlanError
from common.plans.motions import EntryMotions, motions_of  # noqa: F401 (also read from here)
from common.world import limits
from common.world.motion import FORWARD, REVERSE, TURN_TOLERANCE, model_of

from common.world.obstacle_field import ObstacleField
from common.world.model import Robot, Scenario
from common.curves.nurbs import CurveSamples, NurbsBasis, valid_domain
from common.plans.curvature_bound import certify_curvature
from common.plans.ramp import SpeedProfile

DENSE_SAMPLES = 6000
CURVATURE_SAMPLES = 2000  # intervals of the curvature bound before refinement
POSITION_TOL = 1e-6      # m, start/goal position
HEADING_TOL = 1e-3       # rad
DISTANCE_TOL = 1e-9      # m, below the required clearance / separation
TIME_STEP_MOTION = 1e-3  # m: the relative motion of two robots between checked instants
TIME_TOL = 1e-6          # s, a motion's start or end against the departure or arrival


class PlanUncheckable(PlanError):
    """A plan the dense check does not take: its check would be beyond common.world.limits
    (time grid, clearance work), or its control points lie farther from the workspace than
    the workspace may be wide (what would overflow)."""


@dataclass(frozen=True)
class Violation:
    kind: str       # curve, pose, heading, reversal, speed, clearance, curvature, timing,
    #                 separation, model, motion
    robots: tuple[str, ...]
    message: str
    # where it is worst (x, y), when along the plan (s), and by how much the bound is missed,
    # in the bound's unit (m, 1/m, deg, m/s, s); None where it does not apply
    where: tuple[float, float] | None = None
    time: float | None = None
    amount: float | None = None


@dataclass
class ValidationReport:
    violations: list[Violation] = field(default_factory=list)
    min_clearance: dict[str, float] = field(default_factory=dict)
    max_curvature_ratio: dict[str, float] = field(default_factory=dict)
    min_separation: float = float("inf")

    @property
    def feasible(self) -> bool:
        return not self.violations


@dataclass(frozen=True)
class DenseCurve:
    robot: Robot
    samples: CurveSamples  # one curve
    arc: np.ndarray
    speed: float
    departure: float = 0.0   # s standing at the start before moving
    direction: str = FORWARD  # the way the robot drives its curve (reverse: back first)

    @property
    def points(self) -> np.ndarray:
        return self.samples.points[0]

    @property
    def length(self) -> float:
        return float(self.arc[-1])

    @property
    def profile(self) -> SpeedProfile:
        """Arc length against time: constant speed, or ramped at the robot's a_max."""
        return SpeedProfile(self.length, self.speed, self.robot.a_max)

    @property
    def arrival(self) -> float:
        if self.robot.a_max is None:
            return self.departure + self.length / self.speed
        return self.departure + self.profile.travel_time

    def time_at_arc(self, arc: float) -> float:
        """The plan time at which the robot passes arc length `arc`."""
        if self.robot.a_max is None:
            return self.departure + arc / self.speed
        return self.departure + self.profile.time_at(arc)

    def position_at(self, t: np.ndarray) -> np.ndarray:
        if self.robot.a_max is None:
            s = np.clip(self.speed * (t - self.departure), 0.0, self.length)
        else:
            s = self.profile.arc_at(t - self.departure)
        return np.stack([np.interp(s, self.arc, self.points[:, 0]),
                         np.interp(s, self.arc, self.points[:, 1])], axis=-1)


def dense_curve(robot: Robot, entry: dict, n: int = DENSE_SAMPLES) -> DenseCurve:
    degree = int(entry["degree"])
    knots = np.asarray(entry["knots"], dtype=float)
    # The same curve on knots scaled to [0, 1] (a plan's own are already): knots of 1e-300
    # would make the parametric derivatives overflow.
    knots = (knots - knots[0]) / (knots[-1] - knots[0])
    lo, hi = valid_domain(knots, degree)
    params = np.linspace(lo, hi, n)
    basis = NurbsBasis(len(knots) - degree - 1, degree, params, knots=knots)
    cs = basis.evaluate(np.asarray(entry["control_points"], float)[None],
                        np.asarray(entry["weights"], float)[None])
    # Chord lengths of a dense polyline: no assumption on the parametrisation.
    chord = np.hypot(*np.diff(cs.points[0], axis=0).T)
    arc = np.concatenate([[0.0], np.cumsum(chord)])
    return DenseCurve(robot, cs, arc, float(entry["speed"]), float(entry.get("departure") or 0.0),
                      motions_of(entry).direction)


def _angle_error(direction: np.ndarray, heading: float) -> float:
    ang = np.arctan2(direction[1], direction[0]) - heading
    return float(abs((ang + np.pi) % (2 * np.pi) - np.pi))


def _speed_bounds(dc: DenseCurve) -> tuple[float, float]:
    """The robot's speeds in the direction it drives (forward's where it cannot drive that
    way: that is a violation of its own, kind "motion")."""
    model = model_of(dc.robot)
    return model.speeds(dc.direction if dc.direction in model.directions else FORWARD)


def _speed_in_bounds(dc: DenseCurve) -> bool:
    lo, hi = _speed_bounds(dc)
    return lo - 1e-12 <= dc.speed <= hi + 1e-12


def _add(rep: ValidationReport, dc: DenseCurve, kind: str, msg: str, k: int | None = None,
         amount: float | None = None, at: float | None = None) -> None:
    """Record one violation of robot `dc`, at its dense sample k if given (and at plan time
    `at` if given, else when the robot passes sample k)."""
    rid, pts = dc.robot.id, dc.points
    where = time = None
    if k is not None:
        where = (float(pts[k, 0]), float(pts[k, 1]))
        time = float(dc.time_at_arc(float(dc.arc[k]))) if dc.speed > 0 else None
    if at is not None:
        time = float(at)
    rep.violations.append(Violation(kind, (rid,), f"{rid}: {msg}", where, time, amount))


def _check_robot(rep: ValidationReport, dc: DenseCurve, entry: dict,
                 field_: ObstacleField) -> bool:
    """Record the robot's own violations; False if its curve is unusable for the pair check."""
    r = dc.robot
    pts = dc.points
    speed = dc.samples.speed[0]
    if not (np.all(np.isfinite(pts)) and np.all(np.isfinite(speed))):
        _add(rep, dc, "curve", "the curve has non-finite points (weights or knots out of range)")
        return False
    moving = np.flatnonzero(speed > 1e-3 * speed.mean())
    if moving.size < 2 or dc.length <= 1e-9:
        _add(rep, dc, "curve", "the curve does not move: every control point is the same")
        return False
    motions = motions_of(entry)
    _check_ends(rep, dc, moving, motions)
    if not _speed_in_bounds(dc):
        lo, hi = _speed_bounds(dc)
        way = "reverse speed" if dc.direction == REVERSE else "speed"
        _add(rep, dc, "speed", f"{way} {dc.speed:.4g} m/s outside [{lo}, {hi}]",
             amount=float(max(lo - dc.speed, dc.speed - hi)))
    _check_clearance_and_curvature(rep, dc, field_)
    if not any(v.kind == "curvature" and v.robots == (r.id,) for v in rep.violations):
        _check_curvature_between_samples(rep, dc, entry)
    claimed = entry.get("travel_time")
    actual = dc.arrival - dc.departure
    if claimed is not None and abs(float(claimed) - actual) > 1e-3 * actual + 1e-6:
        how = ("length/speed" if r.a_max is None else
               f"length/speed + the ramps at a_max {r.a_max:g} m/s^2")
        _add(rep, dc, "timing", f"travel_time {float(claimed):.4f} s but {how} = "
                                f"{actual:.4f} s", amount=float(abs(float(claimed) - actual)))
    _check_ramp(rep, dc, entry)
    _check_motions(rep, dc, motions)
    return True


def _check_motions(rep: ValidationReport, dc: DenseCurve, motions: EntryMotions) -> None:
    """The entry's model is the robot's, it drives only the ways the robot can, its drive is
    the entry's timing, and each turn on the spot fits its window and lasts at least as long
    as the robot takes to turn that far (common.world.motion)."""
    r, model = dc.robot, model_of(dc.robot)
    if motions.model is not None and motions.model != r.model:
        _add(rep, dc, "model", f"the plan's entry is a {motions.model} robot's but the robot's "
                               f"model is {r.model}")
    if dc.direction not in model.directions:
        why = "reverse = false" if model.turns_in_place else f"a {model.name} drives forward only"
        _add(rep, dc, "motion", f"drives its curve in {dc.direction}, which it cannot ({why})", 0)
    drive, arrival = motions.drive, dc.arrival
    travel = arrival - dc.departure
    if drive is not None:
        if abs(drive.start - dc.departure) > TIME_TOL:
            _add(rep, dc, "timing", f"the drive starts at {drive.start:.4f} s but the departure is "
                                    f"{dc.departure:.4f} s", amount=abs(drive.start - dc.departure))
        if abs(drive.duration - travel) > 1e-3 * travel + 1e-6:
            _add(rep, dc, "timing", f"the drive lasts {drive.duration:.4f} s but the curve takes "
                                    f"{travel:.4f} s", amount=abs(drive.duration - travel))
        if abs(drive.speed - dc.speed) > 1e-9 * dc.speed:
            _add(rep, dc, "timing", f"the drive's speed {drive.speed:.6g} m/s is not the entry's "
                                    f"{dc.speed:.6g} m/s", amount=abs(drive.speed - dc.speed))
    last = len(dc.points) - 1
    for name, turn in motions.turns:
        k = 0 if name == "start" else last
        deg = math.degrees(turn.angle)
        window = f"{name} turn of {deg:.4g} deg in [{turn.start:.4f}, {turn.end:.4f}] s"
        need = model.turn_time(turn.angle)
        if math.isinf(need):
            _add(rep, dc, "motion", f"{window}: a {model.name} cannot turn on the spot", k,
                 at=turn.start)
        elif turn.duration < need * (1.0 - TURN_TOLERANCE):
            _add(rep, dc, "motion", f"{window} lasts {turn.duration:.4f} s, less than the "
                                    f"{need:.4f} s the robot takes to turn that far", k,
                 need - turn.duration, at=turn.start)
        if name == "start" and turn.end > dc.departure + TIME_TOL:
            _add(rep, dc, "motion", f"{window} ends after the departure at {dc.departure:.4f} s",
                 k, turn.end - dc.departure, at=dc.departure)
        if name == "goal" and turn.start < arrival - (1e-3 * travel + 1e-6):
            _add(rep, dc, "motion", f"{window} starts before the arrival at {arrival:.4f} s", k,
                 arrival - turn.start, at=turn.start)


def _check_ramp(rep: ValidationReport, dc: DenseCurve, entry: dict) -> None:
    """A plan entry's `a_max` (the ramps its timing assumes) must be the robot's: a plan made
    for a base that accelerates faster promises arrivals this one cannot keep, and one without
    ramps promises positions during them that no base with limits reaches."""
    r, given = dc.robot, entry.get("a_max")
    if given is None and r.a_max is None:
        return
    if given is None or r.a_max is None or abs(float(given) - r.a_max) > 1e-12 * r.a_max:
        said = "no a_max (constant speed)" if given is None else f"a_max {float(given):g} m/s^2"
        robot = "none" if r.a_max is None else f"{r.a_max:g} m/s^2"
        _add(rep, dc, "timing", f"the plan's timing assumes {said} but the robot's a_max is "
                                f"{robot}")


def _check_ends(rep: ValidationReport, dc: DenseCurve, moving: np.ndarray,
                motions: EntryMotions = EntryMotions()) -> None:
    """The curve's ends on the poses, its headings there, and no reversal in between. With
    motions, the robot's heading along the curve is its tangent (+ pi in reverse): at the
    start the start heading turned by the start turn, at the goal the goal heading less the
    goal turn."""
    r, pts = dc.robot, dc.points
    for name, pose, p in (("start", r.start, pts[0]), ("goal", r.goal, pts[-1])):
        err = float(np.hypot(p[0] - pose[0], p[1] - pose[1]))
        if err > POSITION_TOL:
            _add(rep, dc, "pose", f"curve {name} {p.round(4).tolist()} is {err:.3g} m from the "
                                  f"{name} pose", 0 if name == "start" else len(pts) - 1, err)
    d1 = dc.samples.d1[0]
    offset = motions.heading_offset
    turned = {name: t.angle for name, t in motions.turns}
    for name, idx, heading in (("start", moving[0], r.start[2] + turned.get("start", 0.0)),
                               ("goal", moving[-1], r.goal[2] - turned.get("goal", 0.0))):
        err = _angle_error(d1[idx], heading - offset)
        if err > HEADING_TOL:
            side = "after" if name == "start" else "before"
            how = "".join([f" {side} the {name} turn of {np.degrees(turned[name]):.4g} deg"
                           if name in turned else "", " (driving in reverse)" if offset else ""])
            _add(rep, dc, "heading", f"{name} heading off by {np.degrees(err):.3g} deg{how}",
                 idx, float(np.degrees(err)))
    # A cusp (the path doubling back) has zero parametric speed at a point, where curvature is
    # undefined and the stationary mask above hides it: but the tangent flips across it.
    speed = dc.samples.speed[0]
    tangent = d1[moving] / speed[moving, None]
    flips = np.flatnonzero(np.sum(tangent[1:] * tangent[:-1], axis=1) < 0.0)
    if flips.size:
        p = pts[moving[flips[0]]]
        _add(rep, dc, "reversal", f"the path doubles back near ({p[0]:.3f}, {p[1]:.3f}): a robot "
                                  "cannot drive it forward at constant speed",
             int(moving[flips[0]]))


def _check_clearance_and_curvature(rep: ValidationReport, dc: DenseCurve,
                                   field_: ObstacleField) -> None:
    """Clearance rho (certified between samples by half the gap) and the curvature bound."""
    r, rid, pts = dc.robot, dc.robot.id, dc.points
    gap = np.diff(dc.arc)
    half_gap = 0.5 * np.maximum(np.r_[0.0, gap], np.r_[gap, 0.0])
    certified = field_.clearance(pts) - half_gap
    k = int(np.argmin(certified))
    rep.min_clearance[rid] = float(certified[k])
    if not certified[k] >= r.safety_radius - DISTANCE_TOL:    # NaN fails too
        _add(rep, dc, "clearance", f"clearance {certified[k]:.4f} m < rho {r.safety_radius} m "
                                   f"near ({pts[k, 0]:.3f}, {pts[k, 1]:.3f})", k,
             float(r.safety_radius - certified[k]))
    ratio = dc.samples.curvature()[0] * dc.speed / r.omega_max
    k = int(np.argmax(ratio))
    rep.max_curvature_ratio[rid] = float(ratio[k])
    if not ratio[k] <= 1.0 + 1e-9:                             # NaN fails too
        _add(rep, dc, "curvature", f"curvature {ratio[k] * r.omega_max / dc.speed:.4g} 1/m > "
                                   f"omega_max/v = {r.omega_max / dc.speed:.4g} 1/m near "
                                   f"({pts[k, 0]:.3f}, {pts[k, 1]:.3f})", k,
             float((ratio[k] - 1.0) * r.omega_max / dc.speed))


def _check_curvature_between_samples(rep: ValidationReport, dc: DenseCurve, entry: dict) -> None:
    """The curvature bound certified between samples too (common.plans.curvature_bound)."""
    r = dc.robot
    limit = r.omega_max / dc.speed
    bound = certify_curvature(int(entry["degree"]), entry["knots"], entry["control_points"],
                              entry["weights"], limit, float(dc.samples.stationary_speed[0, 0]),
                              CURVATURE_SAMPLES)
    if bound.certified:
        return
    lo, hi = dc.samples.params[0], dc.samples.params[-1]
    at = bound.param if bound.corner == 0.0 else bound.corner_param
    k = int(np.clip(round((at - lo) / (hi - lo) * (len(dc.arc) - 1)), 0, len(dc.arc) - 1))
    p = dc.points[k]
    if bound.corner > 0.0:
        _add(rep, dc, "curvature", f"the path turns on the spot near ({p[0]:.3f}, {p[1]:.3f}): "
                                   f"a corner {np.degrees(bound.corner):.3g} deg sharper than "
                                   f"omega_max/v allows", k)      # no finite amount in 1/m
    else:
        _add(rep, dc, "curvature", f"curvature between samples not certified below "
                                   f"omega_max/v = {limit:.4g} 1/m near ({p[0]:.3f}, {p[1]:.3f}): "
                                   f"bounded by {bound.bound:.4g} 1/m only", k,
             float(bound.bound - limit) if np.isfinite(bound.bound) else None)
_CHUNK_POSITIONS = 4_000_000   # robots x instants held at once by the pair check
_WINDOW = 256                  # instants per window of the pair check's boxes


def _pair_grid(curves: list[DenseCurve]) -> tuple[float, int]:
    """The pair check's time step (the fastest robot moves TIME_STEP_MOTION / 2 in it) and its
    number of instants, until the last robot arrives; PlanUncheckable beyond the limits."""
    horizon = max(c.arrival for c in curves)
    vmax = max(c.speed for c in curves)
    dt = TIME_STEP_MOTION / (2.0 * vmax)
    steps = math.ceil(min((horizon + dt) / dt, 1e18))   # len(np.arange(0, horizon + dt, dt))
    cause = f"a plan of {horizon:.6g} s at {vmax:.4g} m/s"
    reason = (limits.exceeded("dense_instants", steps, cause)
              or limits.exceeded("dense_robot_instants", len(curves) * steps,
                                 f"{len(curves)} robots x {limits.size_text(steps)} instants ("
                                 f"{cause})", "make"))
    if reason:
        raise PlanUncheckable(f"robots: {reason}")
    return dt, steps


def _check_pairs(rep: ValidationReport, curves: list[DenseCurve]):
    # A speed outside the robot's bounds is already a violation; a tiny one would also make the
    # time grid below (spacing set by the fastest robot, length by the slowest) huge.
    curves = [c for c in curves if _speed_in_bounds(c)]
    if len(curves) < 2:
        return
    dt, steps = _pair_grid(curves)
    n = len(curves)
    ii, jj = np.triu_indices(n, 1)
    need = np.array([a.robot.safety_radius + b.robot.safety_radius
                     for a, b in ((curves[i], curves[j]) for i, j in zip(ii, jj))])
    slack = np.array([0.5 * (curves[i].speed + curves[j].speed) * dt for i, j in zip(ii, jj)])
    best = np.full(len(ii), np.inf)        # each pair's smallest certified distance so far
    at = np.zeros(len(ii), dtype=np.int64)  # and its instant
    chunk = max(_WINDOW, _CHUNK_POSITIONS // n // _WINDOW * _WINDOW)
    for k0 in range(0, steps, chunk):
        t = dt * np.arange(k0, min(steps, k0 + chunk))
        pos = np.stack([c.position_at(t) for c in curves])                       # (N, W, 2)
        _chunk_pairs(pos, k0, ii, jj, need, slack, best, at, rep)
    rep.min_separation = min(rep.min_separation, float(best.min()))
    for p in np.flatnonzero(best < need - DISTANCE_TOL):
        a, b = curves[ii[p]], curves[jj[p]]
        k = int(at[p])
        pa, pb = a.position_at(np.array([dt * k]))[0], b.position_at(np.array([dt * k]))[0]
        ids = (a.robot.id, b.robot.id)
        rep.violations.append(Violation(
            "separation", ids, f"{ids[0]}-{ids[1]}: separation {best[p]:.4f} m < "
            f"{need[p]:.4f} m at t = {dt * k:.2f} s near ({pa[0]:.3f}, {pa[1]:.3f})",
            (float(0.5 * (pa[0] + pb[0])), float(0.5 * (pa[1] + pb[1]))),
            float(dt * k), float(need[p] - best[p])))


def _chunk_pairs(pos, k0, ii, jj, need, slack, best, at, rep) -> None:
    """One chunk of instants of the pair check. A window of instants where two robots' boxes
    are farther apart than both the pair's required distance and the smallest distance found
    so far can neither hold a violation nor lower the minimum: it is not compared instant by
    instant. So each pair's minimum, where it is below its required distance, and the overall
    minimum are those of the full comparison."""
    n, w = pos.shape[:2]
    windows = -(-w // _WINDOW)
    padded = np.concatenate([pos, np.repeat(pos[:, -1:], windows * _WINDOW - w, axis=1)], axis=1)
    blocks = padded.reshape(n, windows, _WINDOW, 2)
    low, high = blocks.min(axis=2), blocks.max(axis=2)                         # (N, S, 2)
    gap = np.maximum(0.0, np.maximum(low[ii] - high[jj], low[jj] - high[ii]))  # (P, S, 2)
    bound = np.hypot(gap[..., 0], gap[..., 1]) - slack[:, None]                # (P, S)
    floor = min(rep.min_separation, float(best.min()))
    near = bound < np.maximum(need, floor)[:, None]
    for p in np.flatnonzero(near.any(axis=1)):
        rows = np.repeat(near[p], _WINDOW)[:w]
        idx = np.flatnonzero(rows)
        d = pos[ii[p], idx] - pos[jj[p], idx]
        certified = np.hypot(d[:, 0], d[:, 1]) - slack[p]
        k = int(np.argmin(certified))
        if certified[k] < best[p]:
            best[p], at[p] = certified[k], k0 + idx[k]


def clearance_work(scenario: Scenario) -> str | None:
    """Why the dense clearance check of `scenario`'s plans is beyond its limit (every dense
    sample of every robot against every obstacle edge), or None."""
    edges = sum(len(p) for p in scenario.obstacles)
    n = len(scenario.robots)
    return limits.exceeded("dense_clearance_work", n * DENSE_SAMPLES * edges,
                           f"{n} robots x {DENSE_SAMPLES} samples x {edges:,} obstacle edges",
                           "make")


def _check_reach(plan: dict, scenario: Scenario) -> None:
    ws, reach = scenario.workspace, limits.limit("workspace_m")
    for i, entry in enumerate(plan["robots"]):
        points = np.asarray(entry["control_points"], dtype=float)
        if not points.size:
            continue
        out = float(np.max([ws.xmin - points[:, 0], points[:, 0] - ws.xmax,
                            ws.ymin - points[:, 1], points[:, 1] - ws.ymax]))
        if out > reach:
            raise PlanUncheckable(f"robots[{i}].control_points: a control point lies "
                                  f"{limits.size_text(out)} m outside the workspace; the limit "
                                  f"is {limits.size_text(reach)} m")


def validate_plan(plan: dict, scenario: Scenario) -> ValidationReport:
    """The dense check of `plan` against `scenario`; PlanUncheckable, before anything is
    allocated, for a check beyond common.world.limits."""
    reason = clearance_work(scenario)
    if reason:
        raise PlanUncheckable(f"obstacles: {reason}")
    _check_reach(plan, scenario)
    with np.errstate(all="ignore"):   # a non-finite sample is a violation ("curve") itself
        return _validate(plan, scenario)


def _validate(plan: dict, scenario: Scenario) -> ValidationReport:
    rep = ValidationReport()
    entries = {r["id"]: r for r in plan["robots"]}
    missing = [r.id for r in scenario.robots if r.id not in entries]
    extra = sorted(set(entries) - set(scenario.robot_ids))
    for rid in missing:
        rep.violations.append(Violation("robots", (rid,), f"{rid}: no path in the plan"))
    for rid in extra:
        rep.violations.append(Violation("robots", (rid,), f"{rid}: not a robot of the scenario"))
    field_ = ObstacleField.of(scenario)
    curves = []
    for robot in scenario.robots:
        if robot.id in entries:
            dc = dense_curve(robot, entries[robot.id])
            if _check_robot(rep, dc, entries[robot.id], field_):
                curves.append(dc)
    _check_pairs(rep, curves)
    return rep


def run_violations(plan: dict, scenario: Scenario) -> list[Violation]:
    """The violations of `validate_plan`, for a run's verdict: a plan too large to check
    (PlanUncheckable) cannot be called feasible, and gets one violation of kind `limit`."""
    try:
        return validate_plan(plan, scenario).violations
    except PlanUncheckable as exc:
        return [Violation("limit", scenario.robot_ids, f"the dense check cannot run: {exc}")]
