"""Planning-quality regression: small budgets must still give validated plans, deterministically.

Full-budget numbers (paper budget, seeds 1..5) are in docs/quality.md; these runs are a reduced
budget so the file stays well under a minute.
"""
from __future__ import annotations

import numpy as np
import pytest

from common.planner.coevolution import Coevolution, InProcessPool, run_coevolution
from common.plans.plan import make_plan
from common.planner.problem import RobotProblem, evaluate_solution
from common.planner.scenario_geometry import ScenarioGeometry, geometry_of
from common.world.scenario import load_scenario
from common.plans.validate import validate_plan


def _plan(name: str, seed: int, **planner):
    sc = load_scenario(name).with_planner(seed=seed, **planner)
    co = run_coevolution(Coevolution(sc), InProcessPool(sc))
    curves = [s.curve for s in co.shared]
    lengths = [float(e.length[0]) for e in evaluate_solution(co.geometry, curves)]
    plan = make_plan(sc, curves, lengths, seed=seed, feasible=co.feasible, cost=co.cost,
                     violation=co.violation)
    return sc, co, plan, lengths


@pytest.mark.parametrize("name, planner", [
    ("scenario1-2", dict(epochs=4, evaluations=400)),
    ("scenario2", dict(epochs=10, evaluations=600)),
])
def test_reduced_budget_is_feasible_and_validates(name, planner):
    sc, co, plan, lengths = _plan(name, 1, **planner)
    assert co.feasible, co.history[-1]
    report = validate_plan(plan, sc)
    assert report.feasible, [v.message for v in report.violations]


def test_scenario1_2_length_close_to_straight():
    _, co, _, lengths = _plan("scenario1-2", 1, epochs=4, evaluations=400)
    # straight-line sum 590.6 cm, paper 602.49 cm at the full budget
    assert co.feasible and 100 * sum(lengths) < 615.0


def test_same_seed_same_plan():
    a = _plan("scenario1-2", 3, epochs=2, evaluations=300)[1]
    b = _plan("scenario1-2", 3, epochs=2, evaluations=300)[1]
    for sa, sb in zip(a.shared, b.shared):
        assert sa.version == sb.version
        np.testing.assert_array_equal(sa.curve.control_points, sb.curve.control_points)
        np.testing.assert_array_equal(sa.curve.weights, sb.curve.weights)
        assert sa.curve.speed == sb.curve.speed
    assert [h.accepted for h in a.history] == [h.accepted for h in b.history]


def test_curvature_peak_between_samples_is_caught():
    """A peak between the planner's 150 samples (all of them within the bound with its margin,
    the curve 6 % over it between two) still counts as a violation: the refinement around
    near-critical samples finds it. The decision vector was found by a random search for one."""
    sc = load_scenario("scenario1-2")
    geo = geometry_of(sc)
    enc = geo.encodings[0]
    ref = enc.straight_reference()
    x = np.array([-0.43, -0.24, 0.12, 0.18, 0.35, -0.06, -0.13, 0.49, 0.33, 4.14, 4.27, 1.76,
                  0.06, 43.31])
    curve = enc.curve(x, ref)
    kmax = (1 - sc.planner.curvature_margin) * sc.robots[0].omega_max / curve.speed
    sampled = geo.basis.evaluate(curve.control_points[None], curve.weights[None]).curvature()[0]
    dense = geo.fine.evaluate(curve.control_points[None], curve.weights[None]).curvature()[0]
    assert len(sampled) == 150 and sampled.max() < 0.99 * kmax < 1.02 * kmax < dense.max()
    ev = RobotProblem(geo, 0, ref, {}).evaluate(x[None])
    assert ev.curvature[0] > 0


def test_scenario3_route_seeds_clear_obstacles():
    """Every robot of scenario 3 gets a route seed whose curve is obstacle- and curvature-
    feasible at v_max (r2/r4 had none before, and ended in a passage narrower than 2 rho)."""
    sc = load_scenario("scenario3")
    geo = geometry_of(sc)
    for i, enc in enumerate(geo.encodings):
        seeds = geo.guide(i)
        assert seeds, f"no route seed for robot {i}"
        ref = enc.straight_reference()
        problem = RobotProblem(geo, i, ref, {})
        x = enc.encode_at_reference(ref)
        free, weights = seeds[0]
        x[: 2 * enc.n_free] = (free - ref.control_points[enc.free_slice]).ravel()
        x[2 * enc.n_free: 3 * enc.n_free] = weights
        x[enc.speed_index] = sc.robots[i].v_max
        ev = problem.evaluate(x[None])
        assert ev.clearance[0] == 0.0 and ev.curvature[0] == 0.0, (i, ev.clearance, ev.curvature)


def test_a_candidates_violation_does_not_depend_on_its_batch():
    """Goals just inside the separation distance: h2 accrues while both rest, so the number
    of instants checked must be the candidate's own, not the batch's longest."""
    import numpy as np
    from common.planner.problem import RobotProblem
    from common.planner.scenario_geometry import ScenarioGeometry
    from common.world.scenario import scenario_from_dict
    data = {
        "workspace": {"xmin": -1.6, "ymin": -1.0, "xmax": 1.6, "ymax": 1.0},
        "robots": [{"id": "a", "start": [-1.2, 0.0, 0.0], "goal": [1.0, 0.1, 0.0]},
                   {"id": "b", "start": [-1.2, -0.6, 0.0], "goal": [1.0, -0.1165, 0.0]}],
    }
    scenario = scenario_from_dict(data)
    geometry = ScenarioGeometry(scenario)
    ref = geometry.encodings[1].straight_reference()
    problem = RobotProblem(geometry, 0, geometry.encodings[0].straight_reference(), {1: ref})
    rng = np.random.default_rng(5)
    x = problem.lower + rng.random((12, len(problem.lower))) * (problem.upper - problem.lower)
    batch = problem.evaluate(x).temporal
    alone = np.array([problem.evaluate(x[i:i + 1]).temporal[0] for i in range(len(x))])
    np.testing.assert_allclose(batch, alone, rtol=1e-12, atol=1e-12)
    assert (alone > 0).any()


def _seed_curve(geo, i, k=0, speed=0.1):
    from common.curves.encoding import Curve
    enc = geo.encodings[i]
    ref = enc.straight_reference()
    free, weights = geo.guide(i)[k]
    points, w = ref.control_points.copy(), ref.weights.copy()
    points[enc.free_slice], w[enc.free_slice] = free, weights
    return Curve(points, w, speed)


def _terms(geo, i, curve, others):
    problem = RobotProblem(geo, i, curve, others)
    return problem.evaluate(problem.encoding.encode_at_reference(curve)[None, :])


def test_scenario3_seed_plan_orders_the_single_file_corridor():
    """r2 and r4 both need the corridor below polygon 8, single file, head-on (r4 starts
    where r2 ends). Planned on their own they both take it at full speed; the seed plan gives
    them routes and speeds that the exact evaluator finds conflict-free and obstacle-free."""
    from common.planner.seeding.seed_plan import seed_plan
    sc = load_scenario("scenario3")
    geo = geometry_of(sc)
    fast = [_seed_curve(geo, i) for i in range(4)]
    assert _terms(geo, 1, fast[1], {3: fast[3]}).temporal[0] > 0.0   # the conflict it solves
    plan = seed_plan(geo)
    assert plan.resolved[1, 3] and plan.resolved[3, 1]
    r2, r4 = plan.curves[1], plan.curves[3]
    for i, mine, theirs in ((1, r2, r4), (3, r4, r2)):
        ev = _terms(geo, i, mine, {4 - i: theirs})
        assert ev.violation[0] == 0.0, (i, ev.clearance, ev.curvature, ev.temporal)


def test_obstacle_free_seed_plan_passes_on_the_right():
    """scenario1-2: two robots swap places head-on along one line. The seed plan gives them
    bends to their own right (one convention, so they bend apart, not into each other), speeds
    and departures that the exact evaluator finds conflict-free."""
    from common.planner.seeding.seed_plan import seed_plan
    geo = ScenarioGeometry(load_scenario("scenario1-2"))
    plan = seed_plan(geo)
    assert plan.resolved[0, 1]
    for i in (0, 1):
        ev = _terms(geo, i, plan.curves[i], {1 - i: plan.curves[1 - i]})
        assert ev.violation[0] == 0.0, (i, ev.clearance, ev.curvature, ev.temporal)
        robot = geo.scenario.robots[i]
        chord = np.subtract(robot.goal[:2], robot.start[:2])
        left = np.array([-chord[1], chord[0]]) / np.hypot(*chord)
        side = (geo.sample(plan.curves[i]).points[0] - robot.start[:2]) @ left
        assert side.max() < 0.01        # never left of its own line


def test_scenario3_initial_solution_keeps_r2_out_of_r4s_way():
    """Initialisation (epoch 0) of scenario 3, seed 5: r2 and r4 are conflict-free from the
    start (they were head-on in the corridor, and r4 then ended in the blocked gap)."""
    sc = load_scenario("scenario3").with_planner(seed=5)
    co, pool = Coevolution(sc), InProcessPool(sc)
    co.absorb_initial(pool.evolve([co.request(i, 0, co.shared) for i in range(co.n)]))
    r2, r4 = co.shared[1].curve, co.shared[3].curve
    assert _terms(co.geometry, 1, r2, {3: r4}).temporal[0] == 0.0
    assert _terms(co.geometry, 3, r4, {1: r2}).violation[0] == 0.0


def test_agent_does_not_buy_separation_with_obstacle_intrusion():
    """r4 of scenario 3 against r2 coming head-on down the single-file corridor: with the
    plain violation sum (clearance_weight 1) its best hides in the blocked gap between
    polygons 7 and 8 (h0 ~0.5, h2 0), where r2 no longer sees the conflict; with h0 weighted
    it stays much nearer free space and keeps the conflict in h2, which both robots see.
    The reported violation is the plain sum either way."""
    from common.planner.agent import AgentCore
    from common.planner.messages import EvolveRequest, SharedCurve
    terms = {}
    for weight in (1.0, 10.0):
        sc = load_scenario("scenario3").with_planner(seed=5, clearance_weight=weight)
        core = AgentCore(sc, 3)
        curves = [_seed_curve(core.geometry, i) for i in range(4)]
        request = EvolveRequest(1, 3, SharedCurve(3, 1, curves[3]),
                                tuple(SharedCurve(j, 1, curves[j]) for j in range(3)))
        result = core.run(request)
        ev = _terms(core.geometry, 3, result.curve, {j: curves[j] for j in range(3)})
        assert result.violation == pytest.approx(float(ev.violation[0]), rel=1e-9, abs=1e-12)
        terms[weight] = ev
    assert terms[1.0].clearance[0] > 0.3
    assert terms[10.0].clearance[0] < 0.5 * terms[1.0].clearance[0]
    assert terms[10.0].temporal[0] > 0.0


def _one_robot(start, goal, **robot):
    from common.world.scenario import scenario_from_dict
    return scenario_from_dict({
        "workspace": {"xmin": -1.6, "ymin": -1.0, "xmax": 1.6, "ymax": 1.0},
        "robots": [{"id": "a", "start": list(start), "goal": list(goal), **robot}]})


def _inner_points(geometry):
    enc = geometry.encodings[0]
    return enc.fixed_points, enc.fixed_points[enc.inner_start - 1], enc.fixed_points[enc.inner_start]


def test_orientation_points_stop_short_of_a_wall_the_pose_faces():
    """Without turning ends, lambda (eq. 4) is 2 x radius with room ahead, and half the
    straight run clear of the wall when the pose faces one (never below a tenth of 2 x
    radius)."""
    roomy = ScenarioGeometry(_one_robot((-1.0, 0.0, 0.0), (1.0, 0.0, 0.0)))
    fixed, near, inner = _inner_points(roomy)
    assert np.hypot(*(inner - fixed[0])) == pytest.approx(0.11)
    assert np.hypot(*(fixed[roomy.encodings[0].inner_goal] - fixed[-1])) == pytest.approx(0.11)   # the goal's inner point
    # facing the top wall 0.15 m away: 0.15 - rho - margin = 0.0405 m of straight run
    facing = ScenarioGeometry(_one_robot((0.0, 0.85, np.pi / 2), (1.0, 0.0, 0.0))
                              .with_planner(turning_ends=False))
    fixed, near, inner = _inner_points(facing)
    lam_start = float(np.hypot(*(inner - fixed[0])))
    assert 0.5 * 0.0405 - 0.11 / 40 <= lam_start <= 0.5 * 0.0405
    assert inner[0] == pytest.approx(0.0)                          # on the heading line


def test_a_pose_facing_a_wall_turns_at_once_to_the_side_of_its_goal():
    """With turning ends (the default) the same pose keeps its heading (the first orientation
    point on the heading line) and its second orientation point a quarter turn towards the
    goal's side (right: the goal is at +x); poses with room are the paper's."""
    from common.plans.validate import validate_plan
    facing = ScenarioGeometry(_one_robot((0.0, 0.75, np.pi / 2), (1.0, 0.0, 0.0)))
    fixed, near, inner = _inner_points(facing)
    assert near[0] == pytest.approx(0.0) and near[1] > 0.75       # along the heading
    assert inner[0] > 0.05 and inner[1] > near[1]               # ahead, turned to the right
    assert facing.field.clearance(inner[None])[0] >= 0.1075
    # the curve through them (the straight reference): the heading kept, and where it turns
    # (within 0.3 m of the start) clear of the wall and drivable at v_min
    from common.plans.plan import make_plan
    curve = facing.encodings[0].straight_reference()
    curve = type(curve)(curve.control_points, curve.weights, 0.05)
    plan = make_plan(facing.scenario, [curve], [1.0], seed=1, feasible=True, cost=0.0,
                     violation=0.0)
    kinds = {v.kind for v in validate_plan(plan, facing.scenario).violations}
    assert not kinds & {"heading", "reversal", "clearance"}, kinds
    smp = facing.basis.evaluate(curve.control_points[None], curve.weights[None])
    near = np.hypot(smp.points[0, :, 0], smp.points[0, :, 1] - 0.75) < 0.3
    assert smp.curvature()[0][near].max() <= 0.98 * 0.8 / 0.05
    assert facing.field.clearance(smp.points[0][near]).min() >= 0.1075


def test_a_short_trip_turns_to_the_robots_right_at_both_ends():
    """Two large robots swapping over 1.5 m: the paper's straight stretches (lambda = 0.6 m at
    each end) would take up most of the trip, so both ends turn, to each robot's right: the
    two turn apart, each end on its own half of the trip. The headings at the poses are kept;
    a long trip keeps eq. 4's points."""
    large = dict(radius=0.3, safety_radius=0.4, omega_max=0.5, v_pref=0.3, v_min=0.1, v_max=0.5)
    from common.world.scenario import scenario_from_dict
    sc = scenario_from_dict({
        "workspace": {"xmin": -2.0, "ymin": -2.5, "xmax": 2.0, "ymax": 2.5},
        "robots": [{"id": "a", "start": [-0.75, 0.0, 0.0], "goal": [0.75, 0.0, 0.0], **large},
                   {"id": "b", "start": [0.75, 0.0, np.pi], "goal": [-0.75, 0.0, np.pi],
                    **large}]})
    geo = ScenarioGeometry(sc)
    for enc, robot in zip(geo.encodings, sc.robots):
        fixed, i, j = enc.fixed_points, enc.inner_start, enc.inner_goal
        heading = np.array([np.cos(robot.start[2]), np.sin(robot.start[2])])
        right = np.array([heading[1], -heading[0]])
        start_near, start_inner = fixed[i - 1], fixed[i]
        goal_near, goal_inner = fixed[j + 1], fixed[j]
        for near, pose in ((start_near, fixed[0]), (goal_near, fixed[-1])):   # heading kept
            off = near - pose
            assert abs(heading[0] * off[1] - heading[1] * off[0]) < 1e-12
        assert np.dot(start_inner - fixed[0], right) > 0.1                  # turned right
        assert np.dot(goal_inner - fixed[-1], right) > 0.1                  # arrives from its right
        # the tightest turns first: each end's turn stays on its own half of the trip
        middle = 0.5 * (fixed[0] + fixed[-1])
        assert np.dot(start_inner - middle, heading) < 0 < np.dot(goal_inner - middle, heading)
    long = ScenarioGeometry(_one_robot((-1.2, 0.0, 0.0), (1.2, 0.0, 0.0)))
    fixed, _, inner = _inner_points(long)
    assert inner[1] == 0.0 and inner[0] == pytest.approx(-1.2 + 0.11)


def test_mapp_run_notes_a_pose_with_no_room_for_a_turning_end(tmp_path):
    """Facing the top wall 0.17 m away (0.06 m beyond rho): no turning end fits the spline,
    not even the last resorts', and every measured run with such a pose failed to plan, so
    `mapp run` says so before planning. The paper's scenarios have no such pose."""
    import json

    from common.planner.preflight import tight_poses
    from helpers import mapp
    doc = {"workspace": {"xmin": -1.6, "ymin": -1.0, "xmax": 1.6, "ymax": 1.0},
           "robots": [{"id": "a", "start": [0.0, 0.83, np.pi / 2], "goal": [1.0, 0.0, 0.0]}]}
    (line,) = tight_poses(_one_robot((0.0, 0.83, np.pi / 2), (1.0, 0.0, 0.0)))
    assert line.startswith("a's start (0.000, 0.830, heading 90.0 deg)")
    for name in ("scenario1-8", "scenario2", "scenario3"):
        assert tight_poses(load_scenario(name)) == []
    path = tmp_path / "tight.json"
    path.write_text(json.dumps(doc))
    proc = mapp("run", str(path), "--transport", "inprocess", "--no-track", "--no-figures",
                "--epochs", "1", "--evaluations", "50", "--out", str(tmp_path / "o"))
    # planned or not (the note is the point), the exit code is the plan's verdict
    feasible = json.loads((tmp_path / "o" / "report.json").read_text())["feasible"]
    assert proc.returncode == (0 if feasible else 3), proc.stderr
    assert "note: a's start (0.000, 0.830" in proc.stderr
    # the budget it chose, and how it grows while the plan fails the dense check
    assert ("1 epochs x 50 evaluations, then up to 20 more x 150 while the plan fails the "
            "dense check") in proc.stderr


def test_a_pose_with_room_for_no_usual_turn_gets_a_tighter_one_and_plans():
    """Facing the wall 0.19 m away, none of the wide turns fits (the spline brushes the
    wall or bends too much); the last resorts (tighter radii, then a grid of turns judged on
    the spline) find one that keeps clear at v_min, and the planner then finds a plan the
    dense check accepts. Before them the pose was tight and every such run failed."""
    from common.planner.seeding.pose_ends import _TURNS, _judge
    from common.plans.validate import validate_plan
    sc = _one_robot((0.0, 0.81, np.pi / 2), (1.0, 0.0, 0.0))
    geo = ScenarioGeometry(sc)
    robot, cfg = sc.robots[0], sc.planner
    omega = (1.0 - cfg.curvature_margin) * robot.omega_max
    need = robot.safety_radius + cfg.separation_margin + 0.005
    clearance = geo.field.clearance
    p, d = np.array([0.0, 0.81]), np.array([0.0, 1.0])
    tangent, turn, spread = (np.repeat(a, 2) for a in np.array(_TURNS).T)
    sides = np.tile([1.0, -1.0], len(_TURNS))
    for v in (robot.v_pref, robot.v_min):
        for slack in (1.25, 1.0):
            ok = _judge(p, d, slack * v / omega, tangent, turn, spread, sides, clearance, need,
                        omega / v, cfg)[2]
            assert ok.shape == (2 * len(_TURNS),) and not ok.any()
    assert geo.ends[0].tight == ()
    fixed, near, inner = _inner_points(geo)
    assert near[0] == pytest.approx(0.0) and inner[0] != pytest.approx(0.0)   # a turn
    from coordinator.outputs import build_plan
    sc = sc.with_planner(epochs=8)
    plan = build_plan(run_coevolution(Coevolution(sc), InProcessPool(sc)))
    assert plan["feasible"] and validate_plan(plan, sc).feasible


def test_displacement_bound_grows_with_the_robot():
    paper = ScenarioGeometry(_one_robot((-1.0, 0.0, 0.0), (1.0, 0.0, 0.0)))
    large = ScenarioGeometry(_one_robot((-1.0, 0.0, 0.0), (1.0, 0.0, 0.0), radius=0.3,
                                        safety_radius=0.4, omega_max=0.5, v_pref=0.3,
                                        v_min=0.1, v_max=0.5))
    assert paper.encodings[0].displacement_bound == 0.5      # displacement_bound, the paper's
    assert large.encodings[0].displacement_bound == pytest.approx(1.6)   # 4 rho
    assert large.encodings[0].upper[0] == pytest.approx(1.6)


def test_a_goal_with_a_few_millimetres_to_spare_turns_in_and_plans():
    """A goal of the generality benchmark (convex-03's r4): arriving along its heading runs
    within 7 cm of an obstacle's corner, and the best turn of the grid keeps rho + separation
    margin near the pose by less than the 5 mm the usual turns keep beyond it. The grid's last
    try takes that turn; before it the goal was tight, the straight approach stayed, and every
    run (seeds 1-3) ended 1 cm short of rho there."""
    from common.world.scenario import scenario_from_dict
    from common.plans.validate import validate_plan
    from coordinator.outputs import build_plan
    sc = scenario_from_dict({
        "workspace": {"xmin": -1.6, "ymin": -1.0, "xmax": 1.6, "ymax": 1.0},
        "obstacles": [{"polygon": [[-0.5413, 0.5538], [-0.6625, 0.6018], [-0.6729, 0.641],
                                   [-0.4391, 0.6895]]}],
        "robots": [{"id": "r4", "start": [0.1331, -0.7242, 2.76255],
                    "goal": [-0.2933, 0.781, 0.56875]}]})
    geo = ScenarioGeometry(sc)
    assert geo.ends[0].tight == ()
    goal, heading = np.array(sc.robots[0].goal[:2]), sc.robots[0].goal[2]
    inner = geo.ends[0].goal[1]
    behind = np.dot(inner - goal, -np.array([np.cos(heading), np.sin(heading)]))
    assert np.hypot(*(inner - goal)) > behind + 1e-3        # off the heading line: a turn
    sc = sc.with_planner(epochs=8)
    plan = build_plan(run_coevolution(Coevolution(sc), InProcessPool(sc)))
    assert plan["feasible"] and validate_plan(plan, sc).feasible
