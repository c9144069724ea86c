"""The planning-quality sections of docs/benchmarks.md: the paper's budget, seed-to-seed spread,
generality, maps; with each family's summed arrival over its summed lower bound."""
from __future__ import annotations

from .markdown import gap, med, num, table, yes

GAP_WORDS = ("*Arrival / bound*: each plan's summed arrival time (departure + travel) over the "
             "sum of its robots' lower bounds (report.json `lower_bound`: the shortest Dubins "
             "path at radius v / omega_max at the best speed, or the shortest free path at "
             "v_max where obstacles force a detour; docs/method.md), as median / 90th "
             "percentile / worst over the solved instances; 1 would be a plan no plan can beat.")


def paper_section(results: dict) -> str:
    q = results.get("paper")
    if not q:
        return "_not measured yet (`python -m benchmarks --only paper`)_"
    rows = [[r["scenario"], r["seed"], yes(r["feasible"]).strip("*"),
             yes(r["valid"]).strip("*"), r["epochs_to_feasible"] if r["epochs_to_feasible"]
             is not None else "-", num(r["sum_length_cm"], 6), num(r["cost"], 6),
             num(r.get("arrival_over_bound"), 4), num(r["cpu_s"])] for r in q["rows"]]
    lines = []
    for name, v in q["summary"].items():
        paper = (f" (paper {v['paper_length_cm']:.2f} cm)" if v.get("paper_length_cm")
                 else "")
        mean = f"{num(v['mean_length_cm'], 6)} cm" if v["mean_length_cm"] is not None else "-"
        lines.append(f"- {name}: {v['feasible']}/{v['runs']} feasible, {v['valid']} validated; "
                     f"mean sum of lengths {mean}{paper}; arrival / bound "
                     f"{gap(v.get('arrival_over_bound'))}")
    return ("`" + q["command"] + "`, budget: " + q["budget"] + ". Lengths are sums over the "
            "robots (cm); *epoch* is the first epoch whose complete solution was feasible; CPU "
            "is the whole run's. " + GAP_WORDS + "\n\n" + table(
                ["scenario", "seed", "feasible", "validated", "epoch", "sum length cm",
                 "cost", "arrival / bound", "CPU s"], rows) + "\n\n" + "\n".join(lines))


def spread_section(results: dict) -> str:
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


def failure_words(row: dict) -> str:
    """Why a benchmark run failed, as its table says it: the exit code of a run that ended in
    an error, else the first two violations `mapp validate` found ("" if none)."""
    if row["error"]:
        return f"exit {row['returncode']}"
    return "; ".join(v.removeprefix("violation ") for v in row["violations"][:2])


def generality_section(results: dict) -> str:
    g = results.get("generality")
    if not g:
        return "_not measured yet (`python -m benchmarks --only generality`)_"
    meta = g.get("meta") or {}
    commit = meta.get("commit") or (results.get("machine") or {}).get("commit", "?")
    fam_rows = [[name, ", ".join(str(n) for n in v["robots"]),
                 f"{v['solved']}/{v['instances']}", f"{100 * v['rate']:.0f} %",
                 v.get("by_coevolution", "-"),
                 sum(1 for r in g["rows"] if r["family"] == name and r["valid"]),
                 med(v["cpu_s"]), med(v["wall_s"]), med(v["cost_solved"]),
                 gap(v.get("arrival_over_bound"))]
                for name, v in g["summary"].items()]

    def verdict(r):
        if r["valid"] and not r["feasible"] and not r["error"] and not r["violations"]:
            return "passes mapp validate; the planner's own check (with its margins) does not"
        return failure_words(r)

    rows = [[r["name"], r["robots"], r["obstacles"],
             f"{num(r['arena_m'][0])} x {num(r['arena_m'][1])}", yes(r["solved"]).strip("*"),
             r["epochs_to_feasible"] if r["epochs_to_feasible"] is not None else "-",
             r.get("method", "coevolution") if r["solved"] else "-",
             num(r["cost"], 4), num(r.get("arrival_over_bound"), 4), num(r["violation"], 3),
             num(r["cpu_s"]), num(r["wall_s"]), verdict(r).replace("|", "/")]
            for r in g["rows"]]
    total = sum(v["instances"] for v in g["summary"].values())
    solved = sum(v["solved"] for v in g["summary"].values())
    cpu = f" on {meta['cpu']}" if meta.get("cpu") else ""
    return (f"Measured {meta.get('date', '?')} at commit {commit}{cpu} "
            f"({g['instances']} instance set, {total} instances, two runs at a time on a shared "
            f"machine: wall times are loaded, CPU times less so). `python -m benchmarks --only "
            "generality` (add `--quick` for the first two instances of each family; the files "
            "alone: `python -m benchmarks.generality --out DIR`). Every instance is drawn from "
            "fixed seeds and certified solvable before it is used (common/planner/fallback/certificate.py: "
            "turning circles free at every start and goal, starts and goals rho_i + rho_j + "
            "5 cm apart, and a one-robot-at-a-time witness whose turning disks slide through "
            "the free space; draws that fail are drawn again). The certificate is conservative (the "
            "paper's scenario2 and scenario3 are solvable but not certified, their passages "
            "being narrower than a turning disk), so the families hold only instances with "
            "room for one. `" + g["command"] + "`, "
            + g["budget"] + (f" ({meta['note']})" if meta.get("note") else "")
            + "; *solved* means the run reported a feasible plan and "
            "`mapp validate` agreed. *By the co-evolution* counts the plans the planner's "
            "co-evolution found; the others are its fallback (planner setting `fallback`): "
            "the certificate's witness as a plan, one robot at a time at v_min, used only when "
            "the co-evolution ends without a feasible plan (their cost is far higher). CPU is "
            "the whole run's (user + system). " + GAP_WORDS + "\n\n"
            f"Solved {solved} of {total}.\n\n"
            + table(["family", "robots", "solved", "rate", "by the co-evolution",
                     "mapp validate passes", "CPU s",
                     "wall s", "cost of the solved", "arrival / bound: median / p90 / worst"],
                    fam_rows)
            + "\n\n" + table(["instance", "robots", "obstacles", "arena m", "solved",
                               "epoch", "plan", "cost", "arrival / bound", "violation",
                               "CPU s", "wall s",
                               "first violations (mapp validate)"], rows)
            + "\n\n![instances](figures/generality_instances.png)")


def maps_section(results: dict) -> str:
    g = results.get("maps")
    if not g:
        return "_not measured yet (`python -m benchmarks --only maps`)_"
    meta = g.get("meta") or {}
    commit = meta.get("commit") or (results.get("machine") or {}).get("commit", "?")
    rows = [[name, ", ".join(str(n) for n in v["robots"]), f"{v['solved']}/{v['instances']}",
             f"{100 * v['rate']:.0f} %", v["by_coevolution"], med(v["agents_ready_s"]),
             med(v["epoch0_after_ready_s"]), med(v["wall_s"]), med(v["cost_solved"]),
             gap(v.get("arrival_over_bound"))]
            for name, v in g["summary"].items()]

    def verdict(r):
        if r["valid"] and not r["raw_ok"] and not r["error"] and not r["violations"]:
            return f"the raw-image check fails by {num(-(r['raw_margin_m'] or 0), 3)} m"
        return failure_words(r)

    detail = [[r["name"], r["robots"], yes(r["solved"]).strip("*"),
               r["method"] if r["solved"] else "-",
               r["epochs_to_feasible"] if r["epochs_to_feasible"] is not None else "-",
               num(r["timing"].get("agents_ready_s")), num(r["epoch0_after_ready_s"]),
               num(r["wall_s"]), num(r["cost"], 4), num(r.get("arrival_over_bound"), 4),
               verdict(r).replace("|", "/")]
              for r in g["rows"]]
    total = sum(v["instances"] for v in g["summary"].values())
    solved = sum(v["solved"] for v in g["summary"].values())
    cpu = f" on {meta['cpu']}" if meta.get("cpu") else ""
    load = f", load average {meta.get('load_before')} before" if meta.get("load_before") else ""
    return (f"Measured {meta.get('date', '?')} at commit {commit}{cpu}{load}: {solved}/{total} "
            "solved. `python -m benchmarks --only maps` (`--quick`: one two-robot team per map; "
            "the files alone: `python -m benchmarks.map_family --out DIR`). The maps are our "
            "own drawing (benchmarks/map_drawing.py, in benchmarks/maps/ as map_server YAML + "
            "PNG): walls a few cells thick with ragged edges, unknown space outside, doors, "
            "shelves, sensor specks. Teams of TurtleBot3-like robots (radius 0.105 m, rho "
            "0.18 m, v 0.05-0.22 m/s, omega_max 1.5 rad/s) between random poses in known free "
            "space at least 3 m apart, every instance certified solvable. Each runs alone: "
            "`mapp run FILE --no-track` (an agent process per robot over zenoh, default "
            "settings). *Solved*: feasible, `mapp validate` passes, and every curve, rebuilt "
            "with geomdl and sampled every 5 mm, keeps rho from the raw image's blocked cells "
            "(classified in the benchmark itself). *Agents ready*: seconds from the planning "
            "stage's start until every robot's agent is ready (the set-up of the route seeds "
            "and the seed plan runs while they start); *epoch 0*: seconds from then until epoch "
            "0 closed (report.json `timing`). " + GAP_WORDS + "\n\n"
            + table(["map", "robots", "solved", "rate", "by co-evolution", "agents ready s",
                     "epoch 0 s after", "wall s", "cost (solved)",
                     "arrival / bound: median / p90 / worst"], rows)
            + "\n\n" + table(["instance", "robots", "solved", "method", "epoch",
                               "agents ready s", "epoch 0 s after", "wall s", "cost",
                               "arrival / bound", "verdict"], detail)
            + "\n\n![warehouse-08-1](figures/map_warehouse_paths.png)\n\n"
            "warehouse-08-1 as `mapp run` draws it (paths.png, seed 1, tracked; 2026-12-22 at "
            "commit e45a938): the occupancy grid shaded as RViz shows it (occupied black, "
            "unknown grey), the rho contour around the blocked cells dotted, each path with its "
            "safety tube.")
