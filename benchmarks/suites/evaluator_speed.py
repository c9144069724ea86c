"""The throughput suite: fitness evaluations per CPU second, batched vs per-candidate reference."""
from __future__ import annotations

import time

import numpy as np

from ..numpy_evaluator import NumpyEvaluator
from .config import BenchConfig, stats


def _cpu_rate(fn, count: int, min_cpu: float, min_reps: int = 1) -> tuple[float, int, float]:
    """Call fn() (which evaluates `count` candidates) until min_cpu CPU seconds have passed."""
    reps, started = 0, time.process_time()
    while True:
        fn()
        reps += 1
        used = time.process_time() - started
        if reps >= min_reps and used >= min_cpu:
            return reps * count / used, reps * count, used


def evaluator_setup(name: str, quick: bool = False):
    """Robot 0 of `name` against the others' straight references, a population around it."""
    from common.planner.agent import AgentCore
    from common.planner.problem import RobotProblem
    from common.planner.scenario_geometry import ScenarioGeometry
    from common.world.scenario import load_scenario

    from ..reference import ReferenceProblem

    sc = load_scenario(name)
    if quick:
        sc = sc.with_planner(evaluations=60)
    geometry = ScenarioGeometry(sc)
    refs = {j: e.straight_reference() for j, e in enumerate(geometry.encodings)}
    others = {j: c for j, c in refs.items() if j != 0}
    core = AgentCore(sc, 0, geometry)
    pop = core.explicit_memory(refs[0], np.random.default_rng(12345), sc.planner.population, 1)
    batched = RobotProblem(geometry, 0, refs[0], others)
    reference = ReferenceProblem(geometry, 0, refs[0], others)
    batched.evaluate(pop)  # warm caches (the others' positions), as in a run
    return sc, refs, others, core, pop, batched, reference


def throughput(cfg: BenchConfig) -> dict:
    from common.planner.messages import EvolveRequest, SharedCurve

    names = ("scenario1-2",) if cfg.quick else ("scenario1-8", "scenario3")
    n_ref = 2 if cfg.quick else 20
    min_cpu = 0.05 if cfg.quick else 1.0
    out = {"scenarios": {}, "method": (
        "Robot 0 of the scenario against the other robots' straight references; one population "
        "of the planner's initial size P drawn by AgentCore.explicit_memory (epoch 1, fixed "
        "seed). batched: RobotProblem.evaluate (the compiled kernels of common.planner.kernels) on the "
        f"whole population, repeated for at least {min_cpu:g} CPU s; batched_p1: the same "
        "evaluator one candidate per call; numpy: benchmarks.numpy_evaluator (the numpy "
        "evaluator the kernels replaced) on the whole population; reference: "
        "benchmarks.reference (one candidate at a time: geomdl evaluate_list on the curve and "
        f"its hodographs, shapely distances, a numpy temporal grid) on {n_ref} candidates of the "
        "same population; in_solver: a whole AgentCore.run (LSHADE-COP + evaluator, the "
        "planner's budget), i.e. evaluations per agent CPU second. Rates are evaluations per "
        "CPU second of this process; every repeat measures all of them side by side.")}
    for name in names:
        sc, refs, others, core, pop, batched, reference = evaluator_setup(name, cfg.quick)
        numpy_path = NumpyEvaluator(batched)
        rows = pop[:n_ref]
        request = EvolveRequest(1, 0, SharedCurve(0, 1, refs[0]),
                                tuple(SharedCurve(j, 1, c) for j, c in others.items()))
        series = {"batched": [], "batched_p1": [], "numpy": [], "reference": [], "in_solver": [],
                  "ratio": [], "ratio_in_solver": []}
        for rep in range(cfg.repeats):
            b, _, _ = _cpu_rate(lambda: batched.evaluate(pop), len(pop), min_cpu, 3)
            npy, _, _ = _cpu_rate(lambda: numpy_path.evaluate(pop), len(pop), min_cpu / 2, 3)
            p1, _, _ = _cpu_rate(lambda: [batched.evaluate(pop[k:k + 1]) for k in range(20)],
                                 20, min_cpu / 4)
            t0 = time.process_time()
            reference.evaluate(rows)
            r = len(rows) / (time.process_time() - t0)
            t0 = time.process_time()
            result = core.run(request)
            s = result.evaluations / (time.process_time() - t0)
            for key, v in (("batched", b), ("batched_p1", p1), ("numpy", npy), ("reference", r),
                           ("in_solver", s), ("ratio", b / r), ("ratio_in_solver", s / r)):
                series[key].append(v)
            cfg.note(f"throughput {name} #{rep + 1}: batched {b:.0f}/s, numpy {npy:.0f}/s, "
                     f"in LSHADE-COP {s:.0f}/s, reference {r:.1f}/s, ratio {b / r:.0f}x")
        # agreement on the candidates the reference evaluated (batched one row at a time)
        rc, rv = reference.evaluate(rows)
        bc = np.array([batched.evaluate(x[None]).cost[0] for x in rows])
        bv = np.array([batched.evaluate(x[None]).violation[0] for x in rows])
        out["scenarios"][name] = {
            "robots": len(sc.robots), "obstacles": len(sc.obstacles),
            "population": int(len(pop)), "reference_candidates": int(len(rows)),
            **{k: stats(v) for k, v in series.items()},
            "agreement": {
                "cost_max_rel": float(np.max(np.abs(rc - bc) / np.maximum(np.abs(bc), 1e-300))),
                "violation_max_abs": float(np.max(np.abs(rv - bv))),
                "violation_max_rel": float(np.max(np.abs(rv - bv) / np.maximum(np.abs(bv), 1e-9))),
                "feasible_both": int(np.sum((rv == 0) & (bv == 0))),
                "feasible_mismatch": int(np.sum((rv == 0) != (bv == 0))),
            },
        }
    return out
