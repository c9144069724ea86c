"""Compiling every kernel into numba's cache ahead of use: `warm()`, and the command
`python -m common.planner.warmup`.

Each kernel is called once with the argument types the planner passes, on a small made-up
scenario, so that later processes load it instead of compiling it. On a cold cache the work is
split between this process (the evaluation kernels and the route fit) and one helper
interpreter (the search: LSHADE-COP's generation steps, whose random draws are numba's slowest
code to compile, the seed plan, and the threaded evaluation kernels), so that compiling takes
about as long as the larger half on two cores.
"""
from __future__ import annotations

import subprocess
import sys
import time

import numpy as np

from common import compiled
from common.compiled import CompiledUnavailable

PARTS = ("evaluation", "search")


def warm(route_seeds: bool = True) -> bool:
    """Compile (or load from the cache) every kernel; `route_seeds=False` leaves out the route
    fit (an agent gets its route seeds with its requests: computing one here cost it 0.4 s,
    scipy.optimize's import included). Whether the cache was cold (so it compiled).

    Raises CompiledUnavailable with a one-line reason where numba cannot run."""
    problem = compiled.unavailable()
    if problem:
        raise CompiledUnavailable(problem)
    try:
        cold = _cache_is_cold()
        helper = _start_search_helper() if cold else None
        _warm_evaluation(route_seeds)
        if helper is not None:
            try:
                helper.wait(timeout=900)
            except subprocess.TimeoutExpired:
                helper.kill()
                helper.wait(timeout=10)
        # loaded from the helper's work, or compiled here after all; the threaded kernels only
        # on a cold cache: a warm one has them, and an agent that uses them loads them with
        # its first request (a parallel-schedule agent never does; 30 ms of every start)
        _warm_search(threaded=cold)
        return cold
    except CompiledUnavailable:
        raise
    except Exception as exc:   # numba's own errors: unsupported platform, LLVM failures
        raise CompiledUnavailable(
            f"numba cannot compile the evaluator here: {type(exc).__name__}: "
            f"{str(exc).splitlines()[0] if str(exc) else ''}") from exc


def _cache_is_cold() -> bool:
    """Whether numba had to compile a small kernel rather than load it: then the others are
    very likely not in the cache either (a fresh cache folder, another numba, edited code)."""
    from common.planner.search.lshade_kernels import best_index
    if best_index.signatures:   # this process has warmed up before
        return False
    best_index(np.zeros(2), np.zeros(2))
    return sum(best_index.stats.cache_misses.values()) > 0


def _start_search_helper() -> subprocess.Popen:
    """A fresh interpreter compiling the search kernels into the same cache (NUMBA_CACHE_DIR is
    in the environment it inherits: common._numba_cache set it). Its output is not needed: if
    it fails, this process compiles them itself."""
    return subprocess.Popen([sys.executable, "-m", "common.planner.warmup", "--part", "search"],
                            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)


def _warm_up_scenario():
    from common.world.model import PlannerConfig, Robot, Scenario, Workspace
    robots = (Robot("a", (0.3, 0.5, 0.0), (1.7, 0.5, 0.0)),
              Robot("b", (1.7, 0.6, np.pi), (0.3, 0.6, np.pi)))
    return Scenario("warm-up", Workspace(0.0, 0.0, 2.0, 1.0),
                    (((0.9, 0.1), (1.1, 0.1), (1.0, 0.3)),), robots, PlannerConfig(samples=20))


def _warm_evaluation(route_seeds: bool = True) -> None:
    """RobotProblem.evaluate's kernels (decode, own terms, timing, h2, the clearance grid), the
    epsilon ranking of its results, the trackers' nearest-segment descent and (with
    `route_seeds`) the route fit."""
    from common.planner.problem import RobotProblem
    from common.planner.search.ranking import epsilon_rank
    from common.planner.scenario_geometry import ScenarioGeometry
    from common.tracking.nearest_segment import warm as warm_tracker
    geometry = ScenarioGeometry(_warm_up_scenario())
    ref0 = geometry.encodings[0].straight_reference()
    ref1 = geometry.encodings[1].straight_reference()
    problem = RobotProblem(geometry, 0, ref0, {1: ref1})
    x = np.tile(geometry.encodings[0].encode_at_reference(ref0), (3, 1))
    x[1, 0:8] = 0.3        # a bend: curvature peaks to refine
    x[2, 8:12] = 5.0
    ev = problem.evaluate(x)
    epsilon_rank(ev.violation, ev.cost, ev.pairwise, ev.pairs, 1.0, 1.0, ev.pairs[0], 1.0,
                 True, 100.0)
    warm_tracker()
    if route_seeds:
        geometry.guide(0)   # route_fit.route_objective


def _warm_threaded() -> None:
    """The threaded variants of the own-terms and h2 kernels, where this process could use
    them (common.planner.threads), on a batch as large as the threaded path takes."""
    from common.planner import threads
    from common.planner.problem import RobotProblem
    from common.planner.scenario_geometry import ScenarioGeometry
    if threads.available() <= 1:
        return
    geometry = ScenarioGeometry(_warm_up_scenario())
    ref0 = geometry.encodings[0].straight_reference()
    problem = RobotProblem(geometry, 0, ref0, {1: geometry.encodings[1].straight_reference()})
    x = np.tile(geometry.encodings[0].encode_at_reference(ref0), (threads.SMALLEST_BATCH, 1))
    before = threads.count()
    threads.use(2)
    try:
        problem.evaluate(x)
    finally:
        threads.use(before)


def _warm_search(threaded: bool = True) -> None:
    """LSHADE-COP's generation steps, the seed plan's conflict table and (`threaded`) the
    threaded evaluation kernels (the slowest to compile after the random draws)."""
    from common.planner.search.lshade import LshadeCop
    from common.planner.seeding.seed_plan import pair_conflicts, window_boxes
    opt = LshadeCop(np.zeros(2), np.ones(2), max_nfe=16, rng=np.random.default_rng(0),
                    pop_init=6)
    while not opt.done:
        trial = opt.ask()
        opt.tell(trial.sum(axis=1), np.zeros(len(trial)))
    a = np.zeros((2, 3))
    pair_conflicts(a, a, a, a, np.ones((2, 2)), window_boxes(a, a), window_boxes(a, a), 16)
    if threaded:
        _warm_threaded()


def main(argv: list[str] | None = None) -> int:
    import argparse
    import os
    parser = argparse.ArgumentParser(prog="python -m common.planner.warmup",
                                     description="compile the evaluator into numba's cache")
    parser.add_argument("--warm", action="store_true", help="compile now (the default)")
    parser.add_argument("--part", choices=PARTS, help="only this part (the helper's)")
    args = parser.parse_args(argv)
    started = time.perf_counter()
    try:
        if args.part == "search":
            _warm_search()
        elif args.part == "evaluation":
            _warm_evaluation()
        else:
            warm()
    except CompiledUnavailable as exc:
        print(f"mapp: {exc}", file=sys.stderr)
        return 1
    print(f"compiled evaluator ready in {time.perf_counter() - started:.1f} s "
          f"(cache {os.environ.get('NUMBA_CACHE_DIR')})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
