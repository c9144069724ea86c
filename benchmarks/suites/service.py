"""The service suite: `mapp serve` with a warm pool, against the numbers of its issue.

    python -m benchmarks --only service          # alone, and it prints its numbers

- latency: submit to plan of scenario1-8 (--no-track) through a warm 8-agent service, both
  schedules (the client in this process: submit, follow, fetch), and the CLI's `mapp submit
  --wait` around it;
- scaling: the 64-robot scaling scenario (parallel) through a warm pool of 64 agents;
- clients: 50 jobs from 4 clients at once: none lost or duplicated, the service's memory;
- restart: SIGKILL in the middle of a job, restart: every job finishes, the interrupted plan
  equals the uninterrupted one;
- agent loss: an agent killed in the middle of a job is replaced, the plan unchanged.
"""
from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from pathlib import Path

from ..runner import REPO, descendants
from .config import BenchConfig, stats


class Served:
    """A `mapp serve` process of the suite on a free loopback port."""

    def __init__(self, cfg: BenchConfig, name: str, agents: int, trackers: int = 0,
                 port: int | None = None):
        from common.wire.session import free_port
        self.state = cfg.workdir / "service" / name
        self.agents, self.trackers = agents, trackers
        self.port = port or free_port()
        self.endpoint = f"tcp/127.0.0.1:{self.port}"
        self.proc = None

    def start(self, timeout: float = 900.0) -> float:
        """Start it and wait for the whole pool to be idle; the seconds that took."""
        began = time.perf_counter()
        self.state.mkdir(parents=True, exist_ok=True)
        log = open(self.state.parent / f"{self.state.name}-{self.port}.log", "ab")
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "coordinator.cli", "serve", "--listen", self.endpoint,
             "--agents", str(self.agents), "--trackers", str(self.trackers), "--state",
             str(self.state)], stdout=log, stderr=subprocess.STDOUT, cwd=REPO,
            start_new_session=True)
        log.close()
        self.wait_pool(self.agents, timeout)
        return time.perf_counter() - began

    def wait_pool(self, agents: int, timeout: float) -> None:
        import zenoh
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            try:
                with client(self.endpoint) as c:
                    while time.monotonic() < deadline:
                        if c.wait_service(1.0) and c.ask("list", timeout=30)[0]["pool"][
                                "agent"][0] >= agents:
                            return
                        time.sleep(0.5)
            except zenoh.ZError:
                time.sleep(0.5)
        raise RuntimeError(f"the service's pool did not reach {agents} idle agents")

    def rss_mb(self) -> float:
        return _status_kb(self.proc.pid, "VmRSS") / 1024

    def tree_pss_mb(self) -> float:
        """The proportional memory of the service and all its workers (shared pages split)."""
        return sum(_rollup_kb(p, "Pss") for p in [self.proc.pid, *descendants(self.proc.pid)]
                   ) / 1024

    def kill(self) -> None:
        workers = descendants(self.proc.pid)
        os.kill(self.proc.pid, signal.SIGKILL)
        self.proc.wait(timeout=10)
        _wait(lambda: not any(os.path.exists(f"/proc/{p}") and _status_kb(p, "VmRSS")
                              for p in workers), 30)

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=60)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()


def _status_kb(pid: int, field: str) -> float:
    try:
        for line in open(f"/proc/{pid}/status"):
            if line.startswith(field + ":"):
                return float(line.split()[1])
    except OSError:
        pass
    return 0.0


def _rollup_kb(pid: int, field: str) -> float:
    try:
        for line in open(f"/proc/{pid}/smaps_rollup"):
            if line.startswith(field + ":"):
                return float(line.split()[1])
    except OSError:
        pass
    return 0.0


def _wait(predicate, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.2)
    return predicate()


@contextmanager
def client(endpoint: str):
    from common.wire.session import make_config
    from common.wire.zenoh_bus import open_bus
    from common.wire.service_protocol import DEFAULT_SERVICE
    from coordinator.service.client import Client
    with open_bus(make_config("client", connect=[endpoint])) as bus, \
            Client(bus, DEFAULT_SERVICE) as c:
        yield c


def job_of(scenario, *, figures: bool = False) -> dict:
    return {"scenario": scenario.to_dict(), "options": {"figures": figures, "track": None}}


def run_job(endpoint: str, scenario, timeout: float = 900.0) -> dict:
    """Submit, follow, fetch: the seconds from submit to the files, the plan, the report."""
    with client(endpoint) as c:
        if not c.wait_service(30):
            raise RuntimeError("no service")
        began = time.perf_counter()
        job = c.ask("submit", **job_of(scenario))[0]["job"]
        c.follow(job, lambda msg: None, timeout=timeout)
        outcome, files = c.result(job)
        seconds = time.perf_counter() - began
    return {"job": job, "s": seconds, "state": outcome["state"],
            "plan": files.get("plan.json", b"").decode(),
            "report": json.loads(files["report.json"]) if "report.json" in files else {}}


def reference(scenario) -> str:
    """plan.json's text of the in-process reference driver (what `mapp run` writes)."""
    from common.planner.coevolution import Coevolution, InProcessPool, run_coevolution
    from common.plans.plan import json_text
    from coordinator.outputs import build_plan
    return json_text(build_plan(run_coevolution(Coevolution(scenario), InProcessPool(scenario))))


def service(cfg: BenchConfig) -> dict:
    from common.world.scenario import load_scenario
    shutil.rmtree(cfg.workdir / "service", ignore_errors=True)
    out: dict = {"free_memory_gb_before": _free_gb()}
    served = Served(cfg, "warm", agents=4 if cfg.quick else 8)
    try:
        out["start_s"] = served.start()
        out["latency"] = latency(cfg, served, load_scenario)
        out["clients"] = many_clients(cfg, served, load_scenario)
        out["agent_loss"] = agent_loss(cfg, served, load_scenario)
    finally:
        served.stop()
    out["restart"] = restart(cfg, load_scenario)
    out["scaling"] = scaling(cfg)
    for line in summary_lines(out):
        cfg.note(line)
    return out


def latency(cfg: BenchConfig, served: Served, load_scenario) -> dict:
    name = "scenario1-2" if cfg.quick else "scenario1-8"
    budget = {"epochs": 2, "evaluations": 40} if cfg.quick else {}
    rows = {}
    for schedule in ("ring", "parallel"):
        scenario = load_scenario(name).with_planner(seed=1, schedule=schedule, **budget)
        run_job(served.endpoint, scenario)       # the pool's agents take this scenario once
        runs = [run_job(served.endpoint, scenario) for _ in range(cfg.repeats)]
        epochs = [r["report"]["history"][-1]["wall_s"] for r in runs]
        rows[schedule] = {"submit_to_plan_s": stats(r["s"] for r in runs),
                          "epochs_s": stats(epochs), "feasible": [r["report"]["feasible"]
                                                                  for r in runs]}
        cfg.note(f"latency {name} {schedule}: submit to plan "
                 f"{rows[schedule]['submit_to_plan_s']['median']:.2f} s (median of "
                 f"{len(runs)}), its epochs {rows[schedule]['epochs_s']['median']:.2f} s")
    cli_out = cfg.workdir / "service" / "cli"
    began = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "coordinator.cli", "submit", name,
                           "--no-track", "--no-figures", "--wait", "-o", str(cli_out),
                           "--connect", served.endpoint, *sum((
                               [f"--{k}", str(v)] for k, v in budget.items()), [])],
                          capture_output=True, text=True, cwd=REPO, timeout=900)
    rows["cli_submit_wait_s"] = time.perf_counter() - began
    rows["cli_returncode"] = proc.returncode
    return {"scenario": name, **rows}


def many_clients(cfg: BenchConfig, served: Served, load_scenario) -> dict:
    jobs, clients = (4, 2) if cfg.quick else (50, 4)
    names = ("scenario1-2", "scenario1-4")
    scenarios = [load_scenario(names[k % 2]).with_planner(seed=k + 1, epochs=3,
                                                          evaluations=200)
                 for k in range(jobs)]
    memory: list[tuple[int, float]] = []
    done: list[dict] = []
    lock = threading.Lock()

    def one_client(ids: list[int]) -> None:
        for k in ids:
            result = run_job(served.endpoint, scenarios[k])
            with lock:
                done.append({"k": k, **result})
                memory.append((len(done), served.rss_mb()))

    began = time.perf_counter()
    with ThreadPoolExecutor(clients) as pool:
        list(pool.map(one_client, [list(range(c, jobs, clients)) for c in range(clients)]))
    wall = time.perf_counter() - began
    ids = [d["job"] for d in done]
    seeds_ok = all(d["report"].get("seed") == scenarios[d["k"]].planner.seed for d in done)
    quarter = max(len(memory) // 4, 1)
    early = stats(m for _, m in memory[quarter:2 * quarter])   # after the first jobs
    late = stats(m for _, m in memory[-quarter:])
    return {"jobs": jobs, "clients": clients, "wall_s": wall, "completed": len(done),
            "done": sum(d["state"] == "done" for d in done), "unique_ids": len(set(ids)),
            "seeds_match": seeds_ok, "service_rss_mb": memory,
            "rss_second_quarter_mb": early["median"], "rss_last_quarter_mb": late["median"],
            "rss_growth_after_first_mb": late["median"] - early["median"]}


def agent_loss(cfg: BenchConfig, served: Served, load_scenario) -> dict:
    """A job with one robot per agent of the pool, so that whichever agent is killed, it was
    planning a robot of the job."""
    scenario = load_scenario("scenario1-4" if cfg.quick else "scenario1-8").with_planner(
        seed=6, epochs=6 if cfg.quick else 20, evaluations=300 if cfg.quick else 1000)
    holder: dict = {}
    thread = threading.Thread(target=lambda: holder.update(run_job(served.endpoint, scenario)))
    thread.start()
    with client(served.endpoint) as c:
        c.wait_service(30)
        _wait(lambda: any(j["state"] == "running" and j["epoch"] >= 1
                          for j in c.ask("list")[0]["jobs"]), 300)
    agents = [p for p in descendants(served.proc.pid) if _is_agent(p)]
    victim = agents[0] if agents else None
    if victim:
        os.kill(victim, signal.SIGKILL)
    thread.join(timeout=900)
    served.wait_pool(served.agents, 300)
    events = holder.get("report", {}).get("events", [])
    return {"killed_pid": victim, "state": holder.get("state"),
            "lost_events": [e for e in events if "lost" in e],
            "plan_equals_uninterrupted": holder.get("plan") == reference(scenario)}


def _is_agent(pid: int) -> bool:
    try:
        return b"agent_service" in open(f"/proc/{pid}/cmdline", "rb").read()
    except OSError:
        return False


def restart(cfg: BenchConfig, load_scenario) -> dict:
    served = Served(cfg, "restart", agents=4)
    long = load_scenario("scenario1-4").with_planner(
        seed=5, epochs=6 if cfg.quick else 40, evaluations=300 if cfg.quick else 1000)
    short = load_scenario("scenario1-2").with_planner(seed=7, epochs=3, evaluations=300)
    try:
        served.start()
        with client(served.endpoint) as c:
            c.wait_service(30)
            first = c.ask("submit", **job_of(long))[0]["job"]
            second = c.ask("submit", **job_of(short))[0]["job"]
            _wait(lambda: _listed(c, first)["epoch"] >= 2, 300)
            killed_at = _listed(c, first)["epoch"]
        served.kill()
        served = Served(cfg, "restart", agents=4, port=served.port)
        served.start()
        results = {}
        for job in (first, second):
            with client(served.endpoint) as c:
                c.wait_service(30)
                c.follow(job, lambda msg: None, timeout=900)
                results[job] = c.result(job)
    finally:
        served.stop()
    plan1 = results[first][1]["plan.json"].decode()
    return {"killed_at_epoch": killed_at, "states": [results[j][0]["state"] for j in results],
            "interrupted_plan_equals_uninterrupted": plan1 == reference(long),
            "queued_plan_equals": results[second][1]["plan.json"].decode() == reference(short)}


def _listed(c, job: str) -> dict:
    return next(j for j in c.ask("list")[0]["jobs"] if j["id"] == job)


def scaling(cfg: BenchConfig) -> dict:
    from ..scenarios import write_generated
    from common.world.scenario import load_scenario
    n = 2 if cfg.quick else 64
    path = write_generated(n, cfg.workdir / "scenarios")
    scenario = load_scenario(str(path)).with_planner(
        seed=1, schedule="parallel", **({"epochs": 2, "evaluations": 40} if cfg.quick else {}))
    served = Served(cfg, f"scaling{n}", agents=n)
    try:
        start_s = served.start(timeout=1800)
        memory = served.tree_pss_mb()
        first = run_job(served.endpoint, scenario, timeout=1800)
        again = run_job(served.endpoint, scenario, timeout=1800)   # its agents keep their cores
    finally:
        served.stop()
    history = again["report"].get("history") or [{}]
    return {"n": n, "pool_start_s": start_s, "pool_pss_mb": memory,
            "submit_to_plan_s": again["s"], "epochs_s": history[-1].get("wall_s"),
            "first_job": {"submit_to_plan_s": first["s"], "epochs_s": (
                first["report"].get("history") or [{}])[-1].get("wall_s")},
            "same_plan_twice": first["plan"] == again["plan"],
            "epochs": len(history) - 1, "feasible": again["report"].get("feasible")}


def _free_gb() -> float | None:
    try:
        for line in open("/proc/meminfo"):
            if line.startswith("MemAvailable:"):
                return float(line.split()[1]) / 1024 / 1024
    except OSError:
        pass
    return None


def summary_lines(out: dict) -> list[str]:
    """The suite's numbers against the issue's, as lines (also printed)."""
    lat, sc, cl, rs, al = (out[k] for k in ("latency", "scaling", "clients", "restart",
                                            "agent_loss"))
    ring, par = lat["ring"]["submit_to_plan_s"]["median"], lat["parallel"][
        "submit_to_plan_s"]["median"]
    return [
        f"submit to plan, {lat['scenario']}, warm: ring {ring:.2f} s, parallel {par:.2f} s "
        f"(target <= 3 s); mapp submit --wait (the CLI) {lat['cli_submit_wait_s']:.2f} s",
        f"{sc['n']} robots through a warm pool of {sc['n']} agents: {sc['epochs']} epochs in "
        f"{sc['epochs_s']:.1f} s, submit to plan {sc['submit_to_plan_s']:.1f} s (target < 60 s;"
        + (f" the pool's first job: {sc['first_job']['epochs_s']:.1f} s and "
           f"{sc['first_job']['submit_to_plan_s']:.1f} s" if "first_job" in sc else
           " the pool's first job") + "); the pool took "
        f"{sc['pool_start_s']:.0f} s to start, {sc['pool_pss_mb'] / 1024:.1f} GB",
        f"{cl['jobs']} jobs from {cl['clients']} clients: {cl['done']} done, "
        f"{cl['unique_ids']} distinct ids, seeds match {cl['seeds_match']}, the service's "
        f"memory (median RSS) {cl.get('rss_second_quarter_mb') or 0:.0f} MB in the second "
        f"quarter of the jobs, {cl.get('rss_last_quarter_mb') or 0:.0f} MB in the last",
        f"SIGKILL at epoch {rs['killed_at_epoch']}, restart: {rs['states']}, interrupted plan "
        f"equals the uninterrupted one: {rs['interrupted_plan_equals_uninterrupted']}",
        f"agent {al['killed_pid']} killed mid-job: {al['state']}, {len(al['lost_events'])} "
        f"lost event(s), plan unchanged: {al['plan_equals_uninterrupted']}",
    ]
