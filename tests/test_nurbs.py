"""NURBS evaluation against geomdl, and the pose properties of the path encoding (eq. 2-5)."""
import numpy as np
from geomdl import NURBS
from hypothesis import given, settings, strategies as st

from common.curves.encoding import PathEncoding
from common.world.model import PlannerConfig, Robot
from common.curves.nurbs import NurbsBasis, knot_vector, uniform_knots, valid_domain


def geomdl_curve(points, weights, degree, knots=None):
    curve = NURBS.Curve()
    curve.degree = degree
    curve.ctrlptsw = [[x * w, y * w, w] for (x, y), w in zip(points, weights)]
    curve.knotvector = list(uniform_knots(len(points), degree) if knots is None else knots)
    return curve


@settings(max_examples=25, deadline=None)
@given(degree=st.integers(2, 5), n_extra=st.integers(0, 6), seed=st.integers(0, 2**31),
       clamped=st.booleans())
def test_batched_evaluation_matches_geomdl(degree, n_extra, seed, clamped):
    rng = np.random.default_rng(seed)
    n_control = degree + 1 + n_extra
    pop = 3
    points = rng.uniform(-1, 1, (pop, n_control, 2))
    weights = rng.uniform(0.2, 5.0, (pop, n_control))
    knots = knot_vector(n_control, degree, clamped)
    lo, hi = valid_domain(knots, degree)
    params = np.linspace(lo, hi, 17)
    cs = NurbsBasis(n_control, degree, params, knots=knots).evaluate(points, weights)
    for p in range(pop):
        ref = geomdl_curve(points[p], weights[p], degree, knots)
        for j, s in enumerate(params):
            d = ref.derivatives(float(s), order=2)
            np.testing.assert_allclose(cs.points[p, j], d[0], atol=1e-9)
            np.testing.assert_allclose(cs.d1[p, j], d[1], atol=1e-9 * max(1, np.abs(d[1]).max()))
            np.testing.assert_allclose(cs.d2[p, j], d[2], atol=1e-9 * max(1, np.abs(d[2]).max()))


def test_curvature_matches_geomdl_derivatives():
    r = 0.7
    points = np.array([[[r, 0.0], [r, r], [0.0, r]]])
    weights = np.array([[1.0, np.sqrt(0.5), 1.0]])
    cs = NurbsBasis(3, 2, np.linspace(0.5, 0.5 + 1e-12, 1)).evaluate(points, weights)
    knots = uniform_knots(3, 2)
    assert len(knots) == 6
    ref = geomdl_curve(points[0], weights[0], 2)
    d = ref.derivatives(0.5, order=2)
    k_ref = abs(d[1][0] * d[2][1] - d[1][1] * d[2][0]) / np.hypot(*d[1]) ** 3
    np.testing.assert_allclose(cs.curvature()[0, 0], k_ref, rtol=1e-9)


heading = st.floats(-np.pi, np.pi)
coord = st.floats(-1.5, 1.5)


@settings(max_examples=40, deadline=None)
@given(sx=coord, sy=coord, sh=heading, gx=coord, gy=coord, gh=heading,
       degree=st.integers(2, 5), free=st.integers(1, 6), seed=st.integers(0, 2**31),
       clamped=st.booleans())
def test_start_and_goal_poses_are_reached_exactly(sx, sy, sh, gx, gy, gh, degree, free, seed,
                                                  clamped):
    robot = Robot("r", (sx, sy, sh), (gx, gy, gh))
    enc = PathEncoding(robot, PlannerConfig(degree=degree, free_points=free,
                                            clamped_knots=clamped))
    rng = np.random.default_rng(seed)
    x = enc.lower + rng.random((4, enc.dimension)) * (enc.upper - enc.lower)
    points, weights, _ = enc.decode(x, enc.straight_reference())
    knots = enc.knots
    lo, hi = valid_domain(knots, degree)
    basis = NurbsBasis(enc.n_control, degree, np.linspace(lo, hi, 400), knots=knots)
    cs = basis.evaluate(points, weights)
    np.testing.assert_allclose(cs.points[:, 0], np.broadcast_to([sx, sy], (4, 2)), atol=1e-12)
    np.testing.assert_allclose(cs.points[:, -1], np.broadcast_to([gx, gy], (4, 2)), atol=1e-12)
    # Headings: the first and last motion go along the start and goal headings (clamped: at
    # the poses themselves; uniform: inside the first and last moving spans).
    if clamped:
        a, b = lo, hi
    else:
        a = knots[degree + 1] + 0.5 * (knots[degree + 2] - knots[degree + 1])
        b = knots[-degree - 2] - 0.5 * (knots[-degree - 2] - knots[-degree - 3])
    tan = NurbsBasis(enc.n_control, degree, np.array([a, b]), knots=knots).evaluate(
        points, weights).d1
    for t, h in ((tan[:, 0], sh), (tan[:, 1], gh)):
        unit = t / np.linalg.norm(t, axis=1, keepdims=True)
        np.testing.assert_allclose(unit, np.broadcast_to([np.cos(h), np.sin(h)], (4, 2)), atol=1e-9)


def test_clamped_ends_move_from_the_first_sample():
    robot = Robot("r", (-1.0, 0.0, 0.3), (1.0, 0.5, -0.2))
    enc = PathEncoding(robot, PlannerConfig())
    assert enc.pose_copies == 1 and enc.n_control == 6 + enc.n_free
    basis = NurbsBasis.over_moving_domain(enc.n_control, enc.degree, 150, clamped=True)
    ref = enc.straight_reference()
    cs = basis.evaluate(ref.control_points[None], ref.weights[None])
    assert np.all(cs.speed > 0.1 * cs.speed.mean())      # no stationary spans to waste samples
    np.testing.assert_allclose(cs.points[0, [0, -1]], [[-1.0, 0.0], [1.0, 0.5]], atol=1e-12)


def test_stationary_end_spans_give_no_nan_or_spurious_curvature():
    robot = Robot("r", (-1.0, 0.0, 0.3), (1.0, 0.5, -0.2))
    enc = PathEncoding(robot, PlannerConfig(clamped_knots=False))
    knots = uniform_knots(enc.n_control, enc.degree)
    lo, hi = valid_domain(knots, enc.degree)
    ref = enc.straight_reference()
    params = np.linspace(lo, hi, 2001)  # includes the stationary first and last spans
    cs = NurbsBasis(enc.n_control, enc.degree, params).evaluate(ref.control_points[None],
                                                                ref.weights[None])
    kappa = cs.curvature()
    assert np.all(np.isfinite(kappa)) and np.all(np.isfinite(cs.points))
    # The straight reference has zero curvature on its first and last moving spans.
    straight = (params <= knots[enc.degree + 3]) | (params >= knots[-enc.degree - 4])
    assert kappa[0, straight].max() < 1e-6
    assert np.all(cs.speed[0, params <= knots[enc.degree + 1]] < 1e-12)
