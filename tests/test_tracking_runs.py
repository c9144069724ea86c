"""Tracked runs end to end: stopping at the goal, schedule keeping, the simulation's metrics,
speed, and planner-like paths at the curvature limit (common.tracking)."""
from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run without installing the package

from common.tracking.defaults import DEFAULT_KF, DEFAULT_LOOKAHEAD  # noqa: E402
from common.tracking.disturbances import RandomDisturbance, WorstCaseDisturbance  # noqa: E402
from common.tracking.margins import min_speed_for_margin, r_control  # noqa: E402
from common.tracking.path import SampledPath  # noqa: E402
from common.tracking.simulation import simulate  # noqa: E402
from common.tracking.tracker import PathTracker  # noqa: E402
from disturbances import ConstantDisturbance, PathFrameDisturbance  # noqa: E402
from helpers import DU, OMEGA, RADIUS, RC, RHO, TOL, V, circle, line, s_curve  # noqa: E402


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


def test_eight_robots_forty_seconds_all_arrive():
    """Eight robots crossing the middle, simulated for 40 s (how fast: benchmarks, not here)."""
    starts = [(-1.3, -0.7), (-1.3, 0.7), (1.3, 0.7), (1.3, -0.7), (1.3, 0), (-1.3, 0),
              (0, -0.7), (0, 0.7)]
    trs = []
    for i, (x, y) in enumerate(starts):
        u = np.linspace(0, 1, 150)[:, None]
        trs.append(PathTracker(np.array([x, y]) + u * np.array([-2 * x, -2 * y]), V,
                               disturbance=RandomDisturbance(DU, i), name=f"r{i}"))
    ex = simulate(trs, 0.01, 40)
    summary = ex.summary()
    assert ex.poses.shape == (8, 4001, 3)
    assert all(r["arrival_time_s"] is not None for r in summary["robots"])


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
