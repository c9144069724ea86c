"""`mapp serve`'s main loop: it answers clients, keeps the warm pool and the local workers,
and starts queued jobs, first submitted first, as soon as the pool has room for them (several
at once when it has room for several). Only this thread sends to clients and workers; each
job runs in a thread of its own (coordinator.service.job).
"""
from __future__ import annotations

import os
import sys
import threading
import traceback
from pathlib import Path

from common.wire import service_protocol as S
from common.wire.bus import Bus
from common.wire.endpoint import Endpoint

from .job import PROG, Context, JobRunner
from .store import FINISHED, Store
from .warm_pool import WarmPool


def log(text: str) -> None:
    print(f"mapp serve: {text}", file=sys.stderr, flush=True)


class Service:
    def __init__(self, bus: Bus, service: str, state: Path, *, local_workers=None,
                 agent_wait: float = 60.0, max_jobs_listed: int = 1000):
        self.bus, self.service, self.state = bus, service, state
        self.sender = f"service-{os.urandom(4).hex()}"   # a restarted service is a new sender
        self.endpoint = Endpoint(bus, service, self.sender)
        self.store = Store(state)
        self.warm = WarmPool(self.endpoint, service)
        self.local = local_workers          # LocalWorkers or None
        self.runners: dict[str, JobRunner] = {}
        self.watching: dict[str, set[str]] = {}
        self.watch_lock = threading.Lock()
        self.kills: list[int] = []
        self.noted: set[str] = set()        # jobs whose wait for a larger pool was noted
        self.max_jobs_listed = max_jobs_listed
        self.dirty = True                   # something changed that may let a job start
        self.stopping = False
        self.ctx = Context(bus, service, self.sender, self.store, self.warm, state,
                           self._watchers, self._kill_local, agent_wait)

    # --- lifecycle ----------------------------------------------------------------------------
    def serve(self, ready=None) -> int:
        """Run until stopped (KeyboardInterrupt, SIGTERM); `ready()` once clients can submit."""
        ep = self.endpoint
        ep.listen(S.service_inbox(self.service), "inbox")
        ep.watch(S.worker_alive(self.service), "pool")
        ep.watch(S.client_alive(self.service), "client")
        resumed = self.store.recover()
        if resumed:
            log(f"job(s) {', '.join(resumed)} were running: they resume from their checkpoints")
        token = ep.announce(S.service_alive(self.service))
        try:
            if self.local is not None:
                self.local.start()
            if ready is not None:
                ready()
            while not self.stopping:
                self.step(0.05)
        finally:
            for runner in self.runners.values():   # they stay `running`: resumed next time
                runner.stop.set()
            for runner in self.runners.values():
                runner.thread.join(timeout=30.0)
            token.undeclare()
            if self.local is not None:
                self.local.stop()
            ep.close()
            self.store.close()
        return 0

    def step(self, timeout: float) -> None:
        for item in self.endpoint.drain(timeout):
            self._handle(item)
        if self.local is not None:
            kills, self.kills = self.kills, []
            for pid in kills:
                self.local.kill(pid)
            self.local.check()
        self.warm.fulfil()
        self._reap()
        if self.dirty:
            self._dispatch()

    # --- what arrives -------------------------------------------------------------------------
    def _handle(self, item) -> None:
        if item.tag == "pool":
            self.warm.on_liveliness(item.key, bool(item.alive))
            self.dirty = True
        elif item.tag == "client":
            if not item.alive:
                client = item.key.split("/")[-2]
                with self.watch_lock:
                    for clients in self.watching.values():
                        clients.discard(client)
        else:
            msg = item.msg
            handler = {"idle": self._on_idle, "submit": self._submit, "list": self._list,
                       "fetch_result": self._result, "cancel": self._cancel,
                       "watch": self._watch}.get(msg["type"])
            if handler is None:
                self.endpoint.drop(f"unexpected {msg['type']}")
                return
            try:
                handler(msg)
            except Exception:   # one bad request must not take the service down
                log(f"internal error on a {msg['type']} from {msg['sender']}:")
                traceback.print_exc()

    def _reply(self, msg: dict, mtype: str, **body) -> None:
        self.endpoint.send(S.client_inbox(self.service, msg["reply_to"]), mtype,
                           request=msg["request"], **body)

    def _on_idle(self, msg: dict) -> None:
        self.warm.on_idle(msg)
        self.dirty = True

    def _submit(self, msg: dict) -> None:
        from .submission import accept
        try:
            scenario, options, header = accept(msg["scenario"], msg["options"])
        except ValueError as exc:   # ScenarioError: the one-line refusal of `mapp run`
            self._reply(msg, "refused", reason=str(exc), code=2)
            return
        cfg = scenario.planner
        job, new = self.store.submit(msg["request"], scenario.to_dict(), options,
                                     name=scenario.name, robots=len(scenario.robots),
                                     tracked=options["track"] is not None,
                                     epochs=cfg.epochs)
        if new:
            for line in header(job, self.service):
                self.store.add_line(job, line)
            log(f"job {job} queued: {scenario.name}, {len(scenario.robots)} robots")
            self.dirty = True
        self._reply(msg, "submitted", job=job)

    def _list(self, msg: dict) -> None:
        jobs = self.store.jobs()[-self.max_jobs_listed:]
        counts = {kind: [self.warm.count(kind, idle=True), self.warm.count(kind)]
                  for kind in S.KINDS}
        self._reply(msg, "jobs", jobs=[j.summary() for j in jobs], pool=counts)

    def _watch(self, msg: dict) -> None:
        job = self.store.get(msg["job"])
        if job is None:
            self._reply(msg, "refused", reason=f"no job {msg['job']!r}", code=2)
            return
        with self.watch_lock:
            self.watching.setdefault(job.id, set()).add(msg["reply_to"])
        to = S.client_inbox(self.service, msg["reply_to"])
        for n, text, epoch in self.store.lines(job.id, msg["after"]):
            self.endpoint.send(to, "line", job=job.id, n=n, text=text,
                               **({} if epoch is None else {"epoch": epoch}))
        job = self.store.get(job.id)
        if job.state in FINISHED:
            self.endpoint.send(to, "finished", job=job.id, state=job.state,
                               lines=self.store.line_count(job.id))

    def _result(self, msg: dict) -> None:
        job = self.store.get(msg["job"])
        if job is None:
            self._reply(msg, "refused", reason=f"no job {msg['job']!r}", code=2)
            return
        files = self.store.files(job.id) if job.state in FINISHED else {}
        for name, data in files.items():
            for offset in range(0, max(len(data), 1), S.FILE_CHUNK):
                self._reply(msg, "file", job=job.id, name=name, offset=offset, size=len(data),
                            data=data[offset:offset + S.FILE_CHUNK])
        self._reply(msg, "outcome", job=job.id, state=job.state,
                    files=[[name, len(data)] for name, data in files.items()],
                    summary=job.summary())

    def _cancel(self, msg: dict) -> None:
        was = self.store.cancel(msg["job"])
        if was is None:
            self._reply(msg, "refused", reason=f"no job {msg['job']!r}", code=2)
            return
        runner = self.runners.get(msg["job"])
        if was == "running" and runner is not None:
            runner.cancel.set()
        if was == "queued":
            log(f"job {msg['job']} cancelled before it started")
        self._reply(msg, "jobs", jobs=[self.store.get(msg["job"]).summary()], pool={}, was=was)

    # --- jobs ---------------------------------------------------------------------------------
    def _dispatch(self) -> None:
        """Start queued jobs in order while the pool has room; a job larger than the whole
        pool waits for it to grow without holding up the jobs behind it."""
        self.dirty = False
        agents, trackers = self.warm.count("agent"), self.warm.count("tracker")
        for job in self.store.jobs(("queued",)):
            if job.cancel:
                self.store.finish(job.id, "cancelled", exit_code=1, error="cancelled")
                continue
            if job.robots > agents or (job.tracked and job.robots > trackers):
                self._note_waiting(job, agents, trackers)
                continue
            attempt = job.attempt + 1
            if not self.warm.lend(job.id, S.job_run(self.service, job.id, attempt), "agent",
                                  job.robots):
                return   # first come, first served: the next job waits for this one
            self.store.start(job.id)
            self.runners[job.id] = JobRunner(self.ctx, job, attempt).start()
            log(f"job {job.id} started ({job.robots} agents{', resumed' if attempt > 1 else ''})")

    def _note_waiting(self, job, agents: int, trackers: int) -> None:
        """Say once (in the job's lines) why a job waits although the pool is free."""
        if job.id in self.noted:
            return
        self.noted.add(job.id)
        need = f"{job.robots} agents" + (f" and {job.robots} trackers" if job.tracked else "")
        have = f"{agents} agents" + (f" and {trackers} trackers" if job.tracked else "")
        self.store.add_line(job.id, f"{PROG}: job {job.id} waits for the pool to have {need} "
                                    f"(it has {have}; more join with mapp-agent/mapp-tracker "
                                    f"--service {self.service})")

    def _reap(self) -> None:
        for job, runner in list(self.runners.items()):
            if not runner.thread.is_alive():
                del self.runners[job]
                ended = self.store.get(job)
                log(f"job {job} {ended.state}" + (f" (exit code {ended.exit_code})"
                                                  if ended.exit_code is not None else ""))
                with self.watch_lock:
                    self.watching.pop(job, None)
                self.dirty = True

    def _watchers(self, job: str) -> list[str]:
        with self.watch_lock:
            return sorted(self.watching.get(job, ()))

    def _kill_local(self, pid: int | None) -> None:
        if pid is not None:
            self.kills.append(pid)   # the main thread ends it (it owns the supervisors)


__all__ = ["Service", "PROG"]
