"""Route seeds: fitting free points to a route, turning arcs at the route's ends, seed speeds."""
import numpy as np
from hypothesis import given, settings, strategies as st

from common.problem import RobotProblem, ScenarioGeometry
from common.route_seed import least_squares_free_points
from common.scenario import load_scenario, scenario_from_dict

ROOM = {"xmin": -1.6, "ymin": -1.0, "xmax": 1.6, "ymax": 1.0}
PILLAR = [{"polygon": [[-0.1, -0.3], [0.1, -0.3], [0.1, 0.3], [-0.1, 0.3]]}]


def _scenario(start, goal, free_points=4):
    doc = {"workspace": ROOM, "obstacles": PILLAR,
           "robots": [{"id": "a", "start": list(start), "goal": list(goal)}]}
    return scenario_from_dict(doc).with_planner(free_points=free_points)


def _routes(geo, index=0):
    """The grid routes `guide` fits its seeds to (recorded as they are found)."""
    found = []
    original = geo._grid_route

    def record(*args, **kwargs):
        out = original(*args, **kwargs)
        if out is not None:
            found.append(out[0])
        return out

    geo._grid_route = record
    geo.guide(index)
    return found


def _curve_gap(geo, enc, free, route):
    points = enc.fixed_points.copy()
    points[enc.free_slice] = free
    got = geo.basis.evaluate(points[None], np.ones((1, enc.n_control))).points[0]
    return np.min(np.hypot(*(got[:, None, :] - route[None, :, :]).transpose(2, 0, 1)), axis=1)


@settings(max_examples=20, deadline=None)
@given(st.lists(st.floats(-0.4, 0.4), min_size=8, max_size=8))
def test_least_squares_follows_a_route_the_curve_can_follow(offsets):
    """A route that is itself a curve of the encoding (unit weights, any free points) is fitted
    back to within 7 cm given 30 rounds of re-matching samples to the route. Not exact: the
    re-matching by arc length converges slowly (the seeds use 3 rounds, as the first start of
    the BFGS fit, which does the rest)."""
    sc = _scenario((-1.2, -0.6, 0.3), (1.2, 0.6, -0.2))
    geo = ScenarioGeometry(sc)
    enc = geo.encodings[0]
    free = enc.straight_reference().control_points[enc.free_slice] + np.reshape(offsets, (4, 2))
    points = enc.fixed_points.copy()
    points[enc.free_slice] = free
    route = geo.fine.evaluate(points[None], np.ones((1, enc.n_control))).points[0]
    fitted = least_squares_free_points(enc, geo.basis, route, rounds=30)
    assert _curve_gap(geo, enc, fitted, route).max() < 0.07


def test_a_robot_facing_away_from_its_route_turns_first():
    """Start facing the near wall, goal behind it: the route begins with a turning arc, clear
    of the wall, that ends heading away from the wall; facing the goal, no arc."""
    facing_wall = _scenario((-1.3, 0.0, np.pi), (1.3, 0.0, 0.0))
    geo = ScenarioGeometry(facing_wall)
    route = _routes(geo)[0]
    enc = geo.encodings[0]
    a = enc.fixed_points[enc.degree + 2]
    assert np.allclose(route[0], a)
    first = route[:40]
    assert geo.field.clearance(first).min() >= facing_wall.robots[0].safety_radius
    d = np.diff(first, axis=0)
    heading = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
    assert abs(heading[-1] - heading[0]) > np.pi / 2    # it turned round

    facing_goal = _scenario((-1.3, 0.0, 0.0), (1.3, 0.0, 0.0))
    geo = ScenarioGeometry(facing_goal)
    route = _routes(geo)[0]
    a = geo.encodings[0].fixed_points[geo.encodings[0].degree + 2]
    ahead = route[min(10, len(route) - 1)] - route[0]
    assert np.allclose(route[0], a) and ahead[0] > 0         # straight on, no arc


def test_seed_speeds_keep_the_curvature_bound():
    """A seed's speed is within the robot's range, and above v_min its curve keeps the
    curvature bound at that speed (scenario 3 and a robot that must turn round)."""
    for sc in (load_scenario("scenario3"), _scenario((-1.3, 0.0, np.pi), (1.3, 0.0, 0.0))):
        geo = ScenarioGeometry(sc)
        for i, robot in enumerate(sc.robots):
            enc = geo.encodings[i]
            ref = enc.straight_reference()
            problem = RobotProblem(geo, i, ref, {})
            for (free, weights), v in zip(geo.guide(i), geo.seed_speeds(i)):
                assert robot.v_min <= v <= robot.v_max
                if v == robot.v_min:
                    continue
                x = enc.encode_at_reference(ref)
                x[: 2 * enc.n_free] = (free - ref.control_points[enc.free_slice]).ravel()
                x[2 * enc.n_free: 3 * enc.n_free] = weights
                x[-1] = v
                assert problem.evaluate(x[None]).curvature[0] == 0.0, (sc.name, i, v)
