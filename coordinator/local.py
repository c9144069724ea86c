"""Local agent processes for `mapp run`: fresh interpreters, supervised, never left behind."""
from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Callable


class AgentSupervisor:
    """Starts `mapp-agent` processes and restarts one that dies, up to a limit."""

    def __init__(self, endpoint: str, run_id: str, count: int, log_dir: Path, *,
                 max_restarts: int = 3, on_event: Callable[[str], None] | None = None,
                 module: str = "agent_worker.agent_service", extra_args: list[str] | None = None):
        self.endpoint = endpoint
        self.run_id = run_id
        self.log_dir = log_dir
        self.max_restarts = max_restarts
        self.on_event = on_event or (lambda text: None)
        self.module = module
        self.extra_args = extra_args or []
        self.procs: list[subprocess.Popen] = []
        self.restarts = 0
        self.stopping = False
        self.log_dir.mkdir(parents=True, exist_ok=True)
        for k in range(count):
            self.procs.append(self._start(k))

    def _start(self, slot: int) -> subprocess.Popen:
        log = open(self.log_dir / f"{self.module.split('.')[-1]}-{slot}.log", "ab")
        # The workers import the very files this process imported (-P: not the current
        # folder first): a clone's source tree beside an installed copy would otherwise give
        # them other files, and numba's cache, keyed by the source path, would be cold for
        # every worker at once. The current folder stays importable after it (--model).
        root = str(Path(__file__).resolve().parent.parent)
        inherited = [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]
        path = [root, os.getcwd(), *inherited]
        cmd = [sys.executable, "-P", "-m", self.module, "--connect", self.endpoint,
               "--run-id", self.run_id, *self.extra_args]
        env = {**os.environ, "PYTHONUNBUFFERED": "1", "PYTHONPATH": os.pathsep.join(path)}
        # A new session: a terminal's Ctrl-C reaches only `mapp run`, which stops us cleanly.
        proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=log, stderr=log, env=env,
                                start_new_session=True)
        log.close()
        return proc

    def check(self) -> None:
        """Restart agents that died; give up (raise) past max_restarts."""
        if self.stopping:
            return
        for slot, proc in enumerate(self.procs):
            code = proc.poll()
            if code is None:
                continue
            if self.restarts >= self.max_restarts:
                raise RuntimeError(f"local agent {slot} (pid {proc.pid}) exited with code {code}; "
                                   f"{self.restarts} restarts already, giving up. Log: "
                                   f"{self.log_dir}/{self.module.split('.')[-1]}-{slot}.log")
            self.restarts += 1
            self.on_event(f"local agent {slot} (pid {proc.pid}) exited with code {code}; "
                          "restarting it")
            self.procs[slot] = self._start(slot)

    def kill(self, pid: int | None) -> None:
        """End a local agent the coordinator lost (e.g. frozen): `check` then restarts it."""
        for proc in self.procs:
            if proc.pid == pid and proc.poll() is None:
                self.on_event(f"killing unresponsive local agent pid {pid}")
                proc.kill()
                proc.wait(timeout=5.0)

    @property
    def pids(self) -> list[int]:
        return [p.pid for p in self.procs]

    def stop(self, grace: float = 5.0) -> None:
        """Wait for agents told to stop; terminate, then kill whatever remains."""
        self.stopping = True
        deadline = time.monotonic() + grace
        for proc in self.procs:
            try:
                proc.wait(timeout=max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                proc.terminate()
        for proc in self.procs:
            try:
                proc.wait(timeout=2.0)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=5.0)


def workers_problem(count: int) -> str | None:
    """Why `count` local worker processes are more than this machine's memory holds (each
    about the limit `local_worker_bytes`: an agent took 182 MB on 2026-12-22; three quarters
    of the memory at most), or None."""
    from common.world import limits
    each = limits.limit("local_worker_bytes")
    try:
        with open("/proc/meminfo") as info:
            total = next(int(line.split()[1]) * 1024 for line in info
                         if line.startswith("MemTotal:"))
    except (OSError, StopIteration, ValueError):
        return None
    room = int(0.75 * total // each) if each > 0 else count
    if count <= room:
        return None
    return (f"{count} local worker processes (an agent per robot, and a tracker per robot when "
            f"tracked) of about {each / 2 ** 20:.0f} MB each are more than this machine's "
            f"{total / 2 ** 30:.1f} GB hold ({room}); plan with --transport inprocess (and "
            "--no-track), or start the cluster roles on several machines")
