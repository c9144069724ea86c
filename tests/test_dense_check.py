"""The dense check (common.plans.validate), kind by kind and against an independent oracle.

For every kind of check, a plan made to miss its bound by a little is rejected naming that
kind, and the same plan a little inside the bound is accepted. "A little" is set by what the
check promises: poses, headings, speeds and travel times to their tolerances; distances to the
half sample gap the certificates allow for (docs/formats.md, `mapp validate`).

The oracle is written here, not imported: geomdl evaluates the curves and their derivatives,
shapely measures distances, and the motion in time is integrated from geomdl's points.
"""
from __future__ import annotations

import dataclasses

import math

import numpy as np
import pytest
import shapely
from geomdl import NURBS
from hypothesis import given, settings, strategies as st
from scipy.optimize import brentq, minimize_scalar
from shapely.geometry import LineString, Polygon, box

from common.plans.validate import DENSE_SAMPLES, HEADING_TOL, POSITION_TOL, validate_plan
from common.world.model import PlannerConfig, Robot, Scenario, Workspace
from coordinator.outputs import plan_failures

V = 0.1                    # m/s, the paper robot's v_max
RHO = 0.1075               # m, its safety radius
WS = Workspace(-2.0, -1.2, 2.0, 1.2)


# --- plans and scenarios, built here ------------------------------------------------------------
def clamped(n: int, degree: int) -> list[float]:
    spans = n - degree
    return [0.0] * (degree + 1) + [i / spans for i in range(1, spans)] + [1.0] * (degree + 1)


def entry(rid: str, points, weights=None, degree: int = 3, knots=None, speed: float = V,
          travel_time: float | None = None, departure: float | None = None) -> dict:
    points = np.asarray(points, float)
    out = {"id": rid, "degree": degree, "control_points": points.tolist(),
           "weights": list(weights if weights is not None else np.ones(len(points))),
           "knots": list(knots if knots is not None else clamped(len(points), degree)),
           "speed": speed}
    if travel_time is not None:
        out["travel_time"] = travel_time
    if departure is not None:
        out["departure"] = departure
    return out


def line(rid: str, p0, p1, speed: float = V, n: int = 5, **kw) -> dict:
    """A straight degree-3 curve p0 -> p1 (evenly spaced control points: unit-speed-like)."""
    pts = np.linspace(np.asarray(p0, float), np.asarray(p1, float), n)
    return entry(rid, pts, speed=speed, travel_time=float(np.hypot(*np.subtract(p1, p0))) / speed,
                 **kw)


def arc(rid: str, radius: float, sweep: float, speed: float = V) -> dict:
    """The exact circular arc of `radius` from (0, 0) heading +x, turning left by `sweep` < pi:
    one rational quadratic segment."""
    p0 = np.array([0.0, 0.0])
    p2 = radius * np.array([math.sin(sweep), 1.0 - math.cos(sweep)])
    p1 = np.array([radius * math.tan(sweep / 2), 0.0])
    return entry(rid, [p0, p1, p2], [1.0, math.cos(sweep / 2), 1.0], degree=2,
                 knots=[0, 0, 0, 1, 1, 1], speed=speed, travel_time=radius * sweep / speed)


def geomdl_of(e: dict) -> NURBS.Curve:
    curve = NURBS.Curve()
    curve.degree = int(e["degree"])
    curve.ctrlptsw = [[x * w, y * w, w] for (x, y), w in zip(e["control_points"], e["weights"])]
    knots = np.asarray(e["knots"], float)
    curve.knotvector = list((knots - knots[0]) / (knots[-1] - knots[0]))
    return curve


def pose_at(curve: NURBS.Curve, u: float) -> tuple[float, float, float]:
    (x, y), (dx, dy) = curve.derivatives(u, order=1)
    return (x, y, math.atan2(dy, dx))


def robot_for(e: dict, **kw) -> Robot:
    """A robot whose start and goal poses are the curve's ends (geomdl's)."""
    curve = geomdl_of(e)
    return Robot(e["id"], pose_at(curve, 0.0), pose_at(curve, 1.0), **kw)


def world(robots, obstacles=(), workspace: Workspace = WS) -> Scenario:
    return Scenario("dense", workspace, tuple(tuple(map(tuple, o)) for o in obstacles),
                    tuple(robots), PlannerConfig())


def kinds(plan: dict, scenario: Scenario) -> list[str]:
    return sorted(v.kind for v in validate_plan(plan, scenario).violations)


def one(e: dict, robot: Robot | None = None, **world_kw):
    robot = robot or robot_for(e)
    return {"robots": [e]}, world([robot], **world_kw)


def square(cx: float, cy: float, half: float) -> list[tuple[float, float]]:
    return [(cx - half, cy - half), (cx + half, cy - half), (cx + half, cy + half),
            (cx - half, cy + half)]


# --- kind by kind -------------------------------------------------------------------------------
def test_pose():
    """The curve's start and goal on the robot's poses, to POSITION_TOL."""
    e = line("a", (-1.0, 0.0), (1.0, 0.0))
    robot = robot_for(e)
    for end in (0, -1):
        for offset, expected in ((1.05 * POSITION_TOL, ["pose"]), (0.95 * POSITION_TOL, [])):
            moved = dict(e, control_points=[list(p) for p in e["control_points"]])
            moved["control_points"][end][1] += offset
            assert kinds(*one(moved, robot)) == expected, (end, offset)


def test_heading():
    """The first and last motion along the poses' headings, to HEADING_TOL."""
    e = line("a", (-1.0, 0.0), (1.0, 0.0))
    robot = robot_for(e)
    for end, neighbour in ((0, 1), (-1, -2)):
        for angle, expected in ((1.05 * HEADING_TOL, ["heading"]), (0.95 * HEADING_TOL, [])):
            pts = np.array(e["control_points"])
            leg = pts[neighbour] - pts[end]
            c, s = math.cos(angle), math.sin(angle)
            pts[neighbour] = pts[end] + [c * leg[0] - s * leg[1], s * leg[0] + c * leg[1]]
            assert kinds(*one(dict(e, control_points=pts.tolist()), robot)) == expected


@pytest.mark.parametrize("offset, expected", [(-1e-5, ["clearance"]), (1e-3, [])])
def test_walls(offset, expected):
    """A robot along the bottom wall at rho + offset. The certificate allows for half a sample
    gap (2.4 m / 6000 / 2 = 0.2 mm here): 1 mm inside is accepted."""
    y = WS.ymin + RHO + offset
    plan, scenario = one(line("a", (-1.2, y), (1.2, y)))
    assert kinds(plan, scenario) == expected
    if expected:
        (failure,) = plan_failures(plan, scenario)
        assert failure["against"] == "wall ymin" and failure["amount"] == pytest.approx(
            -offset, abs=3e-4)


@pytest.mark.parametrize("offset, expected", [(-1e-5, ["clearance"]), (1e-3, [])])
def test_obstacles(offset, expected):
    """A robot along y = 0 over a square whose top edge is rho + offset below it."""
    plan, scenario = one(line("a", (-1.2, 0.0), (1.2, 0.0)),
                         obstacles=[square(0.0, -RHO - offset - 0.2, 0.2)])
    assert kinds(plan, scenario) == expected
    if expected:
        (failure,) = plan_failures(plan, scenario)
        assert failure["against"] == "obstacles[0]"


@pytest.mark.parametrize("ratio", [1.001, 0.999])
def test_curvature(ratio):
    """An exact arc of radius 0.5 m, whose curvature is `ratio` x omega_max / v everywhere:
    the amount missed is reported to rounding (the sampled check's, not a looser bound)."""
    e = arc("a", 0.5, 1.5)
    plan, scenario = one(e, robot_for(e, omega_max=2.0 * V / ratio))
    report = validate_plan(plan, scenario)
    if ratio > 1:
        (v,) = report.violations
        assert v.kind == "curvature"
        assert v.amount == pytest.approx(2.0 - 2.0 / ratio, rel=1e-6)
    else:
        assert report.feasible, report.violations
        assert report.max_curvature_ratio["a"] == pytest.approx(ratio, rel=1e-9)


def sharp_tip() -> dict:
    """A Bezier curve symmetric about u = 1/2 that turns back sharply there, its parametric
    speed at 1/2 small (0.06 of what it is at the ends) but not zero: a curvature peak of
    2.7e4 1/m, narrow in u."""
    return entry("a", [(-1.0, 0.0), (0.99, 1.0), (-0.99, 1.0), (1.0, 0.0)],
                 knots=[0, 0, 0, 0, 1, 1, 1, 1])


def oracle_curvature(curve: NURBS.Curve, u: float) -> float:
    _, (dx, dy), (ddx, ddy) = curve.derivatives(u, order=2)
    return abs(dx * ddy - dy * ddx) / math.hypot(dx, dy) ** 3


def test_a_curvature_peak_between_the_dense_samples_is_caught():
    """The tip's peak lies half way between two of the dense check's samples. With the bound
    between the sampled maximum and the true one, a check of samples alone passes the curve;
    the certified bound must not."""
    e = sharp_tip()
    curve = geomdl_of(e)
    grid = np.linspace(0.0, 1.0, DENSE_SAMPLES)
    near = grid[np.abs(grid - 0.5) < 0.01]
    sampled = max(oracle_curvature(curve, float(u)) for u in near)
    coarse = max(oracle_curvature(curve, float(u)) for u in np.linspace(0, 1, 201))
    true = oracle_curvature(curve, 0.5)
    assert sampled < true * (1 - 1e-3) and coarse <= true       # the premise: a missed peak
    limit = 0.5 * (sampled + true)
    plan, scenario = one(e, robot_for(e, omega_max=limit * V))
    report = validate_plan(plan, scenario)
    assert [v.kind for v in report.violations] == ["curvature"]
    assert "between samples" in report.violations[0].message
    # a bound just above the true peak is certified
    plan, scenario = one(e, robot_for(e, omega_max=true * (1 + 1e-3) * V))
    assert validate_plan(plan, scenario).feasible


def test_a_corner_is_caught():
    """A degree-2 curve through a double control point turns 60 deg on the spot there, its
    curvature 0 on both sides; with the turn 1e-4 rad (below the heading tolerance) the path
    is accepted."""
    for turn, expected in ((math.pi / 3, ["curvature"]), (1e-4, [])):
        a, b = np.array([-1.0, 0.0]), np.array([0.0, 0.0])
        c = np.array([math.cos(turn), math.sin(turn)])
        e = entry("a", [a, (a + b) / 2, b, b, (b + c) / 2, c], degree=2, travel_time=2.0 / V)
        assert kinds(*one(e)) == expected, turn


def test_speed():
    """The speed in [v_min, v_max], to rounding (1e-12 m/s)."""
    robot = Robot("a", (-1.0, 0.0, 0.0), (1.0, 0.0, 0.0))
    for speed, expected in ((robot.v_max + 1e-9, ["speed"]), (robot.v_max, []),
                            (robot.v_min - 1e-9, ["speed"]), (robot.v_min, [])):
        e = line("a", (-1.0, 0.0), (1.0, 0.0), speed=speed)
        assert kinds(*one(e, robot)) == expected, speed


def test_travel_time():
    """`travel_time` is length / speed to within 1e-3 of it (+ 1e-6 s)."""
    for factor, expected in ((1 + 1.1e-3, ["timing"]), (1 - 1.1e-3, ["timing"]),
                             (1 + 0.9e-3, []), (1 - 0.9e-3, [])):
        e = line("a", (-1.0, 0.0), (1.0, 0.0))
        e["travel_time"] = 20.0 * factor
        assert kinds(*one(e)) == expected, factor


@pytest.mark.parametrize("robot_a_max, entry_a_max, expected", [
    (0.5, 0.5, []), (0.5, None, ["timing"]), (0.5, 1.0, ["timing"]), (None, 0.5, ["timing"]),
])
def test_an_entry_s_a_max_must_be_its_robot_s(robot_a_max, entry_a_max, expected):
    """The ramps a plan's timing assumes are the robot's, present exactly when it has them
    (the travel time is right for the robot's, so only that rule is broken)."""
    from common.plans.ramp import SpeedProfile
    e = line("a", (-1.0, 0.0), (1.0, 0.0))
    e["travel_time"] = SpeedProfile(2.0, V, robot_a_max).travel_time
    if entry_a_max is not None:
        e["a_max"] = entry_a_max
    assert kinds(*one(e, robot_for(e, a_max=robot_a_max))) == expected


def crossing_pair(departure_b: float) -> tuple[dict, Scenario]:
    """a along y = 0 from x = -1, b along x = 0 from y = -1, both at 0.1 m/s; b leaves late.
    Their distance is smallest, v d / sqrt(2), when a is v d / 2 past the crossing."""
    ea = line("a", (-1.0, 0.0), (1.0, 0.0))
    eb = line("b", (0.0, -1.0), (0.0, 1.0), departure=departure_b)
    return {"robots": [ea, eb]}, world([robot_for(ea), robot_for(eb)])


def test_temporal_separation():
    """The pair at least rho_a + rho_b apart at every instant. The time grid's certificate
    allows for the robots' motion between instants (0.5 mm here): 2 mm inside is accepted."""
    need = 2 * RHO
    threshold = need * math.sqrt(2) / V                      # departure giving exactly `need`
    plan, scenario = crossing_pair(threshold * (1 - 1e-4))
    report = validate_plan(plan, scenario)
    assert [v.kind for v in report.violations] == ["separation"]
    v = report.violations[0]
    assert v.robots == ("a", "b") and v.time == pytest.approx(10.0 + threshold / 2, abs=0.05)
    plan, scenario = crossing_pair(threshold + 0.002 * math.sqrt(2) / V)
    assert validate_plan(plan, scenario).feasible


def test_departures():
    """A robot stands at its start until its departure: b starts 0.2 m beside a's line and
    drives away from it; leaving a little too late it is still in a's way when a passes."""
    ea = line("a", (-1.0, 0.0), (1.0, 0.0))

    def closest(d: float) -> float:          # the motion the plan promises, worked out here
        def gap(t):
            xa = -1.0 + V * min(t, 20.0)
            yb = -0.2 - V * min(max(t - d, 0.0), 1.0 / V)
            return math.hypot(xa, yb)
        return minimize_scalar(gap, bounds=(0.0, 40.0), method="bounded",
                               options={"xatol": 1e-9}).fun

    threshold = brentq(lambda d: closest(d) - 2 * RHO, 0.0, 10.0, xtol=1e-9)
    for d, expected in ((threshold + 0.01, ["separation"]), (threshold - 0.03, [])):
        eb = line("b", (0.0, -0.2), (0.0, -1.0), departure=d)
        plan = {"robots": [ea, eb]}
        assert kinds(plan, world([robot_for(ea), robot_for(eb)])) == expected, d


def test_a_curve_with_non_finite_points_is_named_so():
    """Finite fields can still overflow: w x = 1e306 x 5000 is inf (a control point within the
    10 km the limits allow), and every point NaN. The check names the curve (and judges
    nothing else of it) instead of reporting NaN distances."""
    e = line("a", (-1.0, 0.0), (1.0, 0.0))
    robot = robot_for(e)
    pts = e["control_points"]
    pts[2] = [5000.0, 0.0]
    weights = [1.0, 1.0, 1e306, 1.0, 1.0]
    with np.errstate(over="ignore", invalid="ignore"):
        report = validate_plan({"robots": [dict(e, control_points=pts, weights=weights)]},
                               world([robot]))
    assert [v.kind for v in report.violations] == ["curve"]
    assert "non-finite" in report.violations[0].message


def test_a_curve_that_does_not_move_is_named_so():
    """Every control point the same: the path is a point (length 0, no direction), so the
    check names the curve instead of judging its poses or headings from it."""
    e = line("a", (-1.0, 0.0), (1.0, 0.0))
    robot = robot_for(e)
    still = dict(e, control_points=[[0.3, 0.2]] * len(e["control_points"]))
    report = validate_plan({"robots": [still]}, world([robot]))
    assert [v.kind for v in report.violations] == ["curve"]
    assert "does not move" in report.violations[0].message


def test_a_control_point_beyond_the_reach_is_refused_before_the_check():
    """A control point 100 km outside the workspace (its squares would overflow the
    distances): the check refuses the plan (PlanUncheckable) instead of judging it."""
    from common.plans.validate import PlanUncheckable
    e = line("a", (-1.0, 0.0), (1.0, 0.0))
    robot = robot_for(e)
    pts = e["control_points"]
    pts[2] = [1e5, 0.0]
    with pytest.raises(PlanUncheckable, match=r"robots\[0\]\.control_points.*outside"):
        validate_plan({"robots": [dict(e, control_points=pts)]}, world([robot]))


def test_a_check_beyond_its_clearance_work_is_refused(monkeypatch):
    """Robots x dense samples x obstacle edges beyond `dense_clearance_work` (lowered here
    through MAPP_LIMITS, as a user may): refused before any distance is computed."""
    from common.plans.validate import PlanUncheckable
    e = line("a", (-1.0, 0.0), (1.0, 0.0))
    robot = robot_for(e)
    scenario = world([robot])
    scenario = dataclasses.replace(scenario, obstacles=(((0.0, 0.5), (0.2, 0.5), (0.1, 0.7)),))
    assert validate_plan({"robots": [e]}, scenario).feasible            # within the limit
    monkeypatch.setenv("MAPP_LIMITS", "dense_clearance_work=1000")
    with pytest.raises(PlanUncheckable, match="obstacles: .*obstacle edges.*the limit is"):
        validate_plan({"robots": [e]}, scenario)


def test_a_robot_missing_or_unknown():
    e = line("a", (-1.0, 0.0), (1.0, 0.0))
    other = Robot("b", (0.0, -1.0, math.pi / 2), (0.0, 1.0, math.pi / 2))
    assert kinds({"robots": [e]}, world([robot_for(e), other])) == ["robots"]
    assert kinds({"robots": [e, dict(e, id="c")]}, world([robot_for(e)])) == ["robots"]


# --- against the oracle -------------------------------------------------------------------------
class Oracle:
    """What geomdl and shapely say about one curve."""

    def __init__(self, e: dict, n: int = 2001):
        self.curve = geomdl_of(e)
        self.u = np.linspace(0.0, 1.0, n)
        self.points = np.array(self.curve.evaluate_list(list(self.u)))
        chords = np.hypot(*np.diff(self.points, axis=0).T)
        self.arc = np.concatenate([[0.0], np.cumsum(chords)])
        self.max_gap = float(chords.max())

    def max_curvature(self) -> float:
        """The largest curvature where the curve moves (parametric speed above 1e-4 of its
        mean, as docs/formats.md exempts), refined around the sampled peaks."""
        u = np.linspace(0.0, 1.0, 801)
        d = [self.curve.derivatives(float(x), order=2) for x in u]
        speed = np.array([math.hypot(*di[1]) for di in d])
        kappa = np.array([oracle_curvature(self.curve, float(x)) if s > 0 else 0.0
                          for x, s in zip(u, speed)])
        kappa[speed <= 1e-4 * speed.mean()] = 0.0
        best = float(kappa.max())
        for k in np.argsort(kappa)[-4:]:
            lo, hi = u[max(k - 1, 0)], u[min(k + 1, len(u) - 1)]
            found = minimize_scalar(lambda x: -oracle_curvature(self.curve, x), bounds=(lo, hi),
                                    method="bounded", options={"xatol": 1e-10})
            best = max(best, -found.fun)
        return best

    def clearance(self, workspace: Workspace, obstacles) -> float:
        """The smallest distance from the curve's points to a wall or obstacle (negative
        outside the workspace or inside an obstacle)."""
        pts = shapely.points(self.points)
        arena = box(workspace.xmin, workspace.ymin, workspace.xmax, workspace.ymax)
        walls = np.where(shapely.contains(arena, pts), shapely.distance(arena.exterior, pts),
                         -shapely.distance(arena, pts))
        out = float(walls.min())
        for poly in obstacles:
            shape = Polygon(poly)
            inside = shapely.contains(shape, pts)
            out = min(out, float(np.where(inside, -1.0, shapely.distance(shape, pts)).min()))
        return out

    def position(self, t: np.ndarray, speed: float, departure: float) -> np.ndarray:
        s = np.clip(speed * (t - departure), 0.0, self.arc[-1])
        return np.column_stack([np.interp(s, self.arc, self.points[:, 0]),
                                np.interp(s, self.arc, self.points[:, 1])])


def obstacle_at(oracle: Oracle, target: float, rng) -> list[tuple[float, float]]:
    """A small square `target` from the curve, towards a random side of a random point."""
    p = oracle.points[rng.integers(len(oracle.points))]
    ang = rng.uniform(0, 2 * math.pi)
    direction = np.array([math.cos(ang), math.sin(ang)])
    line_ = LineString(oracle.points)
    d = brentq(lambda d: line_.distance(Polygon(square(*(p + d * direction), 0.05))) - target,
               0.0, 5.0, xtol=1e-9)
    return square(*(p + d * direction), 0.05)


def closest_approach(oa: Oracle, va: float, ob: Oracle, vb: float, departure: float) -> float:
    horizon = max(oa.arc[-1] / va, departure + ob.arc[-1] / vb)
    t = np.arange(0.0, horizon + 0.005, 0.005)
    return float(np.hypot(*(oa.position(t, va, 0.0) - ob.position(t, vb, departure)).T).min())


def departure_for(oa: Oracle, va: float, ob: Oracle, target: float, fallback: float) -> float:
    """A departure of b at which the pair comes `target` close, if one is found."""
    ds = np.linspace(0.0, 40.0, 41)
    miss = [closest_approach(oa, va, ob, V, d) - target for d in ds]
    for k in range(len(ds) - 1):
        if miss[k] * miss[k + 1] < 0:
            return brentq(lambda d: closest_approach(oa, va, ob, V, d) - target, ds[k], ds[k + 1],
                          xtol=1e-6)
    return fallback


@settings(max_examples=15, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2**32 - 1), degree=st.integers(2, 4), extra=st.integers(0, 3),
       curvature_factor=st.floats(0.9, 1.1), margin=st.floats(RHO - 0.02, RHO + 0.05),
       gap=st.floats(-0.005, 0.01), separation_gap=st.floats(-0.005, 0.01),
       speed=st.floats(0.05, 0.1))
def test_the_dense_check_agrees_with_an_independent_oracle(seed, degree, extra, curvature_factor,
                                                           margin, gap, separation_gap, speed):
    """Random curves with their curvature bound, the walls and an obstacle near their peak,
    closest point and clearance, and a second robot on a straight line leaving when the pair
    comes close: every verdict is the oracle's, up to the conservatism the check documents
    (half a sample gap on distances, a few per cent on curvature)."""
    rng = np.random.default_rng(seed)
    n = degree + 1 + extra
    ea = entry("a", rng.uniform(-1, 1, (n, 2)), rng.uniform(0.5, 2.0, n), degree=degree,
               speed=speed)
    oa = Oracle(ea)
    kappa = oa.max_curvature()
    robot_a = robot_for(ea, omega_max=max(kappa, 1e-6) * curvature_factor * speed)
    lo, hi = oa.points.min(axis=0) - margin, oa.points.max(axis=0) + margin
    workspace = Workspace(lo[0], lo[1], hi[0], hi[1])
    obstacles = [obstacle_at(oa, RHO + gap, rng)]
    mid = oa.points[len(oa.points) // 2]                 # b crosses a's curve there
    eb = line("b", (lo[0] + 0.15, mid[1]), (hi[0] - 0.15, mid[1]))
    ob = Oracle(eb)
    eb["departure"] = departure_for(oa, speed, ob, 2 * RHO + separation_gap, rng.uniform(0, 30))
    report = validate_plan({"robots": [ea, eb]},
                           world([robot_a, robot_for(eb)], obstacles, workspace))
    said = {(v.kind, v.robots) for v in report.violations}
    assert not {k for k, _ in said} - {"clearance", "curvature", "separation"}, said
    for who, oracle in (("a", oa), ("b", ob)):
        clear = oracle.clearance(workspace, obstacles)
        rejected = ("clearance", (who,)) in said
        if not rejected:
            assert clear >= RHO - 1e-9, (who, clear)
        if clear >= RHO + oracle.max_gap:
            assert not rejected, (who, clear, report.violations)
    limit = robot_a.omega_max / speed                    # b is straight
    if ("curvature", ("a",)) not in said:
        assert kappa <= limit * (1 + 1e-7), (kappa, limit)
    if kappa <= 0.97 * limit:
        assert ("curvature", ("a",)) not in said, (kappa, limit, report.violations)
    closest = closest_approach(oa, speed, ob, V, eb["departure"])
    rejected = ("separation", ("a", "b")) in said
    if not rejected:
        assert closest >= 2 * RHO - 5e-4, closest       # the oracle's own chords and time grid
    if closest >= 2 * RHO + 0.005:
        assert not rejected, (closest, report.violations)
