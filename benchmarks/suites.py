"""The benchmark suites: throughput, e2e, quality, scaling, profile, paper, spread; each returns
a JSON dict."""
from __future__ import annotations

import math
import shutil
import statistics
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .runner import REPO, RunMeasure, mapp_command, run_measured

SUITES = ("throughput", "e2e", "quality", "scaling", "profile", "paper", "spread", "generality")
PAPER_SCENARIOS = ("scenario1-2", "scenario1-4", "scenario1-8", "scenario2", "scenario3")
SCALING_N = (2, 4, 8, 16, 32)


@dataclass
class BenchConfig:
    quick: bool = False
    repeats: int = 3
    scaling_repeats: int | None = None      # default: repeats
    workdir: Path = field(default_factory=lambda: REPO / "out" / "bench")
    log: object = None                      # callable(str) or None

    def note(self, text: str) -> None:
        if self.log:
            self.log(text)


def stats(values) -> dict:
    """Median, min and max of the finite values (None when there are none)."""
    vals = [float(v) for v in values if v is not None and math.isfinite(float(v))]
    if not vals:
        return {"median": None, "min": None, "max": None, "n": 0, "values": []}
    return {"median": statistics.median(vals), "min": min(vals), "max": max(vals),
            "n": len(vals), "values": vals}


# ------------------------------------------------------------------------------- throughput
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

    from .reference import ReferenceProblem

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
        "evaluator one candidate per call; numpy: RobotProblem.evaluate_numpy (the numpy "
        "evaluator the kernels replaced) on the whole population; reference: "
        "benchmarks.reference (one candidate at a time: geomdl evaluate_list on the curve and "
        f"its hodographs, shapely distances, a numpy temporal grid) on {n_ref} candidates of the "
        "same population; in_solver: a whole AgentCore.run (LSHADE-COP + evaluator, the "
        "planner's budget), i.e. evaluations per agent CPU second. Rates are evaluations per "
        "CPU second of this process; every repeat measures all of them side by side.")}
    for name in names:
        sc, refs, others, core, pop, batched, reference = evaluator_setup(name, cfg.quick)
        rows = pop[:n_ref]
        request = EvolveRequest(1, 0, SharedCurve(0, 1, refs[0]),
                                tuple(SharedCurve(j, 1, c) for j, c in others.items()))
        series = {"batched": [], "batched_p1": [], "numpy": [], "reference": [], "in_solver": [],
                  "ratio": [], "ratio_in_solver": []}
        for rep in range(cfg.repeats):
            b, _, _ = _cpu_rate(lambda: batched.evaluate(pop), len(pop), min_cpu, 3)
            npy, _, _ = _cpu_rate(lambda: batched.evaluate_numpy(pop), len(pop), min_cpu / 2, 3)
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


# ------------------------------------------------------------------------------- mapp runs
def _summarise_run(m: RunMeasure) -> dict:
    rep = m.report or {}
    hist = rep.get("history") or []
    epochs = max(len(hist) - 1, 0)
    planning = hist[-1]["wall_s"] if hist else None
    per_epoch = ((hist[-1]["wall_s"] - hist[0]["wall_s"]) / epochs) if epochs else None
    agents = rep.get("agents") or []
    traffic = _traffic(rep, epochs)
    memory = _memory(rep, m)
    phases = m.extra.get("phases") or {}
    return {
        "phases": phases,
        "returncode": m.returncode, "wall_s": m.wall_s, "cpu_s": m.cpu_s,
        "user_s": m.user_s, "sys_s": m.sys_s,
        "report_wall_s": rep.get("wall_s"), "planning_s": planning,
        "startup_teardown_s": (m.wall_s - planning) if planning is not None else None,
        "epochs": epochs, "wall_per_epoch_s": per_epoch,
        "evaluations": rep.get("evaluations"),
        "evals_per_s": (rep["evaluations"] / planning) if planning and rep.get("evaluations")
        else None,
        "agent_cpu_s": sum(float(a.get("cpu_s") or 0.0) for a in agents) if agents else None,
        "feasible": rep.get("feasible"), "cost": rep.get("cost"),
        "violation": rep.get("violation"), "epochs_to_feasible": rep.get("epochs_to_feasible"),
        "tree_maxrss_mb": m.tree_maxrss_mb, "memory": memory, "traffic": traffic,
        "argv": m.argv, "out": m.out,
        "error": None if m.returncode in (0, 3) else m.stderr_tail[-800:],
    }


def _report_counters(rep: dict) -> dict | None:
    """The run's own send counters (report["messages"]: what the coordinator and every agent
    counted as sent), totals over the run, initialisation included."""
    m = rep.get("messages")
    if not isinstance(m, dict) or "coordinator_messages_sent" not in m:
        return None
    return {"messages": m["coordinator_messages_sent"] + m.get("agent_messages_sent", 0),
            "bytes": m.get("coordinator_bytes_sent", 0) + m.get("agent_bytes_sent", 0),
            "epochs_including_init": m.get("epochs_including_init")}


def _traffic(rep: dict, epochs: int) -> dict | None:
    """Messages and bytes per epoch after initialisation.

    Preferred: the per-epoch counts of the benchmarks.zrun subscriber (report["bench_traffic"]),
    which tell initialisation apart; else the run's own send counters (report["messages"]),
    whose totals are spread over all epochs including initialisation; else None. When both
    are there, the report's totals are kept beside the subscriber's as a cross-check.
    """
    counters = _report_counters(rep)
    sub = rep.get("bench_traffic")
    if isinstance(sub, dict):
        per = sub.get("per_epoch") or []
        steady = per[1:epochs + 1] if len(per) > 1 else per
        return {
            "source": "benchmarks.zrun subscriber", "messages": sub.get("messages"),
            "bytes": sub.get("bytes"),
            "messages_per_epoch": (statistics.mean(p["messages"] for p in steady) if steady
                                   else None),
            "bytes_per_epoch": (statistics.mean(p["bytes"] for p in steady) if steady
                                else None),
            "setup_messages": per[0]["messages"] if per else None,
            "setup_bytes": per[0]["bytes"] if per else None,
            "by_class": sub.get("by_class"), "report_counters": counters,
        }
    if counters:
        n = counters.get("epochs_including_init") or (epochs + 1)
        return {"source": "report.messages", "messages": counters["messages"],
                "bytes": counters["bytes"], "messages_per_epoch": counters["messages"] / n,
                "bytes_per_epoch": counters["bytes"] / n, "report_counters": counters}
    return None


def _memory(rep: dict, m: RunMeasure) -> dict:
    """Peak RSS per process: the report's own figures if any, else what was polled outside."""
    agents = rep.get("agents") or []
    own = [a.get("max_rss_mb") or a.get("peak_rss_mb") for a in agents]
    poll = m.memory
    if own and all(v is not None for v in own):
        coord = (rep.get("coordinator") or {}).get("max_rss_mb") or poll.get("coordinator_mb")
        return {"source": "report", "coordinator_mb": coord, "agent_max_mb": max(own),
                "agent_median_mb": statistics.median(own)}
    vals = poll.get("agents_mb") or []
    return {"source": "/proc VmHWM polling", "coordinator_mb": poll.get("coordinator_mb"),
            "agent_max_mb": max(vals) if vals else None,
            "agent_median_mb": statistics.median(vals) if vals else None,
            "processes": poll.get("processes")}


def _mapp_run(cfg: BenchConfig, tag: str, args: list[str], *, counted: bool = False) -> dict:
    out = cfg.workdir / "runs" / tag
    shutil.rmtree(out, ignore_errors=True)
    prefix = [sys.executable, "-m", "benchmarks.zrun"] if counted else mapp_command()
    argv = [*prefix, "run", *args, "--out", str(out)]
    m = run_measured(argv, out)
    s = _summarise_run(m)
    cfg.note(f"{tag}: wall {s['wall_s']:.1f} s, cpu {s['cpu_s']:.1f} s, "
             f"feasible {s['feasible']}, cost {s['cost']}"
             + (f"  [exit {m.returncode}]" if s["error"] else ""))
    return s


def _budget(cfg: BenchConfig) -> list[str]:
    return ["--epochs", "2", "--evaluations", "40"] if cfg.quick else []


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
            args = [name, "--no-track", "--schedule", sched, "--seed", "1", *_budget(cfg)]
            if transport == "inprocess":
                args += ["--transport", "inprocess"]
            if cfg.quick:
                args.append("--no-figures")
            tag = f"e2e-{name}-{sched}-{transport}-{rep + 1}"
            runs.setdefault(key, []).append(_mapp_run(cfg, tag, args))
    table = {}
    for key, rs in runs.items():
        name, sched, transport = key.split("/")
        table[key] = {"scenario": name, "schedule": sched, "transport": transport,
                      **_aggregate(rs), "runs": rs}
    return {"command": "mapp run SCENARIO --no-track --schedule S --seed 1 --out DIR"
                       + (" [quick: --epochs 2 --evaluations 40 --no-figures]"
                          if cfg.quick else ""),
            "configs": table}


_AGG = ("wall_s", "cpu_s", "planning_s", "startup_teardown_s", "wall_per_epoch_s", "evals_per_s",
        "agent_cpu_s", "cost", "tree_maxrss_mb")


def _aggregate(rs: list[dict]) -> dict:
    agg = {k: stats(r.get(k) for r in rs) for k in _AGG}
    for phase in ("start_s", "epoch0_s", "epochs_s", "finish_s", "exit_s"):
        agg["phase_" + phase] = stats((r.get("phases") or {}).get(phase) for r in rs)
    agg["feasible"] = [r.get("feasible") for r in rs]
    agg["errors"] = [r["error"] for r in rs if r.get("error")]
    agg["coordinator_mb"] = stats(r["memory"].get("coordinator_mb") for r in rs)
    agg["agent_max_mb"] = stats(r["memory"].get("agent_max_mb") for r in rs)
    tr = [r["traffic"] for r in rs if r.get("traffic")]
    agg["messages_per_epoch"] = stats(t["messages_per_epoch"] for t in tr)
    agg["bytes_per_epoch"] = stats(t["bytes_per_epoch"] for t in tr)
    agg["traffic_source"] = tr[0]["source"] if tr else None
    agg["memory_source"] = rs[0]["memory"]["source"] if rs else None
    return agg


def quality(cfg: BenchConfig) -> dict:
    name = "scenario1-2" if cfg.quick else "scenario1-8"
    seeds = (1,) if cfg.quick else (1, 2, 3, 4, 5)
    rows = []
    for seed in seeds:
        row = {"seed": seed}
        for sched in ("ring", "parallel"):
            args = [name, "--no-track", "--no-figures", "--schedule", sched, "--seed", str(seed),
                    *_budget(cfg)]
            row[sched] = _mapp_run(cfg, f"quality-{name}-{sched}-s{seed}", args)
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
    from .scenarios import arena, write_generated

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
                    "--seed", "1", *_budget(cfg)]
            runs.append(_mapp_run(cfg, f"scaling-n{n}-{rep + 1}", args, counted=True))
        agg = _aggregate(runs)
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


# ------------------------------------------------------------------------------- profile
_PACKAGES = ("common", "coordinator", "agent_worker", "benchmarks")


def _label(frame) -> str:
    path = (frame.file_path or "").replace("\\", "/")
    rel = path.split("/")[-1]
    for pkg in _PACKAGES:
        marker = f"/{pkg}/"
        if marker in path:
            rel = pkg + "/" + path.rsplit(marker, 1)[1]
            break
    name = f"{frame.class_name}.{frame.function}" if frame.class_name else frame.function
    return f"{name} ({rel}:{frame.line_no})"


def _summarise_session(session, command: str, exit_code: int = 0) -> dict:
    root = session.root_frame()
    total = root.time if root is not None else 0.0
    inclusive: dict[str, float] = {}
    own: dict[str, float] = {}

    def walk(frame, active: frozenset) -> None:
        if frame.is_synthetic:
            return
        key = _label(frame)
        if key not in active:   # recursion: count a function once per stack
            inclusive[key] = inclusive.get(key, 0.0) + frame.time
        child_time = sum(c.time for c in frame.children if not c.is_synthetic)
        own[key] = own.get(key, 0.0) + max(frame.time - child_time, 0.0)
        for child in frame.children:
            walk(child, active | {key})

    if root is not None:
        walk(root, frozenset())

    def project(key: str) -> bool:
        return any(f"({p}/" in key for p in _PACKAGES[:3])

    top_inclusive = sorted(((k, v) for k, v in inclusive.items() if project(k)),
                           key=lambda kv: -kv[1])[:18]
    top_self = sorted(own.items(), key=lambda kv: -kv[1])[:12]

    def rows(items):
        return [{"function": k, "s": v, "pct": 100 * v / total if total else None}
                for k, v in items]

    return {"command": command, "exit": exit_code, "duration_s": total,
            "cpu_s": session.cpu_time, "top_inclusive": rows(top_inclusive),
            "top_self": rows(top_self)}


def profile_mapp(argv: list[str]) -> dict:
    """pyinstrument over `mapp ARGV` in this process; a summary of where the time went."""
    from pyinstrument import Profiler

    from coordinator.cli import main as mapp_main

    profiler = Profiler(interval=0.001)
    profiler.start()
    code = mapp_main(argv)
    return _summarise_session(profiler.stop(), "mapp " + " ".join(argv), code)


def profile_evaluator(argv: list[str]) -> dict:
    """pyinstrument over the batched evaluator alone, in the throughput suite's setting:
    argv = [scenario, calls] evaluates the population `calls` times."""
    from pyinstrument import Profiler

    name, calls = argv[0], int(argv[1])
    *_, pop, batched, _ = evaluator_setup(name, quick=calls < 10)
    profiler = Profiler(interval=0.0005)
    profiler.start()
    for _ in range(calls):
        batched.evaluate(pop)
    return _summarise_session(profiler.stop(), f"RobotProblem.evaluate of robot 0 of {name}, "
                              f"population of {len(pop)}, {calls} calls (throughput setting)")


def _profile_one(argv: list[str], out: Path, fn: str = "profile_mapp") -> dict:
    """profile_mapp in a fresh interpreter, so that it profiles the sources as they are now
    (others edit them while a long benchmark runs) and not the modules this one imported."""
    import json
    import os
    import subprocess

    summary = out.parent / f"{out.name}.profile.json"
    code = (f"import json, sys; from benchmarks.suites import {fn}; "
            f"json.dump({fn}(sys.argv[2:]), open(sys.argv[1], 'w'))")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(REPO)] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p])}
    proc = subprocess.run([sys.executable, "-c", code, str(summary), *argv], cwd=str(REPO),
                          env=env, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                          stderr=subprocess.PIPE)
    try:
        result = json.loads(summary.read_text())
    except (OSError, ValueError):
        result = {"command": "mapp " + " ".join(argv), "exit": proc.returncode,
                  "duration_s": None, "cpu_s": None, "top_inclusive": [], "top_self": []}
    result["stderr_tail"] = proc.stderr.decode(errors="replace")[-1500:]
    return result


def profile(cfg: BenchConfig) -> dict:
    """pyinstrument, in this process, over two runs of scenario1-8 (`mapp run` code):

    * inprocess, ring: every agent in this process, so the profile sees the planner's work;
    * zenoh, parallel: the coordinator's side (agents are other processes): where its wall
      time goes (waiting for agents, acceptance, start-up, outputs and figures).
    """
    import importlib.util
    if importlib.util.find_spec("pyinstrument") is None:
        return {"skipped": "pyinstrument is not installed (pip install pyinstrument)"}
    name = "scenario1-2" if cfg.quick else "scenario1-8"
    runs = {}
    for label, extra in (("inprocess", ["--transport", "inprocess", "--no-figures"]),
                         ("zenoh_coordinator", ["--schedule", "parallel"])):
        out = cfg.workdir / "runs" / f"profile-{label}"
        shutil.rmtree(out, ignore_errors=True)
        argv = ["run", name, "--no-track", *extra, "--out", str(out), *_budget(cfg)]
        cfg.note(f"profile {label}: mapp {' '.join(argv)}")
        runs[label] = _profile_one(argv, out)
    evaluators = ("scenario1-2",) if cfg.quick else ("scenario1-8", "scenario3")
    for sc_name in evaluators:
        label = f"evaluator_{sc_name}"
        cfg.note(f"profile {label}")
        runs[label] = _profile_one([sc_name, "3" if cfg.quick else "60"],
                                   cfg.workdir / "runs" / f"profile-{label}",
                                   fn="profile_evaluator")
    for label, r in runs.items():
        if r["exit"] not in (0, 3):
            cfg.note(f"profile {label}: exit {r['exit']}: " + r["stderr_tail"][-300:])
    return {"profiler": "pyinstrument, 1 ms sampling, main thread", "runs": runs}


# ------------------------------------------------------------------------------- paper
PAPER_LENGTHS_CM = {"scenario1-4": 1202.95, "scenario1-8": 2064.25}  # the paper's reported lengths (docs/method.md)
PAPER_SEEDS = (1, 2, 3, 4, 5)


def _inprocess_run(cfg: BenchConfig, suite: str, name: str, seed: int
                   ) -> tuple[RunMeasure, dict, Path]:
    """`mapp run NAME --transport inprocess --no-track` at the paper's budget (quick: tiny):
    its measure, its report ({} if none) and its output folder."""
    out = cfg.workdir / "runs" / f"{suite}-{name}-s{seed}"
    shutil.rmtree(out, ignore_errors=True)
    argv = [*mapp_command(), "run", name, "--transport", "inprocess", "--no-track",
            "--no-figures", "--seed", str(seed), *_budget(cfg), "--out", str(out)]
    m = run_measured(argv, out)
    return m, m.report or {}, out


def _two_at_a_time(case, cases: list) -> list:
    """case(*c) for every c in cases, two at a time (each run is one process on one core)."""
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(max_workers=2) as pool:
        return list(pool.map(lambda c: case(*c), cases))


def _sum_length_cm(report: dict) -> float | None:
    return 100.0 * report["sum_length_m"] if report.get("sum_length_m") else None


def _paper_case(cfg: BenchConfig, name: str, seed: int) -> dict:
    """One in-process run at the paper's budget, then the dense validator on its plan."""
    import subprocess

    m, rep, out = _inprocess_run(cfg, "paper", name, seed)
    check = subprocess.run([*mapp_command(), "validate", str(out / "plan.json")],
                           capture_output=True, text=True, timeout=600)
    row = {"scenario": name, "seed": seed, "returncode": m.returncode,
           "feasible": rep.get("feasible"), "valid": check.returncode == 0,
           "epochs_to_feasible": rep.get("epochs_to_feasible"),
           "sum_length_cm": _sum_length_cm(rep),
           "cost": rep.get("cost"), "violation": rep.get("violation"),
           "cpu_s": m.cpu_s, "wall_s": m.wall_s,
           "validate": (check.stdout + check.stderr).strip().splitlines()[-1:]}
    cfg.note(f"paper {name} seed {seed}: feasible {row['feasible']}, valid {row['valid']}, "
             f"epoch {row['epochs_to_feasible']}, length {row['sum_length_cm']}, "
             f"cpu {m.cpu_s:.1f} s")
    return row


def paper(cfg: BenchConfig) -> dict:
    """The planning-core acceptance runs: every paper scenario, seeds 1-5, the paper's budget
    (20 epochs x 1000 evaluations, population 9 D), the in-process reference driver; each plan
    is checked by `mapp validate`. Two runs at a time (each is one process on one core)."""
    names = ("scenario1-2",) if cfg.quick else PAPER_SCENARIOS
    seeds = (1,) if cfg.quick else PAPER_SEEDS
    rows = _two_at_a_time(lambda n, s: _paper_case(cfg, n, s),
                          [(n, s) for n in names for s in seeds])
    summary = {}
    for name in names:
        mine = [r for r in rows if r["scenario"] == name]
        lengths = [r["sum_length_cm"] for r in mine if r["feasible"] and r["sum_length_cm"]]
        summary[name] = {
            "runs": len(mine),
            "feasible": sum(bool(r["feasible"]) for r in mine),
            "valid": sum(bool(r["feasible"]) and r["valid"] for r in mine),
            "mean_length_cm": statistics.mean(lengths) if len(lengths) == len(mine) else None,
            "paper_length_cm": PAPER_LENGTHS_CM.get(name),
            "epochs_to_feasible": [r["epochs_to_feasible"] for r in mine],
        }
    return {"command": "mapp run NAME --transport inprocess --no-track --no-figures --seed N; "
                       "mapp validate plan.json",
            "budget": "quick" if cfg.quick else "paper (20 epochs x 1000 evaluations)",
            "rows": rows, "summary": summary}


# ------------------------------------------------------------------------------- spread
SPREAD_SCENARIOS = ("scenario1-4", "scenario1-8")
SPREAD_SEEDS = tuple(range(1, 21))
SPREAD_BLOCK = 5   # the acceptance target averages this many seeds


def _spread_case(cfg: BenchConfig, name: str, seed: int) -> dict:
    m, rep, _ = _inprocess_run(cfg, "spread", name, seed)
    row = {"scenario": name, "seed": seed, "returncode": m.returncode,
           "feasible": rep.get("feasible"), "cost": rep.get("cost"),
           "sum_length_cm": _sum_length_cm(rep),
           "speeds": [r["speed"] for r in rep.get("robots", [])], "cpu_s": m.cpu_s}
    cfg.note(f"spread {name} seed {seed}: length {row['sum_length_cm']}, cost {row['cost']}")
    return row


def spread(cfg: BenchConfig) -> dict:
    """How much the summed path length varies from seed to seed at the paper's budget (ring,
    in-process driver), against the size of the paper-length targets' margins: 20 seeds per
    scenario, and the means of the four blocks of 5 seeds (the targets average seeds 1-5)."""
    names = ("scenario1-2",) if cfg.quick else SPREAD_SCENARIOS
    seeds = (1, 2) if cfg.quick else SPREAD_SEEDS
    rows = _two_at_a_time(lambda n, s: _spread_case(cfg, n, s),
                          [(n, s) for n in names for s in seeds])
    summary = {}
    for name in names:
        feasible = [r for r in rows if r["scenario"] == name and r["feasible"]]
        lengths = [r["sum_length_cm"] for r in feasible]
        costs = [r["cost"] for r in feasible]
        if len(lengths) < 2:
            summary[name] = {"runs": len(seeds), "feasible": len(lengths)}
            continue
        sd = statistics.stdev(lengths)
        paper = PAPER_LENGTHS_CM.get(name)
        summary[name] = {
            "runs": len(seeds), "feasible": len(lengths),
            "mean_length_cm": statistics.mean(lengths), "sd_length_cm": sd,
            "se_length_cm": sd / math.sqrt(len(lengths)),
            "se_block_cm": sd / math.sqrt(SPREAD_BLOCK),
            "median_length_cm": statistics.median(lengths),
            "min_length_cm": min(lengths), "max_length_cm": max(lengths),
            "mean_cost": statistics.mean(costs),
            # block k: the feasible runs of seeds[kB : (k+1)B] (None if none was feasible)
            "block_means_cm": [
                statistics.mean(block) if block else None
                for k in range(0, len(seeds) - SPREAD_BLOCK + 1, SPREAD_BLOCK)
                for block in [[r["sum_length_cm"] for r in feasible
                               if r["seed"] in seeds[k: k + SPREAD_BLOCK]]]],
            "paper_length_cm": paper,
            "at_or_below_paper": (sum(v <= paper for v in lengths) if paper else None),
        }
    return {"command": "mapp run NAME --transport inprocess --no-track --no-figures --seed N",
            "budget": "quick" if cfg.quick else "paper (20 epochs x 1000 evaluations)",
            "schedule": "ring", "rows": rows, "summary": summary}


# ------------------------------------------------------------------------------- generality
GENERALITY_SEED = 1
GENERALITY_TIMEOUT_S = 3600.0


def _generality_case(cfg: BenchConfig, record: dict) -> dict:
    """`mapp run FILE` in-process at the default settings, then `mapp validate` on its plan."""
    import subprocess

    out = cfg.workdir / "runs" / f"generality-{record['name']}"
    shutil.rmtree(out, ignore_errors=True)
    argv = [*mapp_command(), "run", record["file"], "--transport", "inprocess", "--no-track",
            "--no-figures", "--seed", str(GENERALITY_SEED), "--out", str(out)]
    m = run_measured(argv, out, timeout_s=GENERALITY_TIMEOUT_S)
    rep = m.report or {}
    valid, verdict = False, []
    if (out / "plan.json").exists():
        check = subprocess.run([*mapp_command(), "validate", str(out / "plan.json")],
                               capture_output=True, text=True, timeout=600)
        valid = check.returncode == 0
        verdict = (check.stdout + check.stderr).strip().splitlines()
    row = {"name": record["name"], "family": record["family"], "robots": record["robots"],
           "obstacles": record["obstacles"], "arena_m": record["arena_m"],
           "returncode": m.returncode, "feasible": rep.get("feasible"),
           "valid": valid, "solved": bool(rep.get("feasible")) and valid,
           "epochs": rep.get("epochs"), "evaluations": rep.get("evaluations"),
           "epochs_to_feasible": rep.get("epochs_to_feasible"), "cost": rep.get("cost"),
           "violation": rep.get("violation"), "sum_length_m": rep.get("sum_length_m"),
           "cpu_s": m.cpu_s, "wall_s": m.wall_s,
           "violations": [v for v in verdict if v.startswith("violation")][:5],
           "error": None if m.returncode in (0, 3) else m.stderr_tail[-800:]}
    cfg.note(f"generality {record['name']}: solved {row['solved']} (feasible {row['feasible']}, "
             f"valid {valid}), cost {row['cost']}, cpu {m.cpu_s:.1f} s, wall {m.wall_s:.1f} s")
    return row


def generality(cfg: BenchConfig) -> dict:
    """The generality families (benchmarks.generality): every instance certified solvable,
    planned once at the default settings (seed 1, in-process driver), judged by `mapp validate`.
    Quick: the first two instances of each family, still at the default settings."""
    from .generality import write_instances

    records = write_instances(cfg.workdir / "generality", cfg.quick, log=cfg.note)
    rows = generality_rows(cfg, records)
    return {"command": "mapp run FILE --transport inprocess --no-track --no-figures --seed "
                       f"{GENERALITY_SEED}; mapp validate plan.json",
            "budget": "default settings", "instances": "quick" if cfg.quick else "full",
            "manifest": records, "rows": rows, "summary": generality_summary(rows)}


def generality_rows(cfg: BenchConfig, records: list[dict]) -> list[dict]:
    """Every instance planned and judged (_generality_case), two at a time."""
    return _two_at_a_time(lambda rec: _generality_case(cfg, rec), [(r,) for r in records])


def generality_summary(rows: list[dict]) -> dict:
    """Per family: instances, solved, rate, team sizes, CPU and wall time, cost of the solved."""
    from .generality import FAMILIES

    summary = {}
    for family in FAMILIES:
        mine = [r for r in rows if r["family"] == family]
        if not mine:
            continue
        solved = [r for r in mine if r["solved"]]
        summary[family] = {
            "instances": len(mine), "solved": len(solved),
            "rate": len(solved) / len(mine),
            "robots": sorted({r["robots"] for r in mine}),
            "cpu_s": stats(r["cpu_s"] for r in mine),
            "wall_s": stats(r["wall_s"] for r in mine),
            "cost_solved": stats(r["cost"] for r in solved),
            "errors": sum(1 for r in mine if r["error"]),
        }
    return summary
