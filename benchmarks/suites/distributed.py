"""The suites of `mapp run` over zenoh: end to end (e2e), ring vs parallel (quality), scaling."""
from __future__ import annotations

import math
import statistics

import numpy as np

from .config import BenchConfig, stats
from .mapp_runs import aggregate, budget_args, mapp_run
from .paper_budget import PAPER_SCENARIOS

SCALING_N = (2, 4, 8, 16, 32, 64)


def e2e(cfg: BenchConfig) -> dict:
    names = ("scenario1-2",) if cfg.quick else PAPER_SCENARIOS
    # quick (a smoke test of the suite): one zenoh run of each transport
    schedules = ("ring",) if cfg.quick else ("ring", "parallel")
    configs = [(n, s, "zenoh") for n in names for s in schedules]
    configs.append(("scenario1-2" if cfg.quick else "scenario1-8", "ring", "inprocess"))
    runs: dict[str, list[dict]] = {}
    for rep in range(cfg.repeats):
        for name, sched, transport in configs:
            key = f"{name}/{sched}/{transport}"
            args = [name, "--no-track", "--schedule", sched, "--seed", "1", *budget_args(cfg)]
            if transport == "inprocess":
                args += ["--transport", "inprocess"]
            if cfg.quick:
                args.append("--no-figures")
            tag = f"e2e-{name}-{sched}-{transport}-{rep + 1}"
            runs.setdefault(key, []).append(mapp_run(cfg, tag, args))
    table = {}
    for key, rs in runs.items():
        name, sched, transport = key.split("/")
        table[key] = {"scenario": name, "schedule": sched, "transport": transport,
                      **aggregate(rs), "runs": rs}
    return {"command": "mapp run SCENARIO --no-track --schedule S --seed 1 --out DIR"
                       + (" [quick: --epochs 2 --evaluations 40 --no-figures]"
                          if cfg.quick else ""),
            "configs": table}


def quality(cfg: BenchConfig) -> dict:
    name = "scenario1-2" if cfg.quick else "scenario1-8"
    seeds = (1,) if cfg.quick else (1, 2, 3, 4, 5)
    rows = []
    for seed in seeds:
        row = {"seed": seed}
        for sched in ("ring", "parallel"):
            args = [name, "--no-track", "--no-figures", "--schedule", sched, "--seed", str(seed),
                    *budget_args(cfg)]
            row[sched] = mapp_run(cfg, f"quality-{name}-{sched}-s{seed}", args)
        r, p = row["ring"], row["parallel"]
        row["speedup"] = (r["wall_s"] / p["wall_s"]) if p["wall_s"] else None
        rows.append(row)

    def costs(sched):
        return [r[sched]["cost"] for r in rows if r[sched]["cost"] is not None]

    summary = {}
    for sched in ("ring", "parallel"):
        c = costs(sched)
        summary[sched] = {"feasible": sum(bool(r[sched]["feasible"]) for r in rows),
                          "mean_cost": statistics.mean(c) if c else None,
                          "wall_s": stats(r[sched]["wall_s"] for r in rows)}
    summary["speedup"] = stats(r["speedup"] for r in rows)
    rc, pc = summary["ring"]["mean_cost"], summary["parallel"]["mean_cost"]
    summary["no_worse"] = bool(
        summary["parallel"]["feasible"] >= summary["ring"]["feasible"]
        and rc is not None and pc is not None and pc <= rc)
    return {"scenario": name, "seeds": list(seeds),
            "command": f"mapp run {name} --no-track --no-figures --schedule S --seed N",
            "rows": rows, "summary": summary}


def _fit_slope(ns, ys) -> float | None:
    pts = [(math.log(n), math.log(y)) for n, y in zip(ns, ys) if y and y > 0]
    if len(pts) < 2:
        return None
    x, y = np.array(pts).T
    return float(np.polyfit(x, y, 1)[0])


def scaling(cfg: BenchConfig) -> dict:
    from ..scenarios import arena, write_generated

    ns = (2,) if cfg.quick else SCALING_N
    folder = cfg.workdir / "scenarios"
    rows = []
    for n in ns:
        path = write_generated(n, folder)
        runs = []
        # N >= 16 runs take minutes on two shared cores: one each unless asked otherwise
        repeats = cfg.scaling_repeats or (cfg.repeats if n <= 8 else 1)
        for rep in range(repeats):
            args = [str(path), "--no-track", "--no-figures", "--schedule", "parallel",
                    "--seed", "1", *budget_args(cfg)]
            runs.append(mapp_run(cfg, f"scaling-n{n}-{rep + 1}", args, counted=True))
        agg = aggregate(runs)
        epochs = runs[0]["epochs"] or 1
        agg["cpu_per_epoch_s"] = stats(r["cpu_s"] / (r["epochs"] or 1) for r in runs)
        checks = [(r["traffic"]["report_counters"]["messages"] / r["traffic"]["messages"],
                   r["traffic"]["report_counters"]["bytes"] / r["traffic"]["bytes"])
                  for r in runs if (r.get("traffic") or {}).get("report_counters")
                  and r["traffic"].get("messages")]
        agg["report_vs_subscriber"] = ({"messages": stats(c[0] for c in checks),
                                        "bytes": stats(c[1] for c in checks)}
                                       if checks else None)
        agg["agent_cpu_per_epoch_s"] = stats(
            (r["agent_cpu_s"] or 0.0) / (r["epochs"] or 1) for r in runs)
        w, h = arena(n)
        rows.append({"n": n, "arena_m": [w, h], "epochs": epochs, "repeats": repeats,
                     "scenario_file": str(path),
                     **agg, "runs": runs})
    big = [r for r in rows if r["n"] >= 4] or rows
    slopes = {
        key: _fit_slope([r["n"] for r in big], [r[key]["median"] for r in big])
        for key in ("wall_per_epoch_s", "cpu_per_epoch_s", "agent_cpu_per_epoch_s",
                    "evals_per_s", "messages_per_epoch", "bytes_per_epoch")
    }
    keys = ("wall_per_epoch_s", "cpu_per_epoch_s", "agent_cpu_per_epoch_s", "evals_per_s")
    local = [{"from": a["n"], "to": b["n"],
              **{k: _fit_slope([a["n"], b["n"]], [a[k]["median"], b[k]["median"]]) for k in keys}}
             for a, b in zip(rows, rows[1:])]
    return {"command": "python -m benchmarks.zrun run scaling-nN.json --no-track --no-figures "
                       "--schedule parallel --seed 1" + (" --epochs 2 --evaluations 40"
                                                         if cfg.quick else ""),
            "repeats": cfg.scaling_repeats, "slopes_fit_from_n": min(r["n"] for r in big),
            "rows": rows, "slopes": slopes, "local_slopes": local}
