"""Robust vector-field tracking (common.tracking, paper section III-C)."""
from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run without installing the package

from common.tracking.defaults import DEFAULT_KF, DEFAULT_LOOKAHEAD  # noqa: E402
from common.tracking.disturbances import RandomDisturbance, WorstCaseDisturbance  # noqa: E402
from common.tracking.field import vector_field  # noqa: E402
from common.tracking.margins import (  # noqa: E402
    check_margin, gain_for_margin, max_safe_disturbance, min_speed_for_margin, r_control)
from common.tracking.path import SampledPath  # noqa: E402
from common.tracking.robot import RobotModel, Unicycle  # noqa: E402
from common.tracking.simulation import simulate  # noqa: E402
from common.tracking.tracker import PathTracker  # noqa: E402
from disturbances import ConstantDisturbance, PathFrameDisturbance  # noqa: E402

V, RADIUS, RHO, OMEGA = 0.1, 0.055, 0.1075, 0.8
SIM = settings(max_examples=15, deadline=None, derandomize=True,
               suppress_health_check=[HealthCheck.too_slow])


def line(x0=0.0, x1=2.0, y=0.0, n=200):
    return np.stack([np.linspace(x0, x1, n), np.full(n, y)], axis=1)


def circle(R, turns=1.0, n_per_turn=800):
    th = np.linspace(0.0, 2 * math.pi * turns, max(int(n_per_turn * turns), 20))
    return np.stack([R * np.sin(th), R * (1 - np.cos(th))], axis=1)  # starts at 0, heading +x


def s_curve():
    """Straight, left arc R=0.2, right arc R=0.3, straight: a planner-like path."""
    a = line(-0.5, 0.0, n=60)[:-1]
    th = np.linspace(0, math.pi / 2, 200)
    b = np.stack([0.2 * np.sin(th), 0.2 * (1 - np.cos(th))], axis=1)
    c0 = b[-1] + np.array([0.3, 0.0])
    th2 = np.linspace(math.pi, math.pi / 2, 300)
    c = np.stack([c0[0] + 0.3 * np.cos(th2), c0[1] + 0.3 * np.sin(th2) - 0.0], axis=1)
    c = c - c[0] + b[-1]
    d = c[-1] + np.stack([np.linspace(0, 0.5, 60), np.zeros(60)], axis=1)
    return np.vstack([a, b[1:], c[1:], d[1:]])


# ---------------------------------------------------------------------------------------------
# margins
# ---------------------------------------------------------------------------------------------
def test_r_control_formula_and_paper_numbers():
    assert r_control(5.0, 0.05, 0.1) == pytest.approx(0.2 * math.tan(math.pi / 4))
    assert math.isinf(r_control(10.0, 0.1, 0.1)) and math.isinf(r_control(10.0, 0.2, 0.1))
    assert r_control(10.0, 0.0, 0.1) == 0.0
    du = max_safe_disturbance(DEFAULT_KF, V, RADIUS, RHO)
    assert du == pytest.approx(0.0308, abs=1e-4)          # 31 % of v with k_f = 10/m
    assert RADIUS + r_control(DEFAULT_KF, du, V) == pytest.approx(RHO)
    assert max_safe_disturbance(5.0, V, RADIUS, RHO) == pytest.approx(0.01634, abs=1e-4)
    assert max_safe_disturbance(10.0, V, 0.2, 0.1) == 0.0


@given(k=st.floats(0.5, 50), v=st.floats(0.02, 0.5), radius=st.floats(0.01, 0.2),
       margin=st.floats(1e-3, 0.3))
def test_margin_helpers_are_consistent(k, v, radius, margin):
    rho = radius + margin
    du = max_safe_disturbance(k, v, radius, rho)
    assert 0 < du < v
    assert radius + r_control(k, du, v) == pytest.approx(rho, rel=1e-9)
    assert check_margin(k, du * (1 - 1e-9), v, radius, rho) is None
    assert check_margin(k, min(du * 1.01, v), v, radius, rho) is not None
    assert r_control(gain_for_margin(du, v, radius, rho), du, v) == pytest.approx(margin, rel=1e-9)
    assert min_speed_for_margin(k, du, radius, rho) == pytest.approx(v, rel=1e-9)


def test_check_margin_refuses_and_says_what_is_safe():
    assert check_margin(10.0, 0.02, V, RADIUS, RHO, robot="blue") is None
    msg = check_margin(10.0, 0.05, V, RADIUS, 0.08, robot="blue")
    assert msg is not None
    safe = max_safe_disturbance(10.0, V, RADIUS, 0.08)
    need = RADIUS + r_control(10.0, 0.05, V)
    for part in ("'blue'", "0.08", f"{need:.4f}", "0.05"):
        assert part in msg, (part, msg)
    said = float(msg.split("up to Du=")[1].split()[0])     # the Du the message calls safe
    assert said == pytest.approx(safe, abs=1e-5) and said <= safe
    assert check_margin(10.0, said, V, RADIUS, 0.08) is None
    k_said = float(msg.split("k_f >= ")[1].split("/m")[0])
    assert check_margin(k_said, 0.05, V, RADIUS, 0.08) is None
    # Du >= v: no tube at all
    assert "no tube" in check_margin(10.0, 0.1, V, RADIUS, RHO)
    # conservative variant covering the body-centre offset d
    assert check_margin(10.0, 0.030, V, RADIUS, RHO) is None
    assert check_margin(10.0, 0.030, V, RADIUS, RHO, lookahead=0.02) is not None
    # body larger than the safety radius: nothing is safe
    assert "no disturbance is safe" in check_margin(10.0, 0.01, V, 0.12, RHO)


# ---------------------------------------------------------------------------------------------
# sampled path and field
# ---------------------------------------------------------------------------------------------
def brute_nearest(pts, p):
    a, b = pts[:-1], pts[1:]
    ab = b - a
    t = np.clip(((p - a) * ab).sum(1) / np.maximum((ab * ab).sum(1), 1e-300), 0, 1)
    c = a + t[:, None] * ab
    return np.hypot(*(c - p).T).min()


@SIM
@given(R=st.floats(0.13, 1.0), off=st.floats(-0.08, 0.08), seed=st.integers(0, 10**6))
def test_windowed_nearest_matches_brute_force_along_a_moving_point(R, off, seed):
    pts = circle(R, turns=0.95)
    path = SampledPath(pts)
    rng = np.random.default_rng(seed)
    hint, prev = 0, None
    for th in np.linspace(0, 2 * math.pi * 0.9, 300):
        r = R - off + rng.uniform(-0.002, 0.002)
        p = np.array([r * math.sin(th), R - r * math.cos(th)])
        nr = path.nearest(p, hint, prev)
        hint, prev = nr.index, nr.distance
        # the local answer is the global one here (point well inside the curvature radius, and
        # the window follows the progression: compare with the nearby part of the path)
        assert nr.distance == pytest.approx(brute_nearest(pts, p), abs=1e-9)
        assert np.hypot(*nr.tangent) == pytest.approx(1.0)
        assert np.dot(nr.tangent, [math.cos(th), math.sin(th)]) > 0.999
        assert np.hypot(*(path.point_at(nr.s) - nr.point)) < 1e-9


def test_nearest_recovers_from_a_jump():
    path = SampledPath(line(0, 5, n=501))
    nr = path.nearest([0.1, 0.0], 0)
    far = path.nearest([4.0, 0.01], nr.index, nr.distance)  # teleported 3.9 m along the path
    assert far.distance == pytest.approx(0.01)
    assert far.s == pytest.approx(4.0)


def test_path_merges_duplicates_and_extends():
    pts = np.vstack([np.zeros((4, 2)), line(0, 1, n=11), np.tile([1.0, 0.0], (4, 1))])
    path = SampledPath(pts)
    assert len(path.points) == 11 and path.length == pytest.approx(1.0)
    ext = path.extended(0.02)
    assert ext.length == pytest.approx(1.02) and np.allclose(ext.goal, [1.02, 0.0])
    deg = SampledPath([[0.3, 0.4]], heading=math.pi / 2)
    assert deg.degenerate and deg.length == 0
    assert np.allclose(deg.nearest([0.3, 0.5]).tangent, [0, 1])


def test_vector_field_shape():
    path = SampledPath(line(0, 2))
    u, hint, D = vector_field(path, [1.0, 0.0], None, k_f=10, v=V)
    assert D == pytest.approx(0) and np.allclose(u, [V, 0])
    u, _, D = vector_field(path, [1.0, 0.05], hint, k_f=10, v=V)
    G = 2 / math.pi * math.atan(10 * 0.05)
    assert np.allclose(u, [V * math.sqrt(1 - G * G), -V * G])
    assert np.hypot(*u) == pytest.approx(V)
    u, _, _ = vector_field(path, [1.0, 50.0], None, k_f=10, v=V)
    assert u[1] < -0.99 * V                                # far away: straight at the path
    u, _, _ = vector_field(path, [2.0, 0.0], None, k_f=10, v=V)
    assert np.allclose(u, 0)                               # at the goal: nothing to do
    u, _, _ = vector_field(path, [2.1, 0.0], None, k_f=10, v=V)
    assert u[0] < 0 and abs(u[1]) < 1e-12                  # past the goal: back to it


# ---------------------------------------------------------------------------------------------
# robot model
# ---------------------------------------------------------------------------------------------
def test_unicycle_exact_integration_and_clipping():
    m = Unicycle(0, 0, 0, omega_max=OMEGA)
    assert isinstance(m, RobotModel)
    for _ in range(1000):  # a full circle of radius v / w in 2 pi / w seconds
        m.apply(0.1, 0.5, 2 * math.pi / 0.5 / 1000, (0.0, 0.0))
    assert np.allclose(m.pose[:2], [0, 0], atol=1e-9)
    m = Unicycle(0, 0, 0, omega_max=OMEGA)
    m.apply(0.0, 100.0, 0.1, (0.01, -0.02))
    assert m.pose[2] == pytest.approx(0.08) and np.allclose(m.pose[:2], [0.001, -0.002])


# ---------------------------------------------------------------------------------------------
# convergence
# ---------------------------------------------------------------------------------------------
@SIM
@given(off=st.floats(-0.4, 0.4), heading=st.floats(-math.pi, math.pi), x0=st.floats(-0.2, 0.3))
def test_converges_to_straight_line_from_offset_start(off, heading, x0):
    tr = PathTracker(line(-1, 4, n=500), V, omega_max=OMEGA, start_pose=(x0, off, heading))
    ex = simulate([tr], 0.01, 25)
    d = ex.dev_ref[0]
    assert d[ex.times >= 18].max() < 1e-3
    assert ex.dev_body[0, ex.times >= 18].max() < 2e-3
    # once close it stays close (no oscillation back out)
    k = int(np.argmax(d < 1e-2))
    assert d[k:].max() < 2e-2 + 1e-9 or d[ex.times >= 18].max() < 1e-3
    assert tr.model.pose[0] > x0 + 1.0                    # and it went down the path


@SIM
@given(R=st.floats(0.15, 1.0), frac=st.floats(-0.5, 0.5), heading=st.floats(-math.pi, math.pi))
def test_converges_to_circle_from_offset_start(R, frac, heading):
    assert R > V / OMEGA
    pts = circle(R, turns=3)
    tr = PathTracker(pts, V, omega_max=OMEGA, start_pose=(0.0, -frac * R, heading))
    ex = simulate([tr], 0.01, 25)
    assert ex.dev_ref[0, ex.times >= 20].max() < 1e-3
    assert ex.dev_body[0, ex.times >= 20].max() < 1e-3 + DEFAULT_LOOKAHEAD ** 2 / (2 * R)
    assert ex.s_actual[0, -1] > 1.0


# ---------------------------------------------------------------------------------------------
# tube under disturbance
# ---------------------------------------------------------------------------------------------
DU = max_safe_disturbance(DEFAULT_KF, V, RADIUS, RHO)
RC = r_control(DEFAULT_KF, DU, V)
TOL = 1e-4


@pytest.mark.parametrize("path", ["line", "circle", "tight", "s"])
def test_worst_case_disturbance_reaches_but_never_leaves_the_tube(path):
    pts = {"line": line(0, 2.5), "circle": circle(0.4), "tight": circle(0.13, turns=0.9),
           "s": s_curve()}[path]
    for sign in (1, -1):  # push to the left / to the right of the path
        dist = WorstCaseDisturbance(DU, side=sign) if sign > 0 else \
            PathFrameDisturbance(outward=DU, side=sign)
        tr = PathTracker(pts, V, omega_max=OMEGA, disturbance=dist, radius=RADIUS)
        ex = simulate([tr], 0.01)
        assert tr.tube_radius == pytest.approx(RHO - RADIUS)
        dmax = ex.max_deviation_ref()[0]
        assert dmax <= RC + TOL
        assert dmax >= 0.9 * RC                              # the bound is tight: test has teeth
        assert ex.max_deviation_body()[0] <= RC + DEFAULT_LOOKAHEAD
        assert not np.isnan(ex.arrival_time[0])              # parks inside the tube at the end


@pytest.mark.parametrize("hold,smooth,mode", [(0.02, False, "circle"), (0.3, False, "circle"),
                                              (1.0, True, "disk"), (0.1, False, "disk")])
def test_random_disturbance_stays_in_tube(hold, smooth, mode):
    for seed, pts in enumerate([s_curve(), circle(0.13, turns=0.9), line(0, 2)]):
        dist = RandomDisturbance(DU, seed, hold=hold, smooth=smooth, mode=mode)
        tr = PathTracker(pts, V, omega_max=OMEGA, disturbance=dist)
        ex = simulate([tr], 0.01)
        assert ex.max_deviation_ref()[0] <= RC + TOL
        assert ex.max_deviation_body()[0] <= RC + DEFAULT_LOOKAHEAD


@SIM
@given(off=st.floats(-0.3, 0.3), heading=st.floats(-math.pi, math.pi), seed=st.integers(0, 999))
def test_tube_is_entered_and_kept_from_an_offset_start(off, heading, seed):
    dist = RandomDisturbance(DU, seed, hold=0.2, mode="circle")
    tr = PathTracker(line(-1, 4, n=500), V, omega_max=OMEGA, disturbance=dist,
                     start_pose=(0.0, off, heading))
    ex = simulate([tr], 0.01, 30)
    d = ex.dev_ref[0]
    # a wrong start heading saturates the turn rate: the reference point is then not a single
    # integrator and may leave the tube; from the last saturated instant on, the theory applies:
    # D never exceeds max(D(t0), r_control), and D enters the tube
    sat = np.flatnonzero(ex.saturated[0])
    k0 = sat[-1] + 1 if len(sat) else 0
    assert ex.times[k0] < 12
    assert d[k0:].max() <= max(d[k0], RC) + TOL
    assert d[ex.times >= 20].max() <= RC + TOL


def test_random_disturbance_is_bounded_and_deterministic():
    a = RandomDisturbance(0.03, 7, hold=0.1, smooth=True)
    b = RandomDisturbance(0.03, 7, hold=0.1, smooth=True)
    ts = np.linspace(0, 20, 2001)
    va = np.array([a.at(t) for t in ts])
    vb = np.array([b.at(t) for t in ts[::-1]])[::-1]        # order of queries does not matter
    assert np.array_equal(va, vb)
    assert np.hypot(*va.T).max() <= 0.03 + 1e-15
    c = RandomDisturbance(0.03, 8, hold=0.1, smooth=True)
    assert not np.array_equal(va, np.array([c.at(t) for t in ts]))
    circ = RandomDisturbance(0.03, 1, mode="circle")
    assert np.allclose(np.hypot(*np.array([circ.at(t) for t in ts]).T), 0.03)


def run_pair(seed):
    trs = [PathTracker(s_curve(), V, disturbance=RandomDisturbance(DU, seed), name="a"),
           PathTracker(line(-0.5, 1.5, y=0.6), V, disturbance=RandomDisturbance(DU, seed + 1),
                       name="b")]
    return simulate(trs, 0.01, 25)


def test_determinism_with_a_seed():
    e1, e2, e3 = run_pair(3), run_pair(3), run_pair(4)
    assert np.array_equal(e1.poses, e2.poses) and e1.summary() == e2.summary()
    assert not np.array_equal(e1.poses, e3.poses)


# ---------------------------------------------------------------------------------------------
# goal, schedule, metrics
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("pts", [line(0, 1.5), s_curve(), circle(0.3, turns=0.75)])
def test_robot_stops_at_goal(pts):
    tr = PathTracker(pts, V, omega_max=OMEGA)
    ex = simulate([tr], 0.01)
    goal = pts[-1]
    at = ex.arrival_time[0]
    assert abs(at - ex.planned_time[0]) < 0.3            # on time (braking costs l_brake / v)
    after = ex.times >= at
    xy = ex.poses[0, after, :2]
    assert np.hypot(*(xy - goal).T).max() < 0.006         # centre at the goal (goal_tol + eps)
    assert np.ptp(ex.poses[0, after], axis=0).max() == 0  # and not moving any more
    t_end = SampledPath(pts).end_tangent
    assert abs(math.remainder(ex.poses[0, -1, 2] - math.atan2(t_end[1], t_end[0]), 2 * math.pi)) \
        < 0.05                                            # heading as planned
    assert ex.max_deviation_ref()[0] < 0.003
    assert ex.timing_drift[0] < 0.03


def test_clustered_end_samples_like_uniform_knot_nurbs():
    # samples bunched at both ends (all derivatives vanish there), plus exact duplicates
    u = np.linspace(0, 1, 150)
    s = 2.0 * (3 * u ** 2 - 2 * u ** 3) ** 2 * (1 - (1 - u) ** 4)
    pts = np.stack([s, 0.2 * np.sin(s * 1.5)], axis=1)
    pts = np.vstack([pts[:1], pts[:1], pts, pts[-1:]])
    tr = PathTracker(pts, V, omega_max=OMEGA, disturbance=RandomDisturbance(DU, 0))
    ex = simulate([tr], 0.01)
    assert ex.max_deviation_ref()[0] <= RC + TOL
    assert not np.isnan(ex.arrival_time[0])
    assert np.hypot(*(ex.poses[0, -1, :2] - pts[-1])) < RC + 0.01


def test_schedule_keeping_fixes_timing_drift():
    pts = np.vstack([line(-1.5, 0, n=300)[:-1], circle(0.5, turns=0.5, n_per_turn=1200)])
    for along in (0.02, -0.02):  # pushed forward (arrives early) / held back (arrives late)
        dist = PathFrameDisturbance(along=along)
        plain = simulate([PathTracker(pts, V, disturbance=dist)], 0.01, 45)
        kept = simulate([PathTracker(pts, V, disturbance=dist, schedule_keeping=True,
                                     v_min=0.05, v_max=0.13)], 0.01, 45)
        err_plain = abs(plain.arrival_error[0])
        err_kept = abs(kept.arrival_error[0])
        assert err_plain > 4.0                             # a user would notice: seconds off
        assert err_kept < 0.5 * err_plain and err_kept < 0.5
        assert kept.timing_drift[0] < 0.25 * plain.timing_drift[0]
        assert kept.max_deviation_ref()[0] < 1e-3
        assert kept.v_now[0].min() >= 0.05 - 1e-12 and kept.v_now[0].max() <= 0.13 + 1e-12


def test_schedule_keeping_speed_limits_and_wider_tube():
    tr = PathTracker(line(), V, disturbance=RandomDisturbance(0.02, 0), schedule_keeping=True,
                     safety_radius=RHO, radius=RADIUS)
    assert tr.v_max == V
    assert tr.v_min == pytest.approx(max(0.5 * V, min_speed_for_margin(DEFAULT_KF, 0.02,
                                                                       RADIUS, RHO)))
    assert RADIUS + tr.tube_radius <= RHO + 1e-12          # tube at v_min still fits rho
    assert tr.tube_radius > r_control(DEFAULT_KF, 0.02, V)  # slower -> wider tube


def test_simulation_metrics_separation_and_collisions():
    # head-on on the same line: they must collide in the middle
    a = PathTracker(line(-1, 1), V, name="a")
    b = PathTracker(line(1, -1), V, name="b")
    c = PathTracker(line(-1, 1, y=0.5), V, name="c")      # parallel, 0.5 m away from a
    ex = simulate([a, b, c], 0.01, 25)
    assert ex.min_separation < 0.01 and set(ex.min_separation_pair) == {0, 1}
    assert ex.min_separation_time == pytest.approx(10.0, abs=0.3)
    ev = ex.collisions
    assert len(ev) == 1 and ev[0]["robots"] == ("a", "b")
    assert ev[0]["t_start"] < 10 < ev[0]["t_end"] and ex.collision_instants == ev[0]["instants"]
    s = ex.summary()
    assert s["collisions"] == 1 and {r["id"] for r in s["robots"]} == {"a", "b", "c"}
    for r in s["robots"]:
        assert set(r) >= {"max_tube_deviation_m", "arrival_time_s", "planned_time_s"}
    ex2 = simulate([PathTracker(line(-1, 1), V), PathTracker(line(-1, 1, y=0.5), V)], 0.01, 25)
    assert ex2.collisions == [] and ex2.min_separation == pytest.approx(0.5, abs=1e-6)


def test_constant_disturbance_and_single_robot_metrics():
    ex = simulate([PathTracker(line(), V, disturbance=ConstantDisturbance((0.0, 0.01)))], 0.01)
    assert ex.min_separation == math.inf and ex.collisions == []
    assert ex.max_deviation_ref()[0] <= r_control(DEFAULT_KF, 0.01, V) + TOL


def test_degenerate_path_parks_immediately():
    tr = PathTracker(np.array([[0.2, 0.3]]), V)
    ex = simulate([tr], 0.01, 2)
    assert ex.arrival_time[0] == 0.0 and np.allclose(ex.poses[0, -1, :2], [0.2, 0.3])


def test_eight_robots_forty_seconds_is_fast():
    starts = [(-1.3, -0.7), (-1.3, 0.7), (1.3, 0.7), (1.3, -0.7), (1.3, 0), (-1.3, 0),
              (0, -0.7), (0, 0.7)]
    trs = []
    for i, (x, y) in enumerate(starts):
        u = np.linspace(0, 1, 150)[:, None]
        trs.append(PathTracker(np.array([x, y]) + u * np.array([-2 * x, -2 * y]), V,
                               disturbance=RandomDisturbance(DU, i), name=f"r{i}"))
    t0 = time.perf_counter()
    ex = simulate(trs, 0.01, 40)
    ex.summary()
    assert time.perf_counter() - t0 < 3.0
    assert ex.poses.shape == (8, 4001, 3)


def planner_like_paths(n, seed=0, max_curvature=OMEGA / V):
    """Uniform-knot cubic B-splines with (k+1)-fold end points and collinear heading points (paper
    eq. 3-5, unit weights), random free points, kept only if curvature <= omega_max / v."""
    from scipy.interpolate import BSpline
    k, lam = 3, 2 * RADIUS
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        st_, gl = rng.uniform([-1.3, -0.7, 0], [1.3, 0.7, 0], (2, 3))
        heading = math.atan2(*(gl[1::-1] - st_[1::-1]))     # roughly towards the goal
        st_[2], gl[2] = heading + rng.uniform(-1, 1, 2)
        cs = np.array([np.cos(st_[2]), np.sin(st_[2])])
        cg = np.array([np.cos(gl[2]), np.sin(gl[2])])
        s0, g0 = st_[:2], gl[:2]
        free = [s0 + (g0 - s0) * f + rng.normal(0, 0.2, 2) for f in (0.2, 0.4, 0.6, 0.8)]
        P = np.array([s0] * (k + 1) + [s0 + 2 / 3 * lam * cs, s0 + lam * cs] + free
                     + [g0 - lam * cg, g0 - 2 / 3 * lam * cg] + [g0] * (k + 1))
        knots = np.arange(len(P) + k + 1) / (len(P) + k)
        u = np.linspace(knots[k + 1], knots[-k - 2], 1000)
        spl = BSpline(knots, P, k)
        c, d1, d2 = spl(u), spl(u, 1), spl(u, 2)
        sp = np.hypot(*d1.T)
        kap = np.abs(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]) / np.maximum(sp, 1e-12) ** 3
        kap[sp < 1e-4 * sp.mean()] = 0
        if 0.75 * max_curvature <= kap.max() <= max_curvature and np.hypot(*(g0 - s0)) > 0.5:
            out.append(c)
    return out


def test_planner_like_paths_at_the_curvature_limit():
    for i, pts in enumerate(planner_like_paths(4)):
        plain = simulate([PathTracker(pts, V, omega_max=OMEGA)], 0.01)
        assert plain.max_deviation_ref()[0] < 1e-3
        assert abs(plain.arrival_error[0]) < 0.3
        for dist in (WorstCaseDisturbance(DU), RandomDisturbance(DU, i, hold=0.1, mode="circle")):
            ex = simulate([PathTracker(pts, V, omega_max=OMEGA, disturbance=dist)], 0.01)
            assert ex.max_deviation_ref()[0] <= RC + TOL
            assert ex.max_deviation_body()[0] <= RC + DEFAULT_LOOKAHEAD
            assert not np.isnan(ex.arrival_time[0])


def python_descent(path, px, py, i, w):
    """The scalar loop the compiled descent replaced, written out in plain Python."""
    def seg(j):
        x0, y0, dx, dy = path._x[j], path._y[j], path._dx[j], path._dy[j]
        l2 = float(path._len2[j])
        f = 0.0 if l2 <= 0.0 else min(max(((px - x0) * dx + (py - y0) * dy) / l2, 0.0), 1.0)
        ex, ey = x0 + f * dx - px, y0 + f * dy - py
        return f, ex * ex + ey * ey
    f, d2 = seg(i)
    while True:
        best = (i, f, d2)
        for j in range(max(0, i - w), min(path.nseg, i + w + 1)):
            fj, dj = seg(j)
            if j != i and dj < best[2] - 1e-18:
                best = (j, fj, dj)
        if best[0] == i:
            return i, f, d2
        i, f, d2 = best


@SIM
@given(seed=st.integers(0, 10**6), n=st.integers(2, 400), window=st.integers(1, 6))
def test_compiled_descent_is_bit_identical_to_the_python_loop(seed, n, window):
    from common.tracking.nearest_segment import descend
    rng = np.random.default_rng(seed)
    pts = np.cumsum(rng.normal(0.0, rng.uniform(1e-4, 0.2), (n, 2)), axis=0)
    pts[rng.random(n) < 0.05] = pts[0]        # repeated points: zero-length segments
    path = SampledPath(pts, min_spacing=0.0)
    for _ in range(20):
        px, py = pts[rng.integers(n)] + rng.normal(0.0, 0.3, 2)
        start = int(rng.integers(path.nseg))
        got = descend(path._xa, path._ya, path._dxa, path._dya, path._len2, px, py, start, window)
        assert (int(got[0]), float(got[1]), float(got[2])) == \
            python_descent(path, float(px), float(py), start, window)
