"""Independent dense check of a plan (`mapp validate`).

It rebuilds every curve from the plan's own fields (degree, knots, control points, weights),
samples it far more densely than the planner does, and certifies what happens between samples:
distances are 1-Lipschitz in position, so a sample at distance d certifies d - gap/2 for the
stretch up to half way to its neighbours; curvature is bounded between samples by
common.plans.curvature_bound. Nothing here reuses the planner's samples. What each kind
guarantees: docs/formats.md, `mapp validate`.

The motion checked is the plan's promise (docs/formats.md): robot i stands at its start until
its `departure` (absent: 0), drives its curve at its constant speed, and stands at its goal
once it arrives; the separation check covers every instant until the last robot arrives.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from common.world.obstacle_field import ObstacleField
from common.world.model import Robot, Scenario
from common.curves.nurbs import CurveSamples, NurbsBasis, valid_domain
from common.plans.curvature_bound import certify_curvature

DENSE_SAMPLES = 6000
CURVATURE_SAMPLES = 2000  # intervals of the curvature bound before refinement
POSITION_TOL = 1e-6      # m, start/goal position
HEADING_TOL = 1e-3       # rad
DISTANCE_TOL = 1e-9      # m, below the required clearance / separation
TIME_STEP_MOTION = 1e-3  # m: the relative motion of two robots between checked instants


@dataclass(frozen=True)
class Violation:
    kind: str       # curve, pose, heading, reversal, speed, clearance, curvature, timing, separation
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

    @property
    def points(self) -> np.ndarray:
        return self.samples.points[0]

    @property
    def length(self) -> float:
        return float(self.arc[-1])

    @property
    def arrival(self) -> float:
        return self.departure + self.length / self.speed

    def position_at(self, t: np.ndarray) -> np.ndarray:
        s = np.clip(self.speed * (t - self.departure), 0.0, self.length)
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
    return DenseCurve(robot, cs, arc, float(entry["speed"]), float(entry.get("departure") or 0.0))


def _angle_error(direction: np.ndarray, heading: float) -> float:
    ang = np.arctan2(direction[1], direction[0]) - heading
    return float(abs((ang + np.pi) % (2 * np.pi) - np.pi))


def _speed_in_bounds(dc: DenseCurve) -> bool:
    return dc.robot.v_min - 1e-12 <= dc.speed <= dc.robot.v_max + 1e-12


def _add(rep: ValidationReport, dc: DenseCurve, kind: str, msg: str, k: int | None = None,
         amount: float | None = None) -> None:
    """Record one violation of robot `dc`, at its dense sample k if given."""
    rid, pts = dc.robot.id, dc.points
    where = time = None
    if k is not None:
        where = (float(pts[k, 0]), float(pts[k, 1]))
        time = float(dc.departure + dc.arc[k] / dc.speed) if dc.speed > 0 else None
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
    _check_ends(rep, dc, moving)
    if not _speed_in_bounds(dc):
        _add(rep, dc, "speed", f"speed {dc.speed:.4g} m/s outside [{r.v_min}, {r.v_max}]",
             amount=float(max(r.v_min - dc.speed, dc.speed - r.v_max)))
    _check_clearance_and_curvature(rep, dc, field_)
    if not any(v.kind == "curvature" and v.robots == (r.id,) for v in rep.violations):
        _check_curvature_between_samples(rep, dc, entry)
    claimed = entry.get("travel_time")
    actual = dc.length / dc.speed
    if claimed is not None and abs(float(claimed) - actual) > 1e-3 * actual + 1e-6:
        _add(rep, dc, "timing", f"travel_time {float(claimed):.4f} s but length/speed = "
                                f"{actual:.4f} s", amount=float(abs(float(claimed) - actual)))
    return True


def _check_ends(rep: ValidationReport, dc: DenseCurve, moving: np.ndarray) -> None:
    """The curve's ends on the poses, its headings there, and no reversal in between."""
    r, pts = dc.robot, dc.points
    for name, pose, p in (("start", r.start, pts[0]), ("goal", r.goal, pts[-1])):
        err = float(np.hypot(p[0] - pose[0], p[1] - pose[1]))
        if err > POSITION_TOL:
            _add(rep, dc, "pose", f"curve {name} {p.round(4).tolist()} is {err:.3g} m from the "
                                  f"{name} pose", 0 if name == "start" else len(pts) - 1, err)
    d1 = dc.samples.d1[0]
    for name, idx, heading in (("start", moving[0], r.start[2]), ("goal", moving[-1], r.goal[2])):
        err = _angle_error(d1[idx], heading)
        if err > HEADING_TOL:
            _add(rep, dc, "heading", f"{name} heading off by {np.degrees(err):.3g} deg", idx,
                 float(np.degrees(err)))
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


def _check_pairs(rep: ValidationReport, curves: list[DenseCurve]):
    # A speed outside the robot's bounds is already a violation; a tiny one would also make the
    # time grid below (spacing set by the fastest robot, length by the slowest) huge.
    curves = [c for c in curves if _speed_in_bounds(c)]
    if len(curves) < 2:
        return
    horizon = max(c.arrival for c in curves)
    vmax = max(c.speed for c in curves)
    dt = TIME_STEP_MOTION / (2.0 * vmax)
    t = np.arange(0.0, horizon + dt, dt)
    pos = [c.position_at(t) for c in curves]
    for i in range(len(curves)):
        for j in range(i + 1, len(curves)):
            a, b = curves[i], curves[j]
            gap = pos[i] - pos[j]
            certified = np.hypot(gap[:, 0], gap[:, 1]) - 0.5 * (a.speed + b.speed) * dt
            k = int(np.argmin(certified))
            rep.min_separation = min(rep.min_separation, float(certified[k]))
            need = a.robot.safety_radius + b.robot.safety_radius
            if certified[k] < need - DISTANCE_TOL:
                ids = (a.robot.id, b.robot.id)
                rep.violations.append(Violation(
                    "separation", ids, f"{ids[0]}-{ids[1]}: separation {certified[k]:.4f} m < "
                    f"{need:.4f} m at t = {t[k]:.2f} s near ({pos[i][k, 0]:.3f}, "
                    f"{pos[i][k, 1]:.3f})",
                    (float(0.5 * (pos[i][k, 0] + pos[j][k, 0])),
                     float(0.5 * (pos[i][k, 1] + pos[j][k, 1]))),
                    float(t[k]), float(need - certified[k])))


def validate_plan(plan: dict, scenario: Scenario) -> ValidationReport:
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
