"""The speed sections of docs/benchmarks.md: throughput, end to end, ring vs parallel, scaling,
profile."""
from __future__ import annotations

from .markdown import med, num, table, yes


def throughput_section(results: dict) -> str:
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


def e2e_section(results: dict) -> str:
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


def quality_section(results: dict) -> str:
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


def scaling_section(results: dict) -> str:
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


def profile_section(results: dict) -> str:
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
