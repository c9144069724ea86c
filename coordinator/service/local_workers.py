"""The warm workers `mapp serve --agents K --trackers T` starts on its own machine: fresh
interpreters in the service's lobby, restarted when one dies, ended with the service (and
ending by themselves if the service process is killed: --parent-pid)."""
from __future__ import annotations

import os
from pathlib import Path

from coordinator.local import AgentSupervisor

MODULES = {"agent": "agent_worker.agent_service", "tracker": "agent_worker.tracker_service"}
RESTARTS_PER_WORKER = 20     # a worker that keeps dying is given up on after this


class LocalWorkers:
    def __init__(self, service: str, endpoint: str, counts: dict[str, int], logs: Path, *,
                 config: str | None = None, on_event=None):
        self.service, self.endpoint, self.counts, self.logs = service, endpoint, counts, logs
        self.config = config
        self.on_event = on_event or (lambda text: None)
        self.supervisors: list[AgentSupervisor] = []

    def start(self) -> None:
        extra = ["--service", self.service, "--parent-pid", str(os.getpid())]
        if self.config:
            extra += ["--config", self.config]
        for kind, count in self.counts.items():
            if count > 0:
                self.supervisors.append(AgentSupervisor(
                    self.endpoint, "default", count, self.logs, module=MODULES[kind],
                    extra_args=extra, max_restarts=RESTARTS_PER_WORKER * count,
                    on_event=lambda text, kind=kind: self.on_event(text.replace("agent", kind))))

    def check(self) -> None:
        """Restart the workers that died (a supervisor past its restarts stops restarting)."""
        for sup in self.supervisors:
            try:
                sup.check()
            except RuntimeError as exc:
                self.on_event(f"{exc}; not restarting local {sup.module} workers any more")
                sup.stopping = True

    def kill(self, pid: int) -> None:
        for sup in self.supervisors:
            sup.kill(pid)

    def pids(self) -> list[int]:
        return [pid for sup in self.supervisors for pid in sup.pids]

    def stop(self) -> None:
        for sup in self.supervisors:
            sup.stop(grace=0.0)
