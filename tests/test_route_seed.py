"""Route seeds: fitting free points to a route, turning arcs at the route's ends, seed speeds."""
import numpy as np
from hypothesis import given, settings, strategies as st

from common.planner.problem import RobotProblem
from common.planner.scenario_geometry import ScenarioGeometry
from common.planner.seeding.route_seed import least_squares_free_points
from common.world.scenario import load_scenario, scenario_from_dict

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


@settings(max_examples=25, deadline=None)
@given(st.floats(-1.2, -0.4), st.floats(-0.7, 0.7), st.floats(0.4, 1.2), st.floats(-0.7, 0.7))
def test_least_squares_puts_a_straight_route_on_its_line(x0, y0, x1, y1):
    """Poses heading along the chord and a straight route between the inner orientation
    points: the fitted curve lies on that line (to 1 mm), wherever the poses are. (Poses
    facing the pillar close by would get turning ends, which are not on the line.)"""
    heading = float(np.arctan2(y1 - y0, x1 - x0))
    sc = _scenario((x0, y0, heading), (x1, y1, heading)).with_planner(turning_ends=False)
    geo = ScenarioGeometry(sc)
    enc = geo.encodings[0]
    a, b = enc.fixed_points[enc.inner_start], enc.fixed_points[enc.inner_goal]
    route = a + np.linspace(0.0, 1.0, 50)[:, None] * (b - a)
    fitted = least_squares_free_points(enc, geo.basis, route)
    points = enc.fixed_points.copy()
    points[enc.free_slice] = fitted
    got = geo.basis.evaluate(points[None], np.ones((1, enc.n_control))).points[0]
    u = np.array([np.cos(heading), np.sin(heading)])
    off_line = np.abs((got - a) @ np.array([-u[1], u[0]]))
    assert off_line.max() < 1e-3


def test_a_robot_facing_away_from_its_route_turns_first():
    """Start facing the near wall, goal behind it: the route begins with a turning arc, clear
    of the wall, that ends heading away from the wall; facing the goal, no arc. (Without
    turning ends, which would turn the first quarter before the route begins.)"""
    facing_wall = _scenario((-1.3, 0.0, np.pi), (1.3, 0.0, 0.0)).with_planner(turning_ends=False)
    geo = ScenarioGeometry(facing_wall)
    route = _routes(geo)[0]
    enc = geo.encodings[0]
    a = enc.fixed_points[enc.inner_start]
    assert np.allclose(route[0], a)
    first = route[:40]
    assert geo.field.clearance(first).min() >= facing_wall.robots[0].safety_radius
    d = np.diff(first, axis=0)
    heading = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
    assert abs(heading[-1] - heading[0]) > np.pi / 2    # it turned round

    facing_goal = _scenario((-1.3, 0.0, 0.0), (1.3, 0.0, 0.0))
    geo = ScenarioGeometry(facing_goal)
    route = _routes(geo)[0]
    a = geo.encodings[0].fixed_points[geo.encodings[0].inner_start]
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
