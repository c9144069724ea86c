"""The profile suite: pyinstrument over `mapp run` and the batched evaluator, summarised."""
from __future__ import annotations

import shutil
import sys
from pathlib import Path

from ..runner import REPO
from .config import BenchConfig
from .evaluator_speed import evaluator_setup
from .mapp_runs import budget_args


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
    code = (f"import json, sys; from benchmarks.suites.profiling import {fn}; "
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
        argv = ["run", name, "--no-track", *extra, "--out", str(out), *budget_args(cfg)]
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
