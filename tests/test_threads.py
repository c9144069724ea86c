"""Populations evaluated on several threads (common.planner.threads): bit for bit what one
thread gives, on every kind of world, and only where a process asks for threads."""
from __future__ import annotations

import numpy as np
import pytest

from common.planner import threads
from common.planner.agent import AgentCore
from common.planner.problem import RobotProblem
from common.planner.scenario_geometry import ScenarioGeometry
from common.world.model import PlannerConfig, Robot, Scenario, Workspace
from common.world.occupancy import FREE, OCCUPIED, OccupancyGrid
from common.world.scenario import load_scenario

FIELDS = ("cost", "violation", "length", "travel_time", "arrival", "pairs")


def grid_scenario() -> Scenario:
    """A room with an occupancy grid (a wall with a door) as its only obstacle."""
    cells = np.full((40, 80), FREE, np.int8)
    cells[:, 38:42] = OCCUPIED
    cells[16:24, 38:42] = FREE            # the door
    robots = (Robot("a", (0.5, 1.0, 0.0), (3.5, 1.0, 0.0)),
              Robot("b", (3.5, 1.1, np.pi), (0.5, 1.1, np.pi)))
    return Scenario("grid", Workspace(0.0, 0.0, 4.0, 2.0), (), robots,
                    PlannerConfig(samples=80), OccupancyGrid(cells, 0.05, (0.0, 0.0)))


def worlds():
    yield load_scenario("scenario1-8")   # walls only, eight robots
    yield load_scenario("scenario3")     # polygons
    yield grid_scenario()                # an occupancy grid


def assert_identical(a, b) -> None:
    for name in FIELDS:
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    for name in a.terms:
        assert np.array_equal(a.terms[name], b.terms[name]), name


def test_threaded_kernels_equal_one_thread_bit_for_bit(monkeypatch):
    """The threaded drivers with 3 shares (uneven ones) against the serial ones, on the
    populations agents draw and on uniform ones. Forced here whatever the machine has: with
    fewer threads numba runs the shares one after the other."""
    rng = np.random.default_rng(8)
    checked = 0
    for scenario in worlds():
        geometry = ScenarioGeometry(scenario)
        refs = [e.straight_reference() for e in geometry.encodings]
        for robot in sorted({0, len(refs) // 2, len(refs) - 1}):
            core = AgentCore(scenario, robot, geometry)
            problem = RobotProblem(geometry, robot, refs[robot], dict(enumerate(refs)))
            lo, hi = core._bounds(1)
            for x in (core.explicit_memory(refs[robot], rng, scenario.planner.population, 1),
                      rng.uniform(lo, hi, size=(int(rng.integers(16, 90)), len(lo)))):
                monkeypatch.setattr(threads, "_threads", 3)
                assert threads.threaded(len(x))
                many = problem.evaluate(x)
                monkeypatch.setattr(threads, "_threads", 1)
                one = problem.evaluate(x)
                assert_identical(many, one)
                checked += len(x)
    assert checked > 400


def test_real_threads_give_the_same_evaluation():
    if threads.available() < 2:
        pytest.skip("one core, or no thread-safe numba threading layer (TBB, OpenMP) here")
    scenario = load_scenario("scenario1-4")
    geometry = ScenarioGeometry(scenario)
    refs = [e.straight_reference() for e in geometry.encodings]
    problem = RobotProblem(geometry, 0, refs[0], dict(enumerate(refs)))
    x = AgentCore(scenario, 0, geometry).explicit_memory(refs[0], np.random.default_rng(2),
                                                         120, 1)
    try:
        assert threads.use(2) == 2
        many = problem.evaluate(x)
    finally:
        threads.use(1)
    assert threads.count() == 1
    assert_identical(many, problem.evaluate(x))


def test_threads_only_where_asked_and_within_the_cap(monkeypatch):
    assert threads.count() == 1 and not threads.threaded(1000)   # nobody asked in this process
    assert threads.use(0) == 1
    assert 1 <= threads.use(10_000) <= threads.available()
    threads.use(1)
    monkeypatch.setenv("MAPP_THREADS", "1")
    assert threads.available() == 1 and threads.use(None) == 1
    monkeypatch.setenv("MAPP_THREADS", "lots")     # malformed: ignored
    assert threads.available() >= 1
    monkeypatch.setattr(threads, "_threads", 2)
    rows = threads.SMALLEST_BATCH    # the smallest batch that makes two shares
    assert threads.threaded(rows) and not threads.threaded(rows - 1)
    # shares of at least _MIN_ROWS candidates, at most one per thread
    monkeypatch.setattr(threads, "_threads", 64)
    assert threads.shares(threads._MIN_ROWS) == 1 and threads.shares(100) == 100 // 8
    assert threads.shares(10_000) == 64


def test_a_container_cpu_quota_caps_the_threads(monkeypatch):
    """A container limited to 1.5 CPUs on a larger host: its affinity shows every core, its
    cgroup's quota does not."""
    monkeypatch.delenv("MAPP_THREADS", raising=False)
    monkeypatch.setattr(threads, "_cpu_quota", lambda: 1)
    assert threads.available() == 1
    real = open

    def fake_open(path, *args, **kwargs):
        if str(path) == "/sys/fs/cgroup/cpu.max":
            import io
            return io.StringIO("150000 100000\n")
        return real(path, *args, **kwargs)
    monkeypatch.undo()
    monkeypatch.setattr("builtins.open", fake_open)
    assert threads._cpu_quota() == 2
