"""The Targets table of docs/benchmarks.md: every target, what was measured, whether it is met."""
from __future__ import annotations

from .markdown import med, num, yes

TARGETS = {
    "ratio": 300.0,        # compiled / per-candidate geomdl, evaluations per CPU second
    "e2e_s": 10.0,         # mapp run scenario1-8 --no-track, wall, start-up included
    "speedup": 1.6,        # parallel vs ring on scenario1-8
    "n64_s": 120.0,        # N = 64, 20 epochs (#15)
    "slope": 2.0,          # total cost per epoch ~ N^slope
}


def targets(results: dict) -> list[list[str]]:
    """The table's rows, suite by suite (a suite not measured yet has none)."""
    return [*_throughput_targets(results), *_e2e_targets(results), *_quality_targets(results),
            *_scaling_targets(results), *_paper_targets(results), *_generality_targets(results)]


def _throughput_targets(results: dict) -> list[list[str]]:
    rows = []
    tp = (results.get("throughput") or {}).get("scenarios") or {}
    if tp:
        ratios = {n: s["ratio"]["median"] for n, s in tp.items()}
        worst = min(ratios.values())
        rows.append([f"compiled evaluator >= {TARGETS['ratio']:.0f}x the per-candidate geomdl "
                     "evaluation (evaluations per CPU s)",
                     ", ".join(f"{n}: {num(r)}x" for n, r in ratios.items()),
                     yes(worst >= TARGETS["ratio"])])
        in_run = {n: s["ratio_in_solver"]["median"] for n, s in tp.items()
                  if s.get("ratio_in_solver")}
        if in_run:
            rows.append([f"evaluations per agent CPU s (LSHADE-COP run) >= "
                         f"{TARGETS['ratio']:.0f}x the per-candidate geomdl evaluation",
                         ", ".join(f"{n}: {num(r)}x" for n, r in in_run.items()),
                         yes(min(in_run.values()) >= TARGETS["ratio"])])
    return rows


def _e2e_targets(results: dict) -> list[list[str]]:
    """scenario1-8's wall time, and parallel's speed-up over ring (with quality's per seed)."""
    rows = []
    cfgs = (results.get("e2e") or {}).get("configs") or {}
    ring8 = cfgs.get("scenario1-8/ring/zenoh")
    par8 = cfgs.get("scenario1-8/parallel/zenoh")
    if ring8:
        w = ring8["wall_s"]["median"]
        extra = f"; parallel {num(par8['wall_s']['median'])} s" if par8 else ""
        rows.append([f"`mapp run scenario1-8 --no-track` < {TARGETS['e2e_s']:.0f} s wall, "
                     "start-up included (default schedule: ring)",
                     f"{num(w)} s{extra}", yes(w is not None and w < TARGETS["e2e_s"])])
    if ring8 and par8:
        sp = ring8["wall_s"]["median"] / par8["wall_s"]["median"]
        q = ((results.get("quality") or {}).get("summary") or {}).get("speedup") or {}
        qtxt = f"; seeds 1-5: {med(q)}x" if q.get("median") else ""
        rows.append([f"parallel schedule >= {TARGETS['speedup']}x faster than ring on "
                     "scenario1-8 (wall, median)", f"{num(sp)}x{qtxt}",
                     yes(sp >= TARGETS["speedup"])])
    return rows


def _quality_targets(results: dict) -> list[list[str]]:
    rows = []
    qs = (results.get("quality") or {}).get("summary")
    if qs:
        seeds = results["quality"]["seeds"]
        rows.append([f"plan quality of parallel no worse than ring on "
                     f"{results['quality']['scenario']} (seeds {seeds[0]}-{seeds[-1]}): "
                     "feasible count, mean cost",
                     f"ring {qs['ring']['feasible']}/{len(seeds)} feasible, mean cost "
                     f"{num(qs['ring']['mean_cost'], 5)}; parallel {qs['parallel']['feasible']}/"
                     f"{len(seeds)}, {num(qs['parallel']['mean_cost'], 5)}",
                     yes(qs["no_worse"])])
    return rows


def _scaling_targets(results: dict) -> list[list[str]]:
    """N = 64 within its time (N = 32 shown beside it), and the cost per epoch's growth with N
    (fit and last doubling)."""
    rows = []
    sc = results.get("scaling")
    if sc:
        by_n = {r["n"]: r for r in sc["rows"]}
        r = by_n.get(64)
        if r is not None:
            n32 = by_n.get(32)
            beside = (f"; N = 32: {num(n32['wall_s']['median'])} s" if n32 else "")
            rows.append([f"N = 64 finishes {r['epochs']} epochs in < {TARGETS['n64_s']:.0f} s "
                         "(wall, start-up included)",
                         f"{num(r['wall_s']['median'])} s (planning "
                         f"{num(r['planning_s']['median'])} s){beside}",
                         yes(r["wall_s"]["median"] < TARGETS["n64_s"] and r["epochs"] >= 20)])
        slope = sc["slopes"].get("cpu_per_epoch_s")
        wslope = sc["slopes"].get("wall_per_epoch_s")
        local = (sc.get("local_slopes") or [{}])[-1]
        last = local.get("cpu_per_epoch_s")
        if slope is not None:
            last_txt = (f"; last doubling {local['from']}→{local['to']}: N^{num(last)}"
                        if last is not None else "")
            ok = slope <= TARGETS["slope"] and (last is None or last <= TARGETS["slope"])
            rows.append([f"total cost per epoch grows no faster than N^2 (CPU s per epoch of all "
                         f"processes: log-log fit over N >= {sc['slopes_fit_from_n']}, and the "
                         "last doubling of N)",
                         f"fit N^{num(slope)}{last_txt} (wall per epoch: fit N^{num(wslope)})",
                         yes(ok)])
    return rows


def _paper_targets(results: dict) -> list[list[str]]:
    """Every paper run validated, and each paper length matched by the mean of seeds 1-5."""
    rows = []
    pq = (results.get("paper") or {}).get("summary") or {}
    if pq:
        runs = sum(v["runs"] for v in pq.values())
        ok = sum(v["valid"] for v in pq.values())
        bad = [f"{n} ({v['runs'] - v['valid']})" for n, v in pq.items() if v["valid"] < v["runs"]]
        rows.append(["planning core: feasible plans that `mapp validate` accepts, every paper "
                     "scenario, seeds 1-5, paper budget (in-process driver)",
                     f"{ok}/{runs}" + (f"; not: {', '.join(bad)}" if bad else ""),
                     yes(ok == runs)])
        for name, v in pq.items():
            if v.get("paper_length_cm") is None:
                continue
            mean = v["mean_length_cm"]
            rows.append([f"{name}: mean sum of path lengths over seeds 1-5 no worse than the "
                         f"paper's {v['paper_length_cm']:.2f} cm",
                         f"{num(mean, 6)} cm" if mean is not None else "not all feasible",
                         yes(mean is not None and mean <= v["paper_length_cm"])])
    return rows


def _generality_targets(results: dict) -> list[list[str]]:
    """The generality families (section 8): at least 95 % of every family solved."""
    summary = (results.get("generality") or {}).get("summary") or {}
    if not summary:
        return []
    worst = min(summary.items(), key=lambda kv: kv[1]["rate"])
    solved = sum(v["solved"] for v in summary.values())
    total = sum(v["instances"] for v in summary.values())
    by_coevolution = sum(v.get("by_coevolution", v["solved"]) for v in summary.values())
    return [["generality families (section 8): >= 95 % of the instances of every family solved "
             "at the default settings (`mapp validate` agreeing)",
             f"{solved}/{total} ({by_coevolution} by the co-evolution, the others by its "
             f"fallback); " + ("every family 100 %" if worst[1]["rate"] == 1.0 else
                               f"lowest family {worst[0]} {100 * worst[1]['rate']:.0f} %"),
             yes(all(v["rate"] >= 0.95 for v in summary.values()))]]


# Why the targets above that are not met are not, in words (not re-measured by a run: dated)
WHERE_THE_TIME_GOES = (
    "Where the time goes for the targets not met: *evaluations per agent CPU s* (2026-12-18, "
    "commit 65d9694, cProfile of AgentCore.run on scenario1-8): LSHADE-COP's generation "
    "arithmetic (trial vectors, selection, the best's pick) and the population's decoding and cost are compiled now "
    "(common/planner/lshade_kernels.py, kernels.decode and timing_and_cost; plans "
    "bit-identical), which took the rate inside an agent run from 40k to 48k evaluations per "
    "CPU s. Of a 1000-evaluation run (about 21 ms) the compiled evaluation takes 11-12 ms; "
    "the rest is spread over 27 generations (the population shrinks from 117 to 4, so late "
    "generations evaluate a handful of candidates for the same fixed cost): numpy's random "
    "draws (kept, so that every plan stays as it was; each Generator.integers call alone "
    "spends about 9 us in np.prod), the memory update, the archive and the ranking, about "
    "0.3 ms per generation. The numbers before this (2026-12-17, c1632af): the bookkeeping in "
    "numpy cost about as much as the evaluation (section 6). "
    "*`mapp run scenario1-8 --no-track`*: "
    "about 7 s of it is start-up, eight fresh `mapp-agent` interpreters on two cores, each "
    "importing numpy, scipy and numba (0.68 s per process for `agent_worker.agent_service`, "
    "numba 0.35 s of it: `python -X importtime`) and loading the cached kernels; the 20 "
    "epochs take about 0.4 s each. *Parallel vs ring* (2026-12-18, e2e suite at 8c6d161): "
    "the planning itself is 1.58x faster in parallel on scenario1-8 (4.34 s -> 2.75 s), but "
    "start-up and teardown, 7.3 s for both schedules, dominate the wall time (11.9 s -> 10.1 s, "
    "1.17x). *Epoch 0 of eight robots in a 10 x 10 m arena with boxes* (boxes-03 of the "
    "generality set; 2026-12-17, idle machine): over zenoh 5.6-5.7 s at commit 3942629 "
    "(16.9-17.7 s at 15632f0, measured side by side with 2014a87's 8.7-9.4 s), in process "
    "2.7-2.9 s (was 5.0-6.3 s). The coordinator's seed plan now takes about 1.5 s (the route "
    "fit compiled; its route seeds go to the agents with their requests instead of every "
    "agent searching its own); the rest is the eight agent interpreters on two cores, about "
    "1 s CPU each before any work (imports 0.6 s, numba's first kernel load, a third of it "
    "numba importing scipy.linalg for its BLAS check). *`mapp run scenario1-8 --no-track`* "
    "at 3942629: 11.5-12.1 s, epoch 0 at 4.5-5.0 s.")
