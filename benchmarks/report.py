"""docs/benchmarks.md and docs/figures/*.png from the benchmark results (results.json)."""
from __future__ import annotations

import math
from pathlib import Path

PROFILE_BEGIN = "<!-- profile:begin (hand-written; `python -m benchmarks` keeps this part) -->"
PROFILE_END = "<!-- profile:end -->"
DEFAULT_PROFILE = """### Profile findings

(Hand-written summary of the profile goes here: what the profile showed and what it means for
the targets. The generator keeps everything between the two markers.)
"""

TARGETS = {
    "ratio": 300.0,        # compiled / per-candidate geomdl, evaluations per CPU second
    "e2e_s": 10.0,         # mapp run scenario1-8 --no-track, wall, start-up included
    "speedup": 1.6,        # parallel vs ring on scenario1-8
    "n32_s": 120.0,        # N = 32, 20 epochs
    "slope": 2.0,          # total cost per epoch ~ N^slope
}


# ------------------------------------------------------------------------------- formatting
def num(v, digits: int = 3) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "n/a"
    v = float(v)
    if v == 0:
        return "0"
    mag = abs(v)
    if mag >= 10 ** digits:
        return f"{v:,.0f}"
    decimals = max(0, digits - 1 - int(math.floor(math.log10(mag))))
    return f"{v:.{decimals}f}"


def med(s: dict | None, digits: int = 3, scale: float = 1.0) -> str:
    """'median (min-max)' of a stats dict; just the value when there was one run."""
    if not s or s.get("median") is None:
        return "n/a"
    m, lo, hi = (s[k] * scale for k in ("median", "min", "max"))
    if s.get("n", 1) <= 1 or lo == hi:
        return num(m, digits)
    return f"{num(m, digits)} ({num(lo, digits)}–{num(hi, digits)})"


def yes(ok) -> str:
    return "n/a" if ok is None else ("**yes**" if ok else "**no**")


def table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join(" --- " for _ in header) + "|"]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


# ------------------------------------------------------------------------------- targets
def targets(results: dict) -> list[list[str]]:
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
    sc = results.get("scaling")
    if sc:
        big = [r for r in sc["rows"] if r["n"] == 32]
        if big:
            r = big[0]
            rows.append([f"N = 32 finishes {r['epochs']} epochs in < {TARGETS['n32_s']:.0f} s "
                         "(wall, start-up included)",
                         f"{num(r['wall_s']['median'])} s (planning "
                         f"{num(r['planning_s']['median'])} s)",
                         yes(r["wall_s"]["median"] < TARGETS["n32_s"] and r["epochs"] >= 20)])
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


# Why the targets above that are not met are not, in words (not re-measured by a run: dated)
_WHERE_THE_TIME_GOES = (
    "Where the time goes for the targets not met (2026-12-17, commit c1632af, an idle two-core "
    "machine): *evaluations per agent CPU s*: inside an agent's LSHADE-COP run the optimiser's "
    "own bookkeeping (ask/tell, archive, Deb's sorting, in numpy) now costs about as much as the "
    "compiled evaluation of the candidates (section 6). *`mapp run scenario1-8 --no-track`*: "
    "about 7 s of it is start-up, eight fresh `mapp-agent` interpreters on two cores, each "
    "importing numpy, scipy and numba (0.68 s per process for `agent_worker.agent_service`, "
    "numba 0.35 s of it: `python -X importtime`) and loading the cached kernels; the 20 "
    "epochs take about 0.4 s each. *Parallel vs ring*: not investigated since the evaluation "
    "became cheap.")


# ------------------------------------------------------------------------------- sections
def _paper(results: dict) -> str:
    q = results.get("paper")
    if not q:
        return "_not measured yet (`python -m benchmarks --only paper`)_"
    rows = [[r["scenario"], r["seed"], yes(r["feasible"]).strip("*"),
             yes(r["valid"]).strip("*"), r["epochs_to_feasible"] if r["epochs_to_feasible"]
             is not None else "-", num(r["sum_length_cm"], 6), num(r["cost"], 6),
             num(r["cpu_s"])] for r in q["rows"]]
    lines = []
    for name, v in q["summary"].items():
        paper = (f" (paper {v['paper_length_cm']:.2f} cm)" if v.get("paper_length_cm")
                 else "")
        mean = f"{num(v['mean_length_cm'], 6)} cm" if v["mean_length_cm"] is not None else "-"
        lines.append(f"- {name}: {v['feasible']}/{v['runs']} feasible, {v['valid']} validated; "
                     f"mean sum of lengths {mean}{paper}")
    return ("`" + q["command"] + "`, budget: " + q["budget"] + ". Lengths are sums over the "
            "robots (cm); *epoch* is the first epoch whose complete solution was feasible; CPU "
            "is the whole run's.\n\n" + table(
                ["scenario", "seed", "feasible", "validated", "epoch", "sum length cm",
                 "cost", "CPU s"], rows) + "\n\n" + "\n".join(lines))



def _spread(results: dict) -> str:
    sp = results.get("spread")
    if not sp:
        return "_not measured yet (`python -m benchmarks --only spread`)_"
    rows, lines = [], []
    for name, v in sp["summary"].items():
        if "mean_length_cm" not in v:
            rows.append([name, f"{v['feasible']}/{v['runs']}"] + ["-"] * 7)
            continue
        paper = v.get("paper_length_cm")
        rows.append([name, f"{v['feasible']}/{v['runs']}",
                     f"{num(v['mean_length_cm'], 6)} ± {num(v['se_length_cm'], 2)}",
                     num(v["sd_length_cm"], 3), num(v["se_block_cm"], 3),
                     f"{num(v['min_length_cm'], 6)}–{num(v['max_length_cm'], 6)}",
                     " / ".join(num(b, 6) for b in v["block_means_cm"]),
                     num(paper, 6) if paper else "-",
                     f"{v['at_or_below_paper']}/{v['feasible']}" if paper else "-"])
        if paper:
            lines.append(f"- {name}: the mean over {v['feasible']} seeds is "
                         f"{v['mean_length_cm'] - paper:+.1f} cm from the paper's value; one "
                         f"5-seed mean has a standard error of {v['se_block_cm']:.1f} cm.")
    return ("`" + sp["command"] + "`, budget: " + sp["budget"] + ", schedule " + sp["schedule"]
            + ". The planning-core targets compare the mean of seeds 1-5 with one run of the "
            "paper's; this shows how far such a mean moves with the seeds alone. Lengths are "
            "sums over the robots (cm); mean ± its standard error; *SE of a 5-seed mean* = "
            "SD / sqrt(5); *blocks* are the means of seeds 1-5, 6-10, 11-15, 16-20.\n\n"
            + table(["scenario", "feasible", "mean cm", "SD cm", "SE of a 5-seed mean cm",
                     "min–max cm", "block means cm", "paper cm", "seeds at or below paper"],
                    rows)
            + "\n\n" + "\n".join(lines) + "\n\n![spread](figures/bench_spread.png)")


def _generality(results: dict) -> str:
    g = results.get("generality")
    if not g:
        return "_not measured yet (`python -m benchmarks --only generality`)_"
    meta = g.get("meta") or {}
    commit = meta.get("commit") or (results.get("machine") or {}).get("commit", "?")
    fam_rows = [[name, ", ".join(str(n) for n in v["robots"]),
                 f"{v['solved']}/{v['instances']}", f"{100 * v['rate']:.0f} %",
                 sum(1 for r in g["rows"] if r["family"] == name and r["valid"]),
                 med(v["cpu_s"]), med(v["wall_s"]), med(v["cost_solved"])]
                for name, v in g["summary"].items()]

    def verdict(r):
        if r["error"]:
            return f"exit {r['returncode']}"
        if r["violations"]:
            return "; ".join(v.removeprefix("violation ") for v in r["violations"][:2])
        if r["valid"] and not r["feasible"]:
            return "passes mapp validate; the planner's own check (with its margins) does not"
        return ""

    rows = [[r["name"], r["robots"], r["obstacles"],
             f"{num(r['arena_m'][0])} x {num(r['arena_m'][1])}", yes(r["solved"]).strip("*"),
             r["epochs_to_feasible"] if r["epochs_to_feasible"] is not None else "-",
             num(r["cost"], 4), num(r["violation"], 3), num(r["cpu_s"]), num(r["wall_s"]),
             verdict(r).replace("|", "/")]
            for r in g["rows"]]
    total = sum(v["instances"] for v in g["summary"].values())
    solved = sum(v["solved"] for v in g["summary"].values())
    cpu = f" on {meta['cpu']}" if meta.get("cpu") else ""
    return (f"Measured {meta.get('date', '?')} at commit {commit}{cpu} "
            f"({g['instances']} instance set, {total} instances, two runs at a time on a shared "
            f"machine: wall times are loaded, CPU times less so). `python -m benchmarks --only "
            "generality` (add `--quick` for the first two instances of each family; the files "
            "alone: `python -m benchmarks.generality --out DIR`). Every instance is drawn from "
            "fixed seeds and certified solvable before it is used (benchmarks/certificate.py: "
            "turning circles free at every start and goal, starts and goals rho_i + rho_j + "
            "5 cm apart, and a one-robot-at-a-time witness whose turning disks slide through "
            "the free space; draws that fail are drawn again). The certificate is conservative (the "
            "paper's scenario2 and scenario3 are solvable but not certified, their passages "
            "being narrower than a turning disk), so the families hold only instances with "
            "room for one. `" + g["command"] + "`, "
            + g["budget"] + (f" ({meta['note']})" if meta.get("note") else "")
            + "; *solved* means the run reported a feasible plan and "
            "`mapp validate` agreed. CPU is the whole run's (user + system).\n\n"
            f"Solved {solved} of {total}.\n\n"
            + table(["family", "robots", "solved", "rate", "mapp validate passes", "CPU s",
                     "wall s", "cost of the solved"], fam_rows)
            + "\n\n" + table(["instance", "robots", "obstacles", "arena m", "solved",
                               "epoch", "cost", "violation", "CPU s", "wall s",
                               "first violations (mapp validate)"], rows)
            + "\n\n![instances](figures/generality_instances.png)")


def _meta(results: dict) -> str:
    lines = []
    from .suites import SUITES
    for suite in SUITES:
        m = (results.get(suite) or {}).get("meta")
        if m:
            lines.append(f"| {suite} | {m.get('date', '')} | {m.get('repeats', '')} | "
                         f"{'quick' if m.get('quick') else 'full'} | "
                         f"{m.get('load_before', '')} → "
                         f"{m.get('load_after', '')} | {num(m.get('duration_s'))} | "
                         f"{m.get('sources_before', '?')}"
                         + ("" if m.get("sources_before") == m.get("sources_after") else
                            f" → {m.get('sources_after', '?')} (**changed during the suite**)")
                         + " |")
    machine = results.get("machine") or {}
    head = (f"Machine: {machine.get('cpu', '?')}, {machine.get('cores', '?')} cores, "
            f"{num(machine.get('memory_gb'))} GiB; Python {machine.get('python', '?')}, numpy "
            f"{machine.get('numpy', '?')}, numba {machine.get('numba', '?')}, geomdl "
            f"{machine.get('geomdl', '?')}, shapely "
            f"{machine.get('shapely', '?')}, zenoh {machine.get('zenoh', '?')}; code at "
            f"{machine.get('commit', '?')}.\n\n")
    header = table(["suite", "measured", "repeats", "sizes", "load average (1 min) before → "
                    "after", "suite wall s", "planner sources (digest)"], [])
    return head + header + ("\n" + "\n".join(lines) if lines else "")


def _throughput(results: dict) -> str:
    tp = results.get("throughput")
    if not tp:
        return "_not measured yet (`python -m benchmarks --only throughput`)_"
    rows = []
    for name, s in tp["scenarios"].items():
        rows.append([name, s["robots"], s["obstacles"], s["population"], med(s["batched"]),
                     med(s["batched_p1"]), med(s.get("numpy")), med(s["in_solver"]),
                     med(s["reference"]), f"**{med(s['ratio'])}**",
                     f"**{med(s.get('ratio_in_solver'))}**"])
    agree = []
    for name, s in tp["scenarios"].items():
        a = s["agreement"]
        agree.append(f"{name}: cost max relative difference {a['cost_max_rel']:.1e}, violation "
                     f"max absolute difference {a['violation_max_abs']:.1e} (relative "
                     f"{a['violation_max_rel']:.1e}), feasibility mismatches "
                     f"{a['feasible_mismatch']}/{s['reference_candidates']}")
    return (tp["method"] + "\n\n" + table(
        ["scenario", "robots", "obstacles", "P", "compiled, P per call", "compiled, 1 per call",
         "numpy, P per call", "in LSHADE-COP run", "reference (geomdl, per candidate)",
         "ratio compiled / reference", "ratio in LSHADE-COP run / reference"],
        rows) + "\n\nEvaluations per CPU second, median (min–max) over the repeats. The "
        "reference agrees with the batched evaluator on the same candidates: "
        + "; ".join(agree) + ".\n\n![throughput](figures/bench_throughput.png)")


def _e2e(results: dict) -> str:
    e = results.get("e2e")
    if not e:
        return "_not measured yet (`python -m benchmarks --only e2e`)_"
    rows = []
    for key, c in e["configs"].items():
        feas = c["feasible"]
        rows.append([c["scenario"], c["schedule"], c["transport"], med(c["wall_s"]),
                     med(c["cpu_s"]), med(c.get("phase_start_s")), med(c.get("phase_epoch0_s")),
                     med(c.get("phase_epochs_s")), med(c.get("phase_finish_s")),
                     med(c["wall_per_epoch_s"]), f"{sum(bool(f) for f in feas)}/{len(feas)}",
                     med(c["cost"], 6), med(c["coordinator_mb"]), med(c["agent_max_mb"])])
    return ("`" + e["command"] + "`, measured from outside: wall from process start to exit; "
            "CPU = user + system of the whole process tree (os.wait4 of `mapp`, which waits for "
            "its agents). The wall time is split by the arrival of `mapp run`'s progress lines "
            "on its stderr: *start* = until its first line (interpreter, imports, scenario); "
            "*agents + epoch 0* = until epoch 0 is closed (zenoh router, agent processes "
            "started, imported and assigned, initial populations); *epochs* = epochs 1..E; "
            "*finish* = until its last line (agents stopped, plan, report and figures "
            "written); the small rest is interpreter exit. The inprocess row is the same plan "
            "without processes or zenoh.\n\n"
            + table(["scenario", "schedule", "transport", "wall s", "CPU s", "start s",
                     "agents + epoch 0 s", "epochs s", "finish s", "wall per epoch s",
                     "feasible", "cost", "coordinator peak RSS MB", "agent peak RSS MB (max)"],
                    rows)
            + "\n\nMedian (min–max) over the repeats. Peak RSS: " + _mem_note(e))


def _mem_note(e: dict) -> str:
    polled = [k for k, c in e["configs"].items() if c.get("memory_source") != "report"]
    own = ("from report.json (`agents[].max_rss_mb`, `coordinator.max_rss_mb`: each process's "
           "ru_maxrss)")
    poll = ("VmHWM of each process of the tree, polled every 0.2 s from outside (so the last "
            "0.2 s of a process may be missed)")
    if not polled:
        return own + "."
    if len(polled) == len(e["configs"]):
        return poll + "; report.json has no memory figures."
    return f"{own}; for {', '.join(polled)} (no such figures in its report), {poll}."


def _quality(results: dict) -> str:
    q = results.get("quality")
    if not q:
        return "_not measured yet (`python -m benchmarks --only quality`)_"
    rows = []
    for r in q["rows"]:
        cells = [r["seed"]]
        for s in ("ring", "parallel"):
            x = r[s]
            cells += [yes(x["feasible"]).strip("*"), num(x["cost"], 6), num(x["wall_s"])]
        cells.append(num(r["speedup"]))
        rows.append(cells)
    s = q["summary"]
    return ("`" + q["command"] + "`, zenoh transport.\n\n" + table(
        ["seed", "ring feasible", "ring cost", "ring wall s", "parallel feasible",
         "parallel cost", "parallel wall s", "speed-up"], rows)
        + f"\n\nRing: {s['ring']['feasible']}/{len(q['rows'])} feasible, mean cost "
          f"{num(s['ring']['mean_cost'], 6)}, wall {med(s['ring']['wall_s'])} s. Parallel: "
          f"{s['parallel']['feasible']}/{len(q['rows'])} feasible, mean cost "
          f"{num(s['parallel']['mean_cost'], 6)}, wall {med(s['parallel']['wall_s'])} s. "
          f"Speed-up per seed {med(s['speedup'])}x. No worse: {yes(s['no_worse'])} (feasible "
          "count not lower and mean cost not higher).")


def _scaling(results: dict) -> str:
    sc = results.get("scaling")
    if not sc:
        return "_not measured yet (`python -m benchmarks --only scaling`)_"
    rows = []
    for r in sc["rows"]:
        feas = r["feasible"]
        rows.append([r["n"], f"{r['arena_m'][0]:.2f} x {r['arena_m'][1]:.2f}", r["epochs"],
                     r.get("repeats", len(feas)),
                     med(r["wall_s"]), med(r["wall_per_epoch_s"]), med(r["evals_per_s"]),
                     med(r["cpu_per_epoch_s"]), med(r["agent_cpu_per_epoch_s"]),
                     med(r["messages_per_epoch"]), med(r["bytes_per_epoch"], 3, 1 / 1024),
                     med(r["coordinator_mb"]), med(r["agent_max_mb"]),
                     f"{sum(bool(f) for f in feas)}/{len(feas)}"])
    sl = sc["slopes"]
    src = next((r["traffic_source"] for r in sc["rows"] if r.get("traffic_source")), None)
    checks = [r["report_vs_subscriber"] for r in sc["rows"] if r.get("report_vs_subscriber")]
    if checks:
        lo = min(c["messages"]["min"] for c in checks)
        hi = max(c["messages"]["max"] for c in checks)
        blo = min(c["bytes"]["min"] for c in checks)
        bhi = max(c["bytes"]["max"] for c in checks)
        cross = (f" Cross-check: the run's own send counters (report.json \"messages\", "
                 f"coordinator + agents) total {num(100 * lo)}–{num(100 * hi)} % of the "
                 f"subscriber's message count and {num(100 * blo)}–{num(100 * bhi)} % of its "
                 "bytes over the same runs.")
    else:
        cross = ""
    return ("Generated scenarios (`benchmarks/scenarios.py`: random start/goal pairs, 0.8 m² "
            "per robot, aspect 1.6, fixed seed), `" + sc["command"] + "` — the `mapp run` code "
            "with a counting subscriber added (benchmarks/zrun.py). Wall per epoch is the mean "
            "epoch after initialisation; evaluations per second = all fitness evaluations / "
            "planning wall time; CPU per epoch = the whole tree's CPU (start-up included) / "
            "epochs; agent CPU per epoch = what the agents report for their LSHADE-COP runs. "
            f"Messages and bytes per epoch (source: {src or 'n/a'}) count the puts of the run "
            "and their payload bytes (not queries, liveliness or zenoh framing), mean over the "
            "epochs after initialisation." + cross + "\n\n"
            + table(["N", "arena m", "epochs", "runs", "wall s", "wall per epoch s",
                     "evaluations/s",
                     "CPU s per epoch", "agent CPU s per epoch", "messages per epoch",
                     "KiB per epoch", "coordinator peak RSS MB", "agent peak RSS MB (max)",
                     "feasible"], rows)
            + "\n\nMedian (min–max) over the runs of each N (N >= 16: one run unless "
              "`--scaling-repeats` says otherwise; they take minutes each). Log-log slopes "
              f"(least squares, N >= {sc['slopes_fit_from_n']}): wall per epoch N^"
              f"{num(sl.get('wall_per_epoch_s'))}, CPU per epoch N^{num(sl.get('cpu_per_epoch_s'))}"
              f", agent CPU per epoch N^{num(sl.get('agent_cpu_per_epoch_s'))}, evaluations/s N^"
              f"{num(sl.get('evals_per_s'))}, messages per epoch N^"
              f"{num(sl.get('messages_per_epoch'))}, bytes per epoch N^"
              f"{num(sl.get('bytes_per_epoch'))}." + _local_slopes(sc)
            + "\n\n![scaling](figures/bench_scaling.png)")


def _local_slopes(sc: dict) -> str:
    local = sc.get("local_slopes")
    if not local:
        return ""
    rows = [[f"{x['from']} → {x['to']}", num(x.get("wall_per_epoch_s")),
             num(x.get("cpu_per_epoch_s")), num(x.get("agent_cpu_per_epoch_s")),
             num(x.get("evals_per_s"))] for x in local]
    return ("\n\nLocal exponents between neighbouring N (log ratio / log 2):\n\n"
            + table(["N", "wall per epoch", "CPU per epoch", "agent CPU per epoch",
                     "evaluations/s"], rows))


_PROFILE_TITLES = {
    "inprocess": "Planner work: every agent in one process (`--transport inprocess`)",
    "zenoh_coordinator": "Coordinator of a zenoh run (`--schedule parallel`; agents are "
                         "other processes, not in this profile)",
}


def _profile_table(results: dict) -> str:
    p = results.get("profile")
    if not p:
        return "_not measured yet (`python -m benchmarks --only profile`)_"
    if p.get("skipped"):
        return f"_skipped: {p['skipped']}_"
    parts = [f"Profiler: {p.get('profiler', 'pyinstrument')}."]
    for label, r in (p.get("runs") or {}).items():
        title = _PROFILE_TITLES.get(label) or (
            "The batched evaluator alone, throughput setting: " + label.split("_", 1)[-1]
            if label.startswith("evaluator_") else label)
        inc = table(["function (inclusive)", "s", "% of run"],
                    [[f"`{x['function']}`", num(x["s"]), num(x["pct"])]
                     for x in r["top_inclusive"]])
        own = table(["function (self time)", "s", "% of run"],
                    [[f"`{x['function']}`", num(x["s"]), num(x["pct"])]
                     for x in r["top_self"]])
        failed = ("" if r.get("exit") in (0, 3) else
                  f" **The run failed (exit {r.get('exit')}); this profile is not "
                  "representative.**")
        parts.append(f"### {title}\n\n`{r['command']}`: "
                     f"{num(r['duration_s'])} s wall, {num(r['cpu_s'])} s CPU under the "
                     f"profiler.{failed}\n\n{inc}\n\n{own}")
    return "\n\n".join(parts)


def preserved_profile(previous: str | None) -> str:
    if previous and PROFILE_BEGIN in previous and PROFILE_END in previous:
        start = previous.index(PROFILE_BEGIN) + len(PROFILE_BEGIN)
        return previous[start:previous.index(PROFILE_END)].strip("\n") + "\n"
    return DEFAULT_PROFILE


def render(results: dict, previous: str | None = None) -> str:
    trows = targets(results)
    parts = [
        "# Benchmarks",
        "",
        "<!-- Generated by `python -m benchmarks` from benchmarks/results.json: edit only the "
        "Profile findings between the profile markers; the rest is rewritten on every run. -->",
        "",
        "One command reproduces every number and figure here: `python -m benchmarks` "
        "(options: `--repeats K`, `--only throughput|e2e|quality|scaling|profile|paper|spread`, "
        "`--quick`). "
        "It measures on the machine it runs on; the machine is shared, so every figure is the "
        "median (min–max) of several runs where it says so. The full run takes about 15 "
        "minutes on two cores (N = 32 alone about 1). The profile suite needs pyinstrument, "
        "a dev tool that is not a project dependency (`pip install pyinstrument`); without it "
        "that suite is skipped. Raw results: benchmarks/results.json.",
        "",
        _meta(results),
        "",
        "## Targets",
        "",
        table(["target", "measured", "met"], trows) if trows else "_no results yet_",
        "",
        _WHERE_THE_TIME_GOES,
        "",
        "## 1. Evaluation throughput: batched vs per-candidate geomdl",
        "",
        _throughput(results),
        "",
        "## 2. End-to-end: `mapp run --no-track` on the paper scenarios",
        "",
        _e2e(results),
        "",
        "## 3. Ring vs parallel on "
        + ((results.get("quality") or {}).get("scenario") or "scenario1-8")
        + ": speed and plan quality over seeds",
        "",
        _quality(results),
        "",
        "## 4. Scaling with the number of robots",
        "",
        _scaling(results),
        "",
        "## 5. Planning quality at the paper's budget (planning-core acceptance)",
        "",
        _paper(results),
        "",
        "## 6. Profile",
        "",
        _profile_table(results),
        "",
        PROFILE_BEGIN,
        preserved_profile(previous).rstrip("\n"),
        PROFILE_END,
        "",
        "## 7. Seed-to-seed spread of the summed path length",
        "",
        _spread(results),
        "",
        "## 8. Generality: scenario families unlike the paper's",
        "",
        _generality(results),
        "",
    ]
    return "\n".join(parts)


# ------------------------------------------------------------------------------- figures
def figures(results: dict, folder: Path) -> list[Path]:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder.mkdir(parents=True, exist_ok=True)
    written = []
    tp = (results.get("throughput") or {}).get("scenarios")
    if tp:
        fig, ax = plt.subplots(figsize=(9.5, 4))
        kinds = [("reference", "reference (geomdl, per candidate)"),
                 ("numpy", "numpy, P per call"),
                 ("batched_p1", "compiled, 1 per call"), ("in_solver", "in LSHADE-COP run"),
                 ("batched", "compiled, P per call")]
        kinds = [(k, label) for k, label in kinds if all(tp[n].get(k) for n in tp)]
        width = 0.8 / len(kinds)
        names = list(tp)
        for k, (key, label) in enumerate(kinds):
            vals = [tp[n][key]["median"] for n in names]
            lo = [v - tp[n][key]["min"] for v, n in zip(vals, names)]
            hi = [tp[n][key]["max"] - v for v, n in zip(vals, names)]
            ax.bar([i + (k - (len(kinds) - 1) / 2) * width for i in range(len(names))], vals, width,
                   yerr=[lo, hi], label=label, capsize=2)
        for i, n in enumerate(names):
            goal = TARGETS["ratio"] * tp[n]["reference"]["median"]
            ax.hlines(goal, i - 0.4, i + 0.4, colors="black", linestyles="--", lw=1,
                      label=f"target: {TARGETS['ratio']:.0f}x reference" if i == 0 else None)
            ax.annotate(f"{tp[n]['ratio']['median']:.0f}x", (i + (len(kinds) - 1) / 2 * width,
                        tp[n]["batched"]["median"]), ha="center", va="bottom", fontsize=9)
        ax.set_yscale("log")
        ax.set_xticks(range(len(names)), names)
        ax.set_ylabel("fitness evaluations per CPU second")
        ax.set_title("Evaluation throughput (target: compiled >= "
                     f"{TARGETS['ratio']:.0f}x reference)")
        ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
        fig.tight_layout()
        path = folder / "bench_throughput.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)
    sc = results.get("scaling")
    if sc and sc.get("rows"):
        rows = sc["rows"]
        ns = [r["n"] for r in rows]
        fig, axes = plt.subplots(1, 3, figsize=(13, 4))
        panels = [("wall_per_epoch_s", "wall time per epoch (s)", 2),
                  ("cpu_per_epoch_s", "CPU time per epoch, all processes (s)", 2),
                  ("evals_per_s", "fitness evaluations per second (wall)", -1)]
        for ax, (key, label, power) in zip(axes, panels):
            m = [r[key]["median"] for r in rows]
            lo = [(v - r[key]["min"]) if v is not None else 0 for v, r in zip(m, rows)]
            hi = [(r[key]["max"] - v) if v is not None else 0 for v, r in zip(m, rows)]
            ax.errorbar(ns, m, yerr=[lo, hi], marker="o", capsize=3, label="measured")
            anchor = next(((n, v) for n, v in zip(ns, m) if v), None)
            if anchor:
                n0, v0 = anchor
                ref = [v0 * (n / n0) ** power for n in ns]
                ax.plot(ns, ref, "--", color="grey", label=f"N^{power} from N={n0}")
            if key != "evals_per_s":
                if key == "wall_per_epoch_s" and any(r["n"] == 32 for r in rows):
                    ax.axhline(TARGETS["n32_s"] / 20, color="red", lw=0.8, ls=":",
                               label="N=32 target (120 s / 20 epochs)")
            ax.set_xscale("log", base=2)
            ax.set_yscale("log")
            ax.set_xticks(ns, [str(n) for n in ns])
            ax.set_xlabel("robots N")
            ax.set_ylabel(label)
            ax.legend(fontsize=8)
            ax.grid(True, which="both", alpha=0.3)
        fig.suptitle("Scaling (parallel schedule, zenoh, generated scenarios)")
        fig.tight_layout()
        path = folder / "bench_scaling.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)
    sp = results.get("spread")
    if sp and any("mean_length_cm" in v for v in sp["summary"].values()):
        names = [n for n, v in sp["summary"].items() if "mean_length_cm" in v]
        fig, axes = plt.subplots(1, len(names), figsize=(6.5 * len(names), 4), squeeze=False)
        for ax, name in zip(axes[0], names):
            v = sp["summary"][name]
            mine = [r for r in sp["rows"] if r["scenario"] == name and r["feasible"]]
            seeds = [r["seed"] for r in mine]
            ax.plot(seeds, [r["sum_length_cm"] for r in mine], "o", color="tab:blue",
                    label="one run (seed)")
            for k, b in enumerate(v["block_means_cm"]):
                if b is not None:
                    ax.hlines(b, 5 * k + 0.6, 5 * k + 5.4, colors="tab:green", lw=2,
                              label="mean of 5 seeds" if k == 0 else None)
            ax.axhline(v["mean_length_cm"], color="black", lw=1,
                       label=f"mean of {v['feasible']} seeds")
            if v.get("paper_length_cm"):
                ax.axhline(v["paper_length_cm"], color="red", ls="--", lw=1.2,
                           label=f"paper ({v['paper_length_cm']:.2f} cm)")
            ax.set_xticks(seeds)
            ax.set_xlabel("seed")
            ax.set_ylabel("sum of path lengths (cm)")
            ax.set_title(f"{name}: summed length per seed (ring, paper budget)")
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=8)
        fig.tight_layout()
        path = folder / "bench_spread.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)
    g = results.get("generality")
    if g and g.get("manifest"):
        from .generality import gallery
        solved = {r["name"]: r["solved"] for r in g.get("rows", [])}
        written.append(gallery(g["manifest"], folder / "generality_instances.png", solved))
    return written
