"""The compiled evaluator (common.planner.kernels, temporal_kernels) against the numpy one
(benchmarks/numpy_evaluator.py), and the compiled route fit and clearance grid."""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from common import compiled
from common.planner import kernels
from common.planner.agent import AgentCore
from common.world.model import PlannerConfig, Robot, Scenario, Workspace
from common.planner.problem import RobotProblem
from benchmarks.numpy_evaluator import NumpyEvaluator
from common.planner.scenario_geometry import ScenarioGeometry
from common.world.scenario import builtin_names, load_scenario

ROOT = Path(__file__).resolve().parents[1]
FIELDS = ("cost", "violation", "clearance", "curvature", "temporal", "length", "travel_time",
          "pairs")


def assert_same(a, b) -> None:
    for name in FIELDS:
        u, v = getattr(a, name), getattr(b, name)
        assert u.shape == v.shape, name
        # to rounding: a term is a sum of up to a few thousand excesses of ~0.1 m
        np.testing.assert_allclose(u, v, rtol=1e-9, atol=1e-11, err_msg=name)
    # feasibility is decided by exact zeros: the two paths must agree on them
    for name in ("violation", "clearance", "curvature", "temporal", "pairs"):
        assert np.array_equal(getattr(a, name) == 0.0, getattr(b, name) == 0.0), name


def populations(scenario, geometry, robot, rng):
    """Candidates as the agents draw them (epoch 0 and later), plus uniform ones in the bounds."""
    core = AgentCore(scenario, robot, geometry)
    ref = geometry.encodings[robot].straight_reference()
    size = scenario.planner.population
    yield ref, core.explicit_memory(ref, rng, size, epoch=1)
    lo, hi = core._bounds(1)
    yield ref, rng.uniform(lo, hi, size=(64, len(lo)))
    # around a bent reference: a curve of the first population as the accepted one
    bent = core.encoding.curve(core.explicit_memory(ref, rng, 8, epoch=0)[-1], ref)
    yield bent, core.explicit_memory(bent, rng, size, epoch=2)


@pytest.mark.parametrize("name", builtin_names())
def test_compiled_equals_numpy_on_every_builtin_scenario(name):
    scenario = load_scenario(name)
    geometry = ScenarioGeometry(scenario)
    rng = np.random.default_rng(15)
    n = len(scenario.robots)
    curves = {j: geometry.encodings[j].straight_reference() for j in range(n)}
    checked = refined = 0
    for robot in range(n):
        for reference, x in populations(scenario, geometry, robot, rng):
            problem = RobotProblem(geometry, robot, reference, curves)
            a, b = problem.evaluate(x), NumpyEvaluator(problem).evaluate(x)
            assert_same(a, b)
            checked += len(x)
            refined += int(np.sum(a.curvature > 0))
    assert checked >= 3 * n * 60
    assert refined > 0   # the curvature terms (and so the peak refinement) were exercised


def test_compiled_equals_numpy_one_candidate_per_call():
    """One row at a time equals the batch (each candidate's h2 runs until it and the others
    rest, whatever its batch needs)."""
    scenario = load_scenario("scenario1-4")
    geometry = ScenarioGeometry(scenario)
    curves = {j: geometry.encodings[j].straight_reference() for j in range(4)}
    problem = RobotProblem(geometry, 1, curves[1], curves)
    rng = np.random.default_rng(3)
    x = AgentCore(scenario, 1, geometry).explicit_memory(curves[1], rng, 30, epoch=1)
    batch = problem.evaluate(x)
    for i in range(len(x)):
        one = problem.evaluate(x[i:i + 1])
        for name in FIELDS:
            np.testing.assert_allclose(getattr(one, name)[0], getattr(batch, name)[i],
                                       rtol=1e-12, atol=1e-15)


def test_compiled_equals_numpy_without_others_and_in_a_cluttered_field():
    cfg = PlannerConfig(samples=60)
    robots = (Robot("a", (0.2, 0.25, 0.3), (1.8, 0.75, 0.0)),)
    obstacles = (((0.5, 0.6), (0.7, 0.6), (0.7, 0.9), (0.5, 0.9)),
                 ((1.2, 0.0), (1.5, 0.3), (1.1, 0.35)),
                 ((1.4, 0.95), (1.6, 0.95), (1.5, 1.2)))   # partly outside the workspace
    scenario = Scenario("cluttered", Workspace(0.0, 0.0, 2.0, 1.0), obstacles, robots, cfg)
    geometry = ScenarioGeometry(scenario)
    ref = geometry.encodings[0].straight_reference()
    problem = RobotProblem(geometry, 0, ref, {})
    core = AgentCore(scenario, 0, geometry)
    lo, hi = core._bounds(1)
    rng = np.random.default_rng(1)
    x = np.vstack([rng.uniform(lo, hi, size=(100, len(lo))),
                   core.explicit_memory(ref, rng, 100, epoch=1)])
    a, b = problem.evaluate(x), NumpyEvaluator(problem).evaluate(x)
    assert_same(a, b)
    assert a.pairs.shape == (200, 0)
    assert np.any(a.clearance > 0) and np.any(a.clearance == 0)


def test_compiled_result_does_not_depend_on_blas_threads(tmp_path):
    """The same evaluation in processes started with 1 and with 2 BLAS threads, bit for bit."""
    script = (
        "import sys, numpy as np\n"
        "from common.world.scenario import load_scenario\n"
        "from common.planner.problem import ScenarioGeometry, RobotProblem\n"
        "from common.planner.coevolution import AgentCore\n"
        "sc = load_scenario('scenario3'); g = ScenarioGeometry(sc)\n"
        "c = {j: g.encodings[j].straight_reference() for j in range(4)}\n"
        "x = AgentCore(sc, 2, g).explicit_memory(c[2], np.random.default_rng(5), 117, epoch=1)\n"
        "e = RobotProblem(g, 2, c[2], c).evaluate(x)\n"
        "sys.stdout.write(np.concatenate([e.cost, e.violation, e.pairs.ravel()]).tobytes().hex())\n"
    )
    outputs = []
    for threads in ("1", "2"):
        env = dict(os.environ, PYTHONPATH=str(ROOT), OPENBLAS_NUM_THREADS=threads,
                   OMP_NUM_THREADS=threads, MKL_NUM_THREADS=threads)
        done = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True,
                              text=True, timeout=240, cwd=tmp_path)
        assert done.returncode == 0, done.stderr
        outputs.append(done.stdout)
    assert outputs[0] == outputs[1] and outputs[0]


def test_warm_module_compiles_into_the_given_cache(tmp_path, tmp_path_factory):
    """A cold cache warmed up holds every kernel an agent's run needs. The cache is a copy of
    the session's own cold warm-up where there was one (tests/conftest.py: a fresh clone, CI);
    otherwise `python -m common.planner.warmup` compiles into a new folder here (30 s)."""
    from conftest import cold_warm_up_copy
    env = dict(os.environ, PYTHONPATH=str(ROOT), NUMBA_CACHE_DIR=str(tmp_path / "cache"))
    session_copy = cold_warm_up_copy(tmp_path_factory)
    if session_copy.is_dir():
        shutil.copytree(session_copy, tmp_path / "cache")
    done = subprocess.run([sys.executable, "-m", "common.planner.warmup"], env=env,
                          capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert "compiled evaluator ready" in done.stdout
    assert any((tmp_path / "cache").rglob("*.nbi"))   # numba's cache index files
    # An agent loads what it needs from that cache: its runs (epsilon and Deb epochs, an
    # obstacle field, on threads where this machine has them) compile nothing more.
    script = """
import numpy as np
from common.planner import kernels, temporal_kernels, threads, warmup
from common.planner.search import lshade_kernels, ranking
from common.planner.agent import AgentCore
from common.planner.messages import EvolveRequest, SharedCurve
from common.world.scenario import load_scenario
warmup.warm(route_seeds=False)
threads.use()
sc = load_scenario("scenario3")
core = AgentCore(sc, 0)
refs = [e.straight_reference() for e in core.geometry.encodings]
others = tuple(SharedCurve(j, 1, refs[j]) for j in range(1, len(refs)))
for epoch in (0, 1, 9):
    core.run(EvolveRequest(epoch, 0, SharedCurve(0, 1, refs[0]), others))
compiled = [f"{m.__name__}.{n}" for m in (kernels, lshade_kernels, ranking, temporal_kernels)
            for n, f in vars(m).items()
            if hasattr(f, "stats") and sum(f.stats.cache_misses.values())]
print("compiled:", compiled)
"""
    done = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True,
                          text=True, timeout=300, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert "compiled: []" in done.stdout, done.stdout


def test_default_cache_dir_is_per_user(monkeypatch, tmp_path):
    from common import _numba_cache
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert _numba_cache.default_cache_dir() == str(tmp_path / "mapp" / "numba")
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert _numba_cache.default_cache_dir() == str(tmp_path / "home" / ".cache" / "mapp" / "numba")


def test_cache_dir_falls_back_to_the_temporary_folder_without_a_writable_home(monkeypatch,
                                                                            tmp_path):
    from common import _numba_cache
    blocker = tmp_path / "file"
    blocker.write_text("")
    monkeypatch.setenv("XDG_CACHE_HOME", str(blocker / "below-a-file"))
    monkeypatch.setattr(_numba_cache.tempfile, "gettempdir", lambda: str(tmp_path / "tmp"))
    assert _numba_cache.cache_dir().startswith(str(tmp_path / "tmp" / "mapp-numba-"))
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    assert _numba_cache.cache_dir() == str(tmp_path / "cache" / "mapp" / "numba")


def test_warm_without_numba_fails_with_one_line(monkeypatch):
    monkeypatch.setattr(compiled, "_IMPORT_ERROR", ImportError("No module named 'numba'"))
    from common.planner.warmup import warm
    with pytest.raises(compiled.CompiledUnavailable) as info:
        warm()
    assert "numba" in str(info.value) and "\n" not in str(info.value)


def test_mapp_run_without_numba_stops_before_any_agent(monkeypatch, tmp_path, capsys):
    from coordinator import cli
    monkeypatch.setattr(compiled, "_IMPORT_ERROR", ImportError("No module named 'numba'"))
    code = cli.main(["run", "scenario1-2", "--no-track", "--no-figures",
                     "--out", str(tmp_path / "out")])
    assert code == cli.EXIT_ERROR
    lines = [l for l in capsys.readouterr().err.splitlines() if l.startswith("mapp run: ")]
    assert lines and "numba" in lines[-1]
    assert not (tmp_path / "out" / "plan.json").exists()


@settings(max_examples=150, deadline=None)
@given(seed=st.integers(0, 10**6), oi=st.integers(1, 6), oj=st.integers(1, 6),
       k=st.integers(1, 50), window=st.sampled_from([1, 3, 16, 64]))
def test_seed_plan_conflict_table_equals_numpy(seed, oi, oj, k, window):
    from common.planner.seeding.seed_plan import pair_conflicts, window_boxes
    rng = np.random.default_rng(seed)
    xi, yi, xj, yj = (rng.uniform(-1.0, 1.0, (o, k)) for o in (oi, oi, oj, oj))
    xj += rng.choice([0.0, 1.0, 2.5])   # boxes overlapping, touching or apart
    xj[:, int(rng.integers(0, k + 1)):] += rng.choice([0.0, 3.0])   # ... or only for a while
    need = rng.uniform(0.0, 1.5, (oi, oj))
    gx = xi[:, None] - xj[None, :]
    gy = yi[:, None] - yj[None, :]
    expected = (np.sqrt(gx * gx + gy * gy) < need[..., None]).any(axis=-1)
    got = pair_conflicts(xi, yi, xj, yj, need, window_boxes(xi, yi, window),
                         window_boxes(xj, yj, window), window)
    assert np.array_equal(got, expected)


def _route_objective_numpy(fit, z):
    """fit_route's objective and gradient written in numpy, term by term (the compiled
    route_fit.route_objective must agree with it to rounding)."""
    p = z.reshape(fit.n, 2)
    c = fit.c_fix + fit.F0 @ p
    d1, d2 = fit.d1_fix + fit.F1 @ p, fit.d2_fix + fit.F2 @ p
    gc, gd1, gd2 = np.zeros_like(c), np.zeros_like(c), np.zeros_like(c)
    diff = np.diff(c, axis=0)
    step = np.maximum(np.hypot(diff[:, 0], diff[:, 1]), 1e-12)
    u = diff / step[:, None]
    f = 0.01 * step.sum()
    gs = np.full(step.shape, 0.01)
    prev, nxt = np.concatenate([[0.0], step]), np.concatenate([step, [0.0]])
    clr, clr_grad = fit.clearance.value_and_gradient(c)
    gap = np.maximum(0.0, fit.need + 0.5 * np.maximum(prev, nxt) - clr)
    gc -= (2e4 * gap)[:, None] * clr_grad
    idx = np.arange(len(c))
    k_prev = idx[(prev >= nxt) & (idx > 0)]
    k_next = idx[(prev < nxt) & (idx < len(step))]
    np.add.at(gs, k_prev - 1, 1e4 * gap[k_prev])
    np.add.at(gs, k_next, 1e4 * gap[k_next])
    f += 1e4 * (gap ** 2).sum()
    dist, dist_grad = fit.route_distance.value_and_gradient(c)
    far = np.maximum(0.0, dist - 0.08)
    gc += (200.0 * far)[:, None] * dist_grad
    f += 100.0 * (far ** 2).sum()
    gc[1:] += gs[:, None] * u
    gc[:-1] -= gs[:, None] * u
    cross = d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]
    sp = np.hypot(d1[:, 0], d1[:, 1])
    moving = sp > 1e-4 * sp.mean()
    sp_s = np.where(moving, sp, 1.0)
    r = np.maximum(0.0, np.where(moving, np.abs(cross) / sp_s ** 3, 0.0) / fit.kappa_max - 1.0)
    dk = np.where(moving, 200.0 * r / fit.kappa_max, 0.0)
    sgn = np.sign(cross)
    gd1 += dk[:, None] * (sgn[:, None] * np.stack([d2[:, 1], -d2[:, 0]], -1) / sp_s[:, None] ** 3
                          - 3.0 * (np.abs(cross) / sp_s ** 5)[:, None] * d1)
    gd2 += dk[:, None] * sgn[:, None] * np.stack([-d1[:, 1], d1[:, 0]], -1) / sp_s[:, None] ** 3
    f += 100.0 * (r ** 2).sum()
    return f, (fit.F0.T @ gc + fit.F1.T @ gd1 + fit.F2.T @ gd2).ravel()


def _route_fits(name):
    """The objectives fit_route builds for every robot of a built-in scenario, each with the
    starts it was given."""
    from common.planner.seeding import route_fit, route_seed
    fits = []
    real = route_seed.fit_route

    def spy(encoding, basis, clearance, route_distance, *, need, kappa_max, starts, **kw):
        fits.append((route_fit._RouteFit(encoding, basis, clearance, route_distance, need,
                                         kappa_max), starts))
        return real(encoding, basis, clearance, route_distance, need=need,
                    kappa_max=kappa_max, starts=starts, **kw)
    route_seed.fit_route = spy
    try:
        sc = load_scenario(name)
        geometry = ScenarioGeometry(sc)
        for i in range(len(sc.robots)):
            geometry.guide(i)
    finally:
        route_seed.fit_route = real
    return fits


@pytest.mark.parametrize("name", ["scenario2", "scenario3"])
def test_compiled_route_objective_equals_numpy_and_its_gradient_is_exact(name):
    rng = np.random.default_rng(3)
    fits = _route_fits(name)
    assert fits
    for fit, starts in fits:
        for start in starts:
            for spread in (0.0, 0.03, 0.3):   # at the start, near it, far off the route
                z = np.asarray(start, float).ravel() + rng.normal(0.0, spread, 2 * fit.n)
                f, grad = fit(z)
                f_ref, grad_ref = _route_objective_numpy(fit, z)
                assert f == pytest.approx(f_ref, rel=1e-12, abs=1e-12)
                np.testing.assert_allclose(grad, grad_ref, rtol=1e-10,
                                           atol=1e-10 * max(1.0, np.abs(grad_ref).max()))
        z = np.asarray(starts[0], float).ravel() + rng.normal(0.0, 0.03, 2 * fit.n)
        h = 1e-7
        for k in rng.choice(2 * fit.n, 4, replace=False):   # central differences
            e = np.zeros_like(z)
            e[k] = h
            numeric = (fit(z + e)[0] - fit(z - e)[0]) / (2 * h)
            assert fit(z)[1][k] == pytest.approx(numeric, rel=1e-3, abs=1e-3)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10**6), boxes=st.integers(1, 6))
def test_compiled_clearance_grid_equals_the_obstacle_fields_bit_for_bit(seed, boxes):
    from common.world.obstacle_field import ObstacleField
    geometry = _random_field(np.random.default_rng(seed), boxes, 6.0)
    geometry.compiled_field                      # computes the grid compiled
    scenario = geometry.scenario
    assert np.array_equal(geometry.field._grid(),
                          ObstacleField(scenario.workspace, scenario.obstacles)._grid())


def _random_field(rng, boxes: int, size: float) -> ScenarioGeometry:
    """The geometry of an arena up to size x size m with `boxes` random convex polygons."""
    ws = Workspace(0.0, 0.0, float(rng.uniform(1.0, size)), float(rng.uniform(1.0, size)))
    polygons = []
    for _ in range(boxes):
        cx, cy = rng.uniform(0, ws.xmax), rng.uniform(0, ws.ymax)
        angles = np.sort(rng.uniform(0, 2 * np.pi, int(rng.integers(3, 7))))
        radius = rng.uniform(0.05, 0.6)
        polygons.append(tuple((float(cx + radius * np.cos(a)), float(cy + radius * np.sin(a)))
                              for a in angles))
    robots = (Robot("a", (0.1, 0.1, 0.0), (0.2, 0.1, 0.0)),)
    return ScenarioGeometry(Scenario("field", ws, tuple(polygons), robots, PlannerConfig()))


def test_the_compiled_decode_equals_the_encodings_exactly():
    """kernels.decode (RobotProblem's) against PathEncoding.decode and .departures."""
    from common.planner.kernels import decode
    from common.planner.scenario_geometry import geometry_of
    from common.world.scenario import load_scenario

    geo = geometry_of(load_scenario("scenario1-4"))
    enc = geo.encodings[1]
    reference = enc.straight_reference()
    rng = np.random.default_rng(3)
    x = enc.lower + rng.random((40, enc.dimension)) * (enc.upper - enc.lower)
    points, weights, speed, departure = decode(x, reference.control_points,
                                               enc.free_slice.start, enc.n_free, enc.departs)
    want_points, want_weights, want_speed = enc.decode(x, reference)
    assert np.array_equal(points, want_points) and np.array_equal(weights, want_weights)
    assert np.array_equal(speed, want_speed)
    assert np.array_equal(departure, enc.departures(x))


@settings(max_examples=300, deadline=None)
@given(st.floats(-1.0, 1.0), st.floats(1e-9, 4.0))
def test_the_turning_terms_shortcut_skips_only_zero_terms(c, allowed):
    """The turning term skips acos where (pi^2 / 2)(1 - c) bounds acos(c)^2 within `allowed`:
    there max(0, acos(c) - allowed) is 0, so the shortcut changes no result."""
    import math
    bound = kernels._HALF_PI_SQUARED * (1.0 - c) * (1.0 + 1e-12)
    if bound <= allowed * allowed:
        assert max(0.0, math.acos(c) - allowed) == 0.0


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10**6), boxes=st.integers(1, 8))
def test_the_grids_bound_leaves_the_exact_clearance_unchanged(seed, boxes):
    """h0's exact clearance skips the polygons beyond the grid's bound (interpolant + grid
    error); at points all over the arena and beyond it, it equals the unbounded minimum."""
    rng = np.random.default_rng(seed)
    geometry = _random_field(rng, boxes, 4.0)
    ws = geometry.scenario.workspace
    bounds, grid, origin, step, error, *rest = geometry.compiled_field
    edges = rest[:7]   # the polygons' (then an occupancy grid's cells, none here)
    for x, y in rng.uniform(-0.2, 1.05, (400, 2)) * (ws.xmax, ws.ymax):
        on_grid, approx = kernels._grid_clearance(x, y, origin, grid, step)
        bound = approx + error + 1e-9 if on_grid else np.inf
        exact = kernels._clearance(x, y, bounds, *edges, np.inf)
        assert exact <= bound
        assert kernels._clearance(x, y, bounds, *edges, bound) == exact


def test_a_second_warm_up_in_a_process_compiles_nothing_and_starts_no_helper(monkeypatch):
    """The session's warm-up (tests/conftest.py) may have found a cold cache; a later warm-up
    in the same process (an agent assigned another robot) only finds the kernels loaded."""
    from common.planner import warmup
    monkeypatch.setattr(warmup, "_start_search_helper",
                        lambda: pytest.fail("a helper for kernels already loaded"))
    assert warmup.warm(route_seeds=False) is False
