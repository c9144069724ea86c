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
    "What changed and where the time goes (2026-12-18, commits up to 057ea98). The whole run "
    "of the suites above fell in a slow phase of this shared machine: the throughput suite's "
    "per-candidate reference ran at 93 evaluations per s on scenario1-8, against 172-188 in "
    "other runs that day (the ratios, measured side by side, hold; the wall times do not). "
    "*Evaluations per agent CPU s* (met now): a generation's random draws are compiled with "
    "its arithmetic (numba's Generator shares the numpy Generator's stream and draws the same "
    "numbers: tests compare them with the numpy code, and the plans are bit-identical), and so "
    "are the end of a generation (archive, population reduction, the archive's random cut) and "
    "the epsilon ranking; h0's exact clearance skips the polygons beyond the grid's bound and "
    "the turning term the acos it can prove zero. In-solver rate, the same processes "
    "interleaved: scenario1-8 42-46k -> 56-61k, scenario3 36k -> 46-48k evaluations per CPU "
    "s. What remains outside the compiled evaluation is about 0.2 ms per generation: two "
    "calls that pass the Generator to numba (about 24 us each to unbox it) and numpy's "
    "memory update. "
    "*`mapp run scenario1-8 --no-track` < 10 s* (not met here: 12.7 s): interleaved with the "
    "session's starting commit 58d42f7 on the same machine, 10.3-12.1 s against 14.2-17.3 s "
    "(user + system CPU 13.8-16.3 s against 19.3-23.8 s), and 9.8-10.2 s on a fresh clone of "
    "74f6458 later that day (README). The 20 ring epochs take 4-5 s: "
    "the ring is sequential, each of the eight agents' runs about 20 ms in turn while the other "
    "core idles. The rest is start-up: eight agent interpreters of about 1.2 s CPU each before "
    "their first request (imports 0.6 s, numba 0.29 s of it; numba's first kernel load 0.6 s, "
    "its typing set-up and its BLAS check importing scipy.linalg), about 10 s CPU on two cores. "
    "Today the agents start before the coordinator compiles or loads the evaluator and load "
    "it when assigned, and every process ends without the interpreter's teardown (0.45 s for "
    "`mapp run`, 0.2 s CPU per agent). "
    "*Parallel vs ring*: the planning stage alone is 1.92x faster in parallel (epochs 5.08 s -> "
    "2.64 s); the start-up, the same for both, dominates the wall time (1.18x). "
    "*Plan quality of parallel vs ring* (not met by a hair): mean cost 205.23 against 204.39 "
    "over seeds 1-5; seed 3's parallel run costs 209.11 against the ring's 204.86, the other "
    "four are within 0.1 (the previous entry, 206.52 against 206.98, was measured with the "
    "planner of 2026-12-16). "
    "*N = 64 in < 120 s* (not met here: 120.3 s, planning 66.3 s): 64 agent interpreters "
    "spend about 1.7 s CPU each before their first request when they start together (numba's "
    "first kernel load takes 1 s CPU each then), about 110 s CPU, half of the wall on two "
    "cores; an epoch is 3.2 s, most of it the agents' runs against 63 others (4.4 s CPU). "
    "Today the seed plan's conflict table (46 -> 4.5 s CPU for N = 64: boxes per window of "
    "16 instants), the complete solution's pair terms (robots whose boxes never come near "
    "add exactly 0) and the assignments (one scenario document) stopped growing faster.")
