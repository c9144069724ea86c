"""A warm worker of `mapp serve`'s pool (`mapp-agent --service ID`, `mapp-tracker --service ID`).

It waits in the service's lobby (`mapp/S/pool/<kind>/<worker>`) with its kernels loaded. Told
to `join` a job's run, it serves that run as the worker of one run would (`Worker.serve`: one
robot at a time) until the job lets it go, then says `idle` and waits for the next. It says
`idle` also whenever the service appears, so that a restarted service finds it. It exits when
no service has been there for --idle-timeout seconds, or, started by a service, once that
service process is gone (--parent-pid).
"""
from __future__ import annotations

import os
import socket
import time

from common.process import log
from common.wire import service_protocol as S
from common.wire.bus import Bus
from common.wire.endpoint import Endpoint


JOIN_TIMEOUT_S = 30.0   # a joined run whose coordinator never shows up is given up after this


class Lobby:
    def __init__(self, bus: Bus, service: str, kind: str, worker_id: str, make_service, *,
                 idle_timeout: float = 300.0, parent_pid: int | None = None):
        self.bus = bus
        self.service = service
        self.kind = kind
        self.id = worker_id
        self.make_service = make_service
        self.idle_timeout = idle_timeout
        self.parent_pid = parent_pid
        self.endpoint = Endpoint(bus, service, worker_id)
        self.previous = None      # the worker of the last job (an agent keeps its core)
        self.jobs_served = 0

    def serve(self) -> int:
        ep = self.endpoint
        ep.listen(S.worker_inbox(self.service, self.kind, self.id), "inbox")
        ep.watch(S.service_alive(self.service), "service")
        token = ep.announce(S.worker_alive(self.service, self.kind, self.id))
        try:
            return self._loop()
        finally:
            token.undeclare()
            ep.close()

    def _loop(self) -> int:
        service_up = False
        alone_since = time.monotonic()
        while True:
            if self.parent_pid is not None and os.getppid() != self.parent_pid:
                log(f"{self.kind} {self.id}: the service that started it is gone, exiting")
                return 0
            item = self.endpoint.receive(0.5)
            if item is None:
                if not service_up and time.monotonic() - alone_since > self.idle_timeout:
                    log(f"{self.kind} {self.id}: no service {self.service!r} for "
                        f"{self.idle_timeout:.0f} s, exiting")
                    return 0
                continue
            if item.tag == "service":
                service_up = bool(item.alive)
                alone_since = time.monotonic()
                if service_up:
                    self._idle()
                continue
            if item.msg["type"] == "join":
                self._join(item.msg)
                alone_since = time.monotonic()
            elif item.msg["type"] == "stop":
                log(f"{self.kind} {self.id}: stop ({item.msg['reason']})")
                return 0
            else:
                self.endpoint.drop(f"unexpected {item.msg['type']}")

    def _join(self, msg: dict) -> None:
        run = msg["job_run"]
        if not run.startswith(f"{self.service}/job/"):
            self.endpoint.drop("join of a run outside the service")
            return
        worker = self.make_service(self.bus, run, self.id, self.previous)
        worker.idle_timeout = min(worker.idle_timeout, JOIN_TIMEOUT_S)
        worker.serve()
        self.previous = worker
        self.jobs_served += 1
        self._idle()

    def _idle(self) -> None:
        self.endpoint.send(S.service_inbox(self.service), "idle", kind=self.kind,
                           pid=os.getpid(), host=socket.gethostname(),
                           jobs_served=self.jobs_served)
