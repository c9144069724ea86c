"""Shared test helpers: running the CLI in a subprocess, finding the processes of a run, and
what several test files of one kind share (deploy/ paths, a scenario document, tracking paths)."""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import time
import tomllib
from importlib.metadata import version
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, settings

from common.planner.coevolution import Coevolution, InProcessPool, run_coevolution
from common.tracking.defaults import DEFAULT_KF
from common.tracking.margins import max_safe_disturbance, r_control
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


def plan_with_motions(plan: dict) -> dict:
    """`plan` with its first robot a diff-drive one whose entry has motions: turns of 0 at its
    start and goal around its drive (so the plan means what it meant)."""
    plan = json.loads(json.dumps(plan))
    plan["scenario"]["robots"][0]["model"] = "diff-drive"
    entry = plan["robots"][0]
    departure = entry.get("departure", 0.0)
    entry["model"] = "diff-drive"
    entry["motions"] = [
        {"kind": "turn", "angle": 0.0, "start": 0.0, "duration": 0.0},
        {"kind": "drive", "direction": "forward", "start": departure,
         "duration": entry["travel_time"], "speed": entry["speed"]},
        {"kind": "turn", "angle": 0.0, "start": departure + entry["travel_time"],
         "duration": 0.0}]
    return plan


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


# --- tracking: the paper's robot and the test paths (the test_tracking_* files) --------------
V, RADIUS, RHO, OMEGA = 0.1, 0.055, 0.1075, 0.8
SIM = settings(max_examples=15, deadline=None, derandomize=True,
               suppress_health_check=[HealthCheck.too_slow])
DU = max_safe_disturbance(DEFAULT_KF, V, RADIUS, RHO)    # the largest disturbance the tube holds
RC = r_control(DEFAULT_KF, DU, V)                        # the tube's radius under it
TOL = 1e-4


def line(x0=0.0, x1=2.0, y=0.0, n=200):
    return np.stack([np.linspace(x0, x1, n), np.full(n, y)], axis=1)


def circle(R, turns=1.0, n_per_turn=800):
    th = np.linspace(0.0, 2 * math.pi * turns, max(int(n_per_turn * turns), 20))
    return np.stack([R * np.sin(th), R * (1 - np.cos(th))], axis=1)  # starts at 0, heading +x


def s_curve():
    """Straight, left arc R=0.2, right arc R=0.3, straight: a planner-like path."""
    a = line(-0.5, 0.0, n=60)[:-1]
    th = np.linspace(0, math.pi / 2, 200)
    b = np.stack([0.2 * np.sin(th), 0.2 * (1 - np.cos(th))], axis=1)
    c0 = b[-1] + np.array([0.3, 0.0])
    th2 = np.linspace(math.pi, math.pi / 2, 300)
    c = np.stack([c0[0] + 0.3 * np.cos(th2), c0[1] + 0.3 * np.sin(th2) - 0.0], axis=1)
    c = c - c[0] + b[-1]
    d = c[-1] + np.stack([np.linspace(0, 0.5, 60), np.zeros(60)], axis=1)
    return np.vstack([a, b[1:], c[1:], d[1:]])
