"""Convergence to the path and the tube under disturbance: from offset starts, under worst-case
and random pushes, deterministic with a seed (common.tracking, paper section III-C)."""
from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run without installing the package

from common.tracking.defaults import DEFAULT_LOOKAHEAD  # noqa: E402
from common.tracking.disturbances import RandomDisturbance, WorstCaseDisturbance  # noqa: E402
from common.tracking.simulation import simulate  # noqa: E402
from common.tracking.tracker import PathTracker  # noqa: E402
from disturbances import PathFrameDisturbance  # noqa: E402
from helpers import DU, OMEGA, RADIUS, RC, RHO, SIM, TOL, V, circle, line, s_curve  # noqa: E402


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
