"""Vectorised clearance against shapely's exact distances."""
import numpy as np
from hypothesis import given, settings, strategies as st
from shapely.geometry import Point, Polygon, box

from common.world.obstacle_field import ObstacleField
from common.world.model import Workspace

WS = Workspace(-1.6, -1.0, 1.6, 1.0)
SCENARIO3 = [
    [(-1.16, 0.13), (-0.87, 0.03), (-1.28, -0.39), (-1.41, -0.26)],
    [(-0.58, -0.14), (-0.98, -0.37), (-0.85, -0.62)],
    [(0.59, 0.09), (0.93, -0.46), (0.75, -0.43), (0.40, -0.17)],
]


def shapely_clearance(points, polygons):
    walls = box(WS.xmin, WS.ymin, WS.xmax, WS.ymax).exterior
    out = []
    for x, y in points:
        p = Point(x, y)
        d_wall = walls.distance(p) * (1 if box(WS.xmin, WS.ymin, WS.xmax, WS.ymax).contains(p) else -1)
        d_obs = min((-poly.exterior.distance(p) if poly.contains(p) else poly.distance(p))
                    for poly in polygons) if polygons else np.inf
        out.append(min(d_wall, d_obs))
    return np.array(out)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31), n_poly=st.integers(0, 3))
def test_signed_clearance_matches_shapely(seed, n_poly):
    rng = np.random.default_rng(seed)
    polys = SCENARIO3[:n_poly]
    pts = rng.uniform([-1.7, -1.1], [1.7, 1.1], (200, 2))
    ours = ObstacleField(WS, tuple(tuple(p) for p in polys)).clearance(pts)
    ref = shapely_clearance(pts, [Polygon(p) for p in polys])
    np.testing.assert_allclose(ours, ref, atol=1e-12)


def test_random_star_polygons_match_shapely():
    rng = np.random.default_rng(7)
    for _ in range(10):
        angles = np.sort(rng.uniform(0, 2 * np.pi, 9))
        radii = rng.uniform(0.1, 0.5, 9)
        poly = [(0.2 + r * np.cos(a), -0.1 + r * np.sin(a)) for a, r in zip(angles, radii)]
        pts = rng.uniform(-0.6, 0.8, (300, 2))
        ours = ObstacleField(WS, (tuple(poly),)).clearance(pts)
        np.testing.assert_allclose(ours, shapely_clearance(pts, [Polygon(poly)]), atol=1e-12)


def test_batched_shape_is_preserved():
    field = ObstacleField(WS, (tuple(SCENARIO3[0]),))
    pts = np.zeros((4, 5, 2))
    assert field.clearance(pts).shape == (4, 5)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31), n_poly=st.integers(0, 3), need=st.floats(0.0, 0.3))
def test_grid_shortfall_equals_the_exact_one(seed, n_poly, need):
    """The grid only skips points it proves clear: the result equals the exact computation."""
    rng = np.random.default_rng(seed)
    field = ObstacleField(WS, tuple(tuple(p) for p in SCENARIO3[:n_poly]))
    pts = rng.uniform([-1.7, -1.1], [1.7, 1.1], (40, 25, 2))
    needed = np.full(pts.shape[:-1], need) + rng.uniform(0, 0.02, pts.shape[:-1])
    exact = np.maximum(0.0, needed - field.clearance(pts))
    np.testing.assert_array_equal(field.shortfall(pts, needed), exact)


def test_grid_error_bound_holds_against_shapely():
    field = ObstacleField(WS, tuple(tuple(p) for p in SCENARIO3))
    rng = np.random.default_rng(3)
    pts = rng.uniform([-1.6, -1.0], [1.6, 1.0], (3000, 2))
    approx, known = field._interpolate(pts)
    exact = shapely_clearance(pts, [Polygon(p) for p in SCENARIO3])
    assert known.all()
    assert np.abs(approx - exact).max() <= field.grid_error
