"""The tracked path and the vector field: nearest point (windowed, compiled), duplicates and
extension, the field's shape, and the unicycle model (common.tracking)."""
from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run without installing the package

from common.tracking.field import vector_field  # noqa: E402
from common.tracking.path import SampledPath  # noqa: E402
from common.tracking.robot import RobotModel, Unicycle  # noqa: E402
from helpers import OMEGA, SIM, V, circle, line  # noqa: E402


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
