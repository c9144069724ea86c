"""Running `mapp serve` on the loopback for the service tests: a service process on a free
port with its own state folder, a client in the test process, waits with timeouts."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from contextlib import contextmanager
from pathlib import Path

from common.wire.session import free_port, make_config
from common.wire.zenoh_bus import open_bus
from common.wire.service_protocol import DEFAULT_SERVICE
from coordinator.service.client import Client
from helpers import pid_alive, wait_for


class ServiceProcess:
    def __init__(self, state: Path, agents: int, trackers: int, port: int | None = None):
        self.state, self.agents, self.trackers = state, agents, trackers
        self.port = port or free_port()
        self.endpoint = f"tcp/127.0.0.1:{self.port}"
        self.proc: subprocess.Popen | None = None
        self.log = state.parent / f"serve-{self.port}.log"

    def start(self) -> "ServiceProcess":
        log = open(self.log, "ab")
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "coordinator.cli", "serve", "--listen", self.endpoint,
             "--agents", str(self.agents), "--trackers", str(self.trackers),
             "--state", str(self.state)], stdout=log, stderr=subprocess.STDOUT,
            start_new_session=True)
        log.close()
        return self

    def output(self) -> str:
        return self.log.read_text(errors="replace")

    def worker_pids(self) -> list[int]:
        """The local workers' pids (children of the service process)."""
        out = subprocess.run(["ps", "-o", "pid=", "--ppid", str(self.proc.pid)],
                             capture_output=True, text=True).stdout
        return [int(p) for p in out.split()]

    def kill(self) -> list[int]:
        """SIGKILL the service; the pids of its workers (they end by themselves)."""
        workers = self.worker_pids()
        os.kill(self.proc.pid, signal.SIGKILL)
        self.proc.wait(timeout=10)
        return workers

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            workers = self.worker_pids()
            self.proc.terminate()
            try:
                self.proc.wait(timeout=60)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
            assert wait_for(lambda: not [p for p in workers if pid_alive(p)], 30), \
                "the service's workers outlived it"

    def mapp(self, *args: str, timeout: float = 300) -> subprocess.CompletedProcess:
        return subprocess.run([sys.executable, "-m", "coordinator.cli", *args, "--connect",
                               self.endpoint], capture_output=True, text=True, timeout=timeout)


@contextmanager
def client_of(endpoint: str, service: str = DEFAULT_SERVICE):
    with open_bus(make_config("client", connect=[endpoint])) as bus, \
            Client(bus, service) as client:
        yield client


def wait_for_pool(endpoint: str, agents: int, trackers: int = 0, timeout: float = 120) -> dict:
    """Wait until the service reports that many idle workers; its `jobs` answer."""
    import zenoh
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:   # the service opens its router once its evaluator is loaded
            with client_of(endpoint) as client:
                while time.monotonic() < deadline:
                    if client.wait_service(1.0):
                        answer, _ = client.ask("list", timeout=10)
                        pool = answer["pool"]
                        if pool["agent"][0] >= agents and pool["tracker"][0] >= trackers:
                            return answer
                    time.sleep(0.5)
        except zenoh.ZError:
            time.sleep(0.5)
    raise AssertionError(f"the pool did not get {agents} idle agents in {timeout} s")


def job_state(endpoint: str, job: str) -> dict:
    with client_of(endpoint) as client:
        assert client.wait_service(10)
        answer, _ = client.ask("list", timeout=10)
    return next(j for j in answer["jobs"] if j["id"] == job)
