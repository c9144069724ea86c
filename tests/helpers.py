"""Shared test helpers: running the CLI in a subprocess, finding the processes of a run."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import time
import tomllib
from importlib.metadata import version
from pathlib import Path

from common.planner.coevolution import Coevolution, InProcessPool, run_coevolution
from common.world.scenario import load_scenario
from coordinator.outputs import build_plan

SMALL = ["--epochs", "3", "--evaluations", "300"]


def mapp(*args: str, timeout: float = 240, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "coordinator.cli", *args], capture_output=True,
                          text=True, timeout=timeout, **kw)


def start_mapp(*args: str, **kw) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "coordinator.cli", *args],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, **kw)


def reference_plan(name: str, seed: int, schedule: str, epochs: int = 3,
                   evaluations: int = 300) -> dict:
    scenario = load_scenario(name).with_planner(seed=seed, schedule=schedule, epochs=epochs,
                                                evaluations=evaluations)
    return build_plan(run_coevolution(Coevolution(scenario), InProcessPool(scenario)))


def read_json(path: Path) -> dict:
    return json.loads(Path(path).read_text())


def processes_with(text: str) -> list[int]:
    """PIDs whose command line contains `text` (our own test process excluded)."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit() or int(entry.name) == os.getpid():
            continue
        try:
            cmd = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        if text in cmd:
            found.append(int(entry.name))
    return found


def pid_alive(pid: int) -> bool:
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return False
    return "State:\tZ" not in status


def wait_for(predicate, timeout: float, step: float = 0.1):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(step)
    return predicate()


def stop_processes(procs) -> None:
    """Terminate, then kill, whatever of `procs` still runs."""
    for p in procs:
        if p.poll() is None:
            p.terminate()
    for p in procs:
        try:
            p.wait(timeout=10)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


# --- deploy/ and the project's metadata (the test_deploy_* files) -----------------------------
ROOT = Path(__file__).resolve().parents[1]
DEPLOY = ROOT / "deploy"
ZENOH_DIR = DEPLOY / "zenoh"


def pyproject() -> dict:
    return tomllib.loads((ROOT / "pyproject.toml").read_text())


def console_scripts() -> set[str]:
    return set(pyproject()["project"]["scripts"])


def zenoh_version() -> str:
    return version("eclipse-zenoh")


def run_command(cmd: list[str], **kw) -> subprocess.CompletedProcess:
    return subprocess.run(cmd, capture_output=True, text=True, timeout=60, **kw)


# --- scenario documents (the test_scenario_* files) ---------------------------------------------
def base_scenario_dict() -> dict:
    """A small valid scenario document: what the loading, refusal and robustness tests start
    from."""
    return {
        "workspace": {"xmin": -1.6, "ymin": -1.0, "xmax": 1.6, "ymax": 1.0},
        "robot_defaults": {"radius": 0.055, "safety_radius": 0.1075, "omega_max": 0.8,
                           "v_pref": 0.1, "v_min": 0.05, "v_max": 0.1},
        "obstacles": [{"polygon": [[-0.2, -0.2], [0.2, -0.2], [0.2, 0.2], [-0.2, 0.2]]}],
        "robots": [
            {"id": "a", "start": [-1.0, -0.5, 0.0], "goal": [1.0, 0.5, 0.0]},
            {"id": "b", "start": [-1.0, 0.5, 0.0], "goal": [1.0, -0.5, 0.0]},
        ],
        "planner": {},
    }
