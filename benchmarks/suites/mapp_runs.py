"""Measured `mapp run`s for the suites: one run summarised (time, memory, traffic), repeats
aggregated, runs two at a time."""
from __future__ import annotations

import shutil
import statistics
import sys
from pathlib import Path

from ..runner import RunMeasure, mapp_command, run_measured
from .config import BenchConfig, stats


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


def mapp_run(cfg: BenchConfig, tag: str, args: list[str], *, counted: bool = False) -> dict:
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


def budget_args(cfg: BenchConfig) -> list[str]:
    return ["--epochs", "2", "--evaluations", "40"] if cfg.quick else []


_AGG = ("wall_s", "cpu_s", "planning_s", "startup_teardown_s", "wall_per_epoch_s", "evals_per_s",
        "agent_cpu_s", "cost", "tree_maxrss_mb")


def aggregate(rs: list[dict]) -> dict:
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


def inprocess_run(cfg: BenchConfig, suite: str, name: str, seed: int
                   ) -> tuple[RunMeasure, dict, Path]:
    """`mapp run NAME --transport inprocess --no-track` at the paper's budget (quick: tiny):
    its measure, its report ({} if none) and its output folder."""
    out = cfg.workdir / "runs" / f"{suite}-{name}-s{seed}"
    shutil.rmtree(out, ignore_errors=True)
    argv = [*mapp_command(), "run", name, "--transport", "inprocess", "--no-track",
            "--no-figures", "--seed", str(seed), *budget_args(cfg), "--out", str(out)]
    m = run_measured(argv, out)
    return m, m.report or {}, out


def two_at_a_time(case, cases: list) -> list:
    """case(*c) for every c in cases, two at a time (each run is one process on one core)."""
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(max_workers=2) as pool:
        return list(pool.map(lambda c: case(*c), cases))


def sum_length_cm(report: dict) -> float | None:
    return 100.0 * report["sum_length_m"] if report.get("sum_length_m") else None


def run_and_validate(cfg: BenchConfig, tag: str, record: dict, seed: int, timeout_s: float):
    """`mapp run FILE` in-process at the default settings (no tracking, no figures), then
    `mapp validate` on its plan: (the measured run, its report or {}, whether mapp validate
    passed the plan, its output lines)."""
    import subprocess

    out = cfg.workdir / "runs" / f"{tag}-{record['name']}"
    shutil.rmtree(out, ignore_errors=True)
    argv = [*mapp_command(), "run", record["file"], "--transport", "inprocess", "--no-track",
            "--no-figures", "--seed", str(seed), "--out", str(out)]
    m = run_measured(argv, out, timeout_s=timeout_s)
    valid, verdict = False, []
    if (out / "plan.json").exists():
        check = subprocess.run([*mapp_command(), "validate", str(out / "plan.json")],
                               capture_output=True, text=True, timeout=600)
        valid = check.returncode == 0
        verdict = (check.stdout + check.stderr).strip().splitlines()
    return m, m.report or {}, valid, verdict
