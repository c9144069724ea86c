"""The service's warm pool: every `mapp-agent --service` and `mapp-tracker --service` there
is (by their lobby tokens), which are idle (they said so), and which job each is lent to.

A job is lent its workers all at once (`lend`), or waits; a job that loses one, or needs its
trackers, asks for more (`want`), lent as soon as enough are idle. Only the service's main
thread sends (`fulfil`); job threads only ask.
"""
from __future__ import annotations

import threading
from dataclasses import dataclass

from common.wire import service_protocol as S
from common.wire.endpoint import Endpoint


@dataclass
class Warm:
    id: str
    kind: str
    idle: bool = False
    job: str | None = None
    pid: int | None = None
    host: str | None = None


@dataclass
class Want:
    job: str
    run: str
    kind: str
    count: int


class WarmPool:
    def __init__(self, endpoint: Endpoint, service: str):
        self.endpoint = endpoint
        self.service = service
        self.lock = threading.Lock()
        self.workers: dict[str, Warm] = {}
        self.wants: list[Want] = []

    # --- what the main thread hears ---------------------------------------------------------
    def on_liveliness(self, key: str, alive: bool) -> Warm | None:
        """A lobby token came or went; the worker that went, if it was known."""
        kind, worker = key.split("/")[-3], key.split("/")[-2]
        with self.lock:
            if alive:
                self.workers.setdefault(worker, Warm(worker, kind))
                return None
            return self.workers.pop(worker, None)

    def on_idle(self, msg: dict) -> None:
        with self.lock:
            w = self.workers.setdefault(msg["sender"], Warm(msg["sender"], msg["kind"]))
            w.idle, w.job, w.pid, w.host = True, None, msg["pid"], msg["host"]

    # --- counts -----------------------------------------------------------------------------
    def count(self, kind: str, *, idle: bool = False) -> int:
        with self.lock:
            return sum(w.kind == kind and (w.idle or not idle) for w in self.workers.values())

    def lent_to(self, job: str) -> list[Warm]:
        with self.lock:
            return [w for w in self.workers.values() if w.job == job]

    # --- lending ----------------------------------------------------------------------------
    def lend(self, job: str, run: str, kind: str, count: int) -> bool:
        """Lend `count` idle workers of `kind` to the job (all or none): each is told to join
        the job's run. Main thread only."""
        with self.lock:
            idle = [w for w in self.workers.values() if w.kind == kind and w.idle][:count]
            if len(idle) < count:
                return False
            for w in idle:
                w.idle, w.job = False, job
        for w in idle:
            self.endpoint.send(S.worker_inbox(self.service, kind, w.id), "join", job_run=run,
                               job=job)
        return True

    def want(self, job: str, run: str, kind: str, count: int = 1) -> None:
        """Ask for `count` more workers for a running job (any thread)."""
        with self.lock:
            self.wants.append(Want(job, run, kind, count))

    def fulfil(self) -> None:
        """Lend what running jobs asked for, first asked first (main thread)."""
        with self.lock:
            wants, self.wants = self.wants, []
        left, blocked = [], set()   # first come first served, for each kind
        for want in wants:
            if want.kind in blocked or not self.lend(want.job, want.run, want.kind, want.count):
                left.append(want)
                blocked.add(want.kind)
        with self.lock:
            self.wants = left + self.wants

    def forget(self, job: str) -> None:
        """The job ended: nothing more is lent to it (its workers say idle as they come back)."""
        with self.lock:
            self.wants = [w for w in self.wants if w.job != job]
