"""Golden outputs: record what runs produce, then check that a refactoring left them unchanged.

    python -m benchmarks.golden record DIR [--quick]
    python -m benchmarks.golden compare DIR [--quick]

Each case runs the tree's own command line in a fresh interpreter (`mapp run`, or
`mapp-coordinator` with agent and tracker processes around a router): the paper scenarios at a
small budget, both schedules, both transports, and tracked executions. What is kept of a case:
plan.json byte for byte (its sha256), the exit code, and the deterministic part of report.json
(costs, history, the dense check, the execution's metrics; not wall or CPU times, process ids,
message counts). `compare` reruns every case and lists the differences; exit 1 if any.

A planner change is meant to change plans: this is a tool to re-check a refactoring, over more
cases than the suite's own stored hashes (tests/test_golden_plans.py, tests/golden_plans.json).
"""
from __future__ import annotations

import argparse
import hashlib
import json
import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SCENARIOS = ("scenario1-2", "scenario1-4", "scenario1-8", "scenario2", "scenario3")
BUDGET = ("--seed", "1", "--epochs", "2", "--evaluations", "200")
TIMEOUT_S = 600


def cases(quick: bool) -> list[dict]:
    """name, kind (run | cluster) and the command's arguments."""
    out = []
    scenarios = SCENARIOS[:2] if quick else SCENARIOS
    for scenario in scenarios:
        for schedule in ("ring", "parallel"):
            for transport in ("inprocess", "zenoh"):
                out.append({"name": f"{scenario}-{schedule}-{transport}", "kind": "run",
                            "args": [scenario, *BUDGET, "--schedule", schedule, "--transport",
                                     transport, "--no-track"]})
    for transport in ("inprocess", "zenoh"):
        out.append({"name": f"tracked-scenario1-4-{transport}", "kind": "run",
                    "args": ["scenario1-4", *BUDGET, "--transport", transport]})
        out.append({"name": f"tracked-worst-scenario1-2-{transport}", "kind": "run",
                    "args": ["scenario1-2", *BUDGET, "--transport", transport,
                             "--disturbance", "0.01", "--disturbance-mode", "worst",
                             "--schedule-keeping"]})
    out.append({"name": "refused-scenario1-2", "kind": "run",
                "args": ["scenario1-2", *BUDGET, "--transport", "inprocess",
                         "--disturbance", "0.09"]})
    out.append({"name": "cluster-tracked-scenario1-2", "kind": "cluster", "robots": 2,
                "args": ["scenario1-2", *BUDGET, "--schedule", "parallel"]})
    return out


def _env() -> dict:
    path = [str(ROOT)] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]
    return {**os.environ, "PYTHONPATH": os.pathsep.join(path)}


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def run_case(case: dict, out: Path) -> int:
    args = [*case["args"], "--out", str(out), "--no-figures"]
    if case["kind"] == "run":
        done = subprocess.run([sys.executable, "-m", "coordinator.cli", "run", *args], cwd=ROOT,
                              env=_env(), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                              text=True, timeout=TIMEOUT_S)
        return done.returncode
    endpoint = f"tcp/127.0.0.1:{_free_port()}"
    run_id = f"golden-{os.getpid()}"
    common = ["--connect", endpoint, "--run-id", run_id]
    coordinator = subprocess.Popen(
        [sys.executable, "-m", "coordinator.cluster", *args, "--mode", "router", "--listen",
         endpoint, "--run-id", run_id], cwd=ROOT, env=_env(), stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL, start_new_session=True)
    workers = []
    try:
        time.sleep(1.0)   # the coordinator is the router: let it listen first
        for module in ("agent_worker.agent_service", "agent_worker.tracker_service"):
            workers += [subprocess.Popen([sys.executable, "-m", module, *common], cwd=ROOT,
                                         env=_env(), stdout=subprocess.DEVNULL,
                                         stderr=subprocess.DEVNULL, start_new_session=True)
                        for _ in range(case["robots"])]
        return coordinator.wait(timeout=TIMEOUT_S)
    finally:
        for proc in [coordinator, *workers]:
            if proc.poll() is None:
                proc.terminate()
        for proc in [coordinator, *workers]:
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=5)


_REPORT_KEYS = ("format", "scenario", "seed", "schedule", "transport", "feasible", "cost",
                "violation", "epochs", "epochs_to_feasible", "evaluations", "sum_length_m",
                "robots", "dense_check", "failures")
_EXECUTION_DROP = ("trackers", "poses_streamed")


def digest(out: Path, code: int) -> dict:
    """What must not change: plan bytes, exit code, the deterministic part of the report."""
    entry = {"exit": code}
    plan = out / "plan.json"
    entry["plan_sha256"] = (hashlib.sha256(plan.read_bytes()).hexdigest()
                            if plan.exists() else None)
    report_file = out / "report.json"
    if not report_file.exists():
        entry["report"] = None
        return entry
    report = json.loads(report_file.read_text())
    kept = {k: report.get(k) for k in _REPORT_KEYS}
    kept["history"] = [{k: v for k, v in h.items() if k != "wall_s"}
                       for h in report.get("history", [])]
    execution = report.get("execution")
    if isinstance(execution, dict):
        execution = {k: v for k, v in execution.items() if k not in _EXECUTION_DROP}
    kept["execution"] = execution
    entry["report"] = kept
    return entry


def record_all(quick: bool, only: str | None = None) -> dict:
    results = {}
    with tempfile.TemporaryDirectory(prefix="mapp-golden-") as tmp:
        for case in cases(quick):
            if only and only not in case["name"]:
                continue
            out = Path(tmp) / case["name"]
            began = time.perf_counter()
            code = run_case(case, out)
            results[case["name"]] = digest(out, code)
            print(f"{case['name']}: exit {code}, {time.perf_counter() - began:.1f} s",
                  file=sys.stderr, flush=True)
    return results


def differences(old, new, where: str = "") -> list[str]:
    if isinstance(old, dict) and isinstance(new, dict):
        out = []
        for k in sorted(set(old) | set(new)):
            out += differences(old.get(k), new.get(k), f"{where}.{k}" if where else k)
        return out
    if isinstance(old, list) and isinstance(new, list) and len(old) == len(new):
        out = []
        for i, (a, b) in enumerate(zip(old, new)):
            out += differences(a, b, f"{where}[{i}]")
        return out
    return [] if old == new else [f"{where}: {old!r} -> {new!r}"[:300]]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.golden", description=__doc__)
    p.add_argument("action", choices=["record", "compare"])
    p.add_argument("dir", help="folder of golden.json")
    p.add_argument("--quick", action="store_true", help="two scenarios instead of five")
    p.add_argument("--only", metavar="TEXT", help="only the cases whose name contains TEXT "
                   "(record: replaces just those in golden.json)")
    args = p.parse_args(argv)
    path = Path(args.dir) / "golden.json"
    results = record_all(args.quick, args.only)
    if args.action == "record":
        path.parent.mkdir(parents=True, exist_ok=True)
        kept = json.loads(path.read_text()) if args.only and path.exists() else {}
        path.write_text(json.dumps({**kept, **results}, indent=1, sort_keys=True) + "\n")
        print(f"recorded {len(results)} cases in {path}")
        return 0
    golden = json.loads(path.read_text())
    diffs = []
    for name, entry in results.items():
        if name not in golden:
            diffs.append(f"{name}: not recorded")
            continue
        diffs += [f"{name}: {d}" for d in differences(golden[name], entry)]
    for line in diffs:
        print(line)
    print(f"{len(results)} cases, {len(diffs)} differences")
    return 1 if diffs else 0


if __name__ == "__main__":
    sys.exit(main())
