"""One job of `mapp serve`, run in a thread of its own: the pipeline of `mapp run` (plan,
dense check, track, report and files) with the agents and trackers the warm pool lends it, in
the job's own run namespace. Its lines, checkpoints and files go to the store.
"""
from __future__ import annotations

import io
import shutil
import threading
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from common.planner import checkpoint
from common.plans.plan import compact_json_text
from common.wire import service_protocol as S
from common.wire.bus import Bus
from common.wire.endpoint import Endpoint

from ..checkpoint_writer import CheckpointWriter
from .store import Job, Store
from .warm_pool import WarmPool

PROG = "mapp submit"
OUT = "$OUT"                       # the client's output folder, in a job's lines
FIGURES = threading.Lock()         # matplotlib's pyplot is not thread-safe


class JobStopped(Exception):
    """The job stops before its end: cancelled (`state`), or the service is stopping (None:
    it stays running in the store and resumes when the service is back)."""

    def __init__(self, state: str | None, reason: str):
        super().__init__(reason)
        self.state = state


class RingJobs:
    """The service's ring jobs that are planning now. Under the ring one agent of a job computes
    at a time, on every core it may use: with K such jobs at once, K agents compute side by
    side, so each is told to take 1/K of its cores (the evolve message's `share`). Measured on
    two cores (2026-12-22, two scenario1-8 ring jobs at once through a warm service): both
    done in 26.9 s with every agent on two threads, 6.8 s with one thread each."""

    def __init__(self):
        self._lock = threading.Lock()
        self._planning: set[str] = set()

    def start(self, job: str) -> None:
        with self._lock:
            self._planning.add(job)

    def end(self, job: str) -> None:
        with self._lock:
            self._planning.discard(job)

    def share(self) -> int:
        with self._lock:
            return max(1, len(self._planning))


@dataclass
class Context:
    """What every job of a service shares."""
    bus: Bus
    service: str
    sender: str                   # the service's sender name (one per start of the service)
    store: Store
    warm: WarmPool
    state: Path
    watchers: Callable[[str], list[str]]     # job -> clients watching it
    kill_local: Callable[[int | None], None]  # end a local worker that froze
    agent_wait: float = 60.0
    ring_jobs: RingJobs = field(default_factory=RingJobs)


class JobLog:
    """A job's progress (the interface of coordinator.progress.Progress): every line is kept
    in the store, then sent to the clients that watch the job."""

    def __init__(self, job: Job, store: Store, push: Callable[..., None]):
        from coordinator.progress import Progress
        self.job, self.store, self.push = job, store, push
        self.format = Progress(job.epochs, job.robots, stream=io.StringIO(), live=False)

    def note(self, text: str) -> None:
        self._add(text, None)

    def epoch(self, record) -> None:
        self._add(self.format.line(record), record.epoch)

    def _add(self, text: str, epoch: int | None) -> None:
        n = self.store.add_line(self.job.id, text, epoch)
        self.push("line", job=self.job.id, n=n, text=text, **({} if epoch is None else
                                                              {"epoch": epoch}))


def store_checkpoints(store: Store, job: str) -> CheckpointWriter:
    """Each epoch's state committed to the store with the job's progress, by a writer thread
    while the next epoch runs (a restart resumes from the newest committed one)."""
    return CheckpointWriter(lambda doc: store.epoch_done(
        job, doc["epoch"], doc["cost"], doc["violation"], compact_json_text(doc)))


class LentTrackers:
    """A tracker pool whose trackers are lent by the warm pool once a plan is to be tracked."""

    def __init__(self, pool, ask: Callable[[int], None]):
        self.pool, self.ask = pool, ask

    def execute(self, plan, scenario, options):
        self.ask(len(plan["robots"]))
        return self.pool.execute(plan, scenario, options)

    def dropped_messages(self) -> dict:
        return self.pool.dropped_messages()


class JobRunner:
    def __init__(self, ctx: Context, job: Job, attempt: int):
        self.ctx, self.job, self.attempt = ctx, job, attempt
        self.run_id = S.job_run(ctx.service, job.id, attempt)
        self.cancel = threading.Event()
        self.stop = threading.Event()
        self.endpoint = Endpoint(ctx.bus, ctx.service, f"{ctx.sender}-j{job.id}-{attempt}")
        self.push_lock = threading.Lock()
        self.log = JobLog(job, ctx.store, self.push)
        self.thread = threading.Thread(target=self._run, name=f"job-{job.id}", daemon=True)

    def start(self) -> "JobRunner":
        self.thread.start()
        return self

    def push(self, mtype: str, **body) -> None:
        """A message to every client watching this job."""
        with self.push_lock:
            for client in self.ctx.watchers(self.job.id):
                self.endpoint.send(S.client_inbox(self.ctx.service, client), mtype, **body)

    def _tick(self) -> None:
        if self.stop.is_set():
            raise JobStopped(None, "the service is stopping")
        if self.cancel.is_set():
            raise JobStopped("cancelled", "cancelled")

    def _run(self) -> None:
        store, job = self.ctx.store, self.job
        state = None
        try:
            code, files = self._pipeline()
            store.finish(job.id, "done", exit_code=code, files=files)
            state = "done"
        except JobStopped as exc:
            if exc.state is not None:
                self.log.note(f"{PROG}: job {job.id} {exc}")
                store.finish(job.id, exc.state, exit_code=1, error=str(exc))
                state = exc.state
        except Exception as exc:   # a job's failure must not take the service down
            reason = (str(exc) if isinstance(exc, (RuntimeError, OSError, ValueError))
                      else f"internal error: {type(exc).__name__}: {exc}")
            if not isinstance(exc, (RuntimeError, OSError, ValueError)):
                traceback.print_exc()
            self.log.note(f"{PROG}: {reason}")
            store.finish(job.id, "failed", exit_code=1, error=reason)
            state = "failed"
        finally:
            self.ctx.warm.forget(job.id)
            shutil.rmtree(self._out(), ignore_errors=True)
        if state is not None:
            self.push("finished", job=job.id, state=state, lines=store.line_count(job.id))

    def _out(self) -> Path:
        return self.ctx.state / "jobs" / self.job.id

    def _pipeline(self) -> tuple[int, dict[str, bytes]]:
        """Plan and track the job; (its exit code, its files)."""
        from coordinator.run_outcome import run_outcome
        from coordinator.pipeline import run_pipeline, write_figures
        from coordinator.planning import agent_pool, coordinator_presence, plan_over_zenoh
        from coordinator.tracker_pool import BusTrackerPool
        from common.world.scenario import scenario_from_dict
        from .options import track_settings_of
        ctx, job = self.ctx, self.job
        started = time.perf_counter()
        scenario = scenario_from_dict(job.scenario, file=f"job {job.id}")
        track = track_settings_of(job.options)
        figures = bool(job.options.get("figures", True))
        coevo = self._resumed(scenario)
        out = self._out()
        shutil.rmtree(out, ignore_errors=True)
        out.mkdir(parents=True)
        events: list[str] = []

        def event(text: str) -> None:
            events.append(text)
            self.log.note(text)

        def lost(agent) -> None:
            ctx.kill_local(agent.pid)
            ctx.warm.want(job.id, self.run_id, "agent")

        ring = scenario.planner.schedule == "ring"
        share = ctx.ring_jobs.share if ring else None

        def planned() -> None:
            pool.close()
            ctx.ring_jobs.end(job.id)

        with coordinator_presence(ctx.bus, self.run_id):
            trackers = LentTrackers(
                BusTrackerPool(ctx.bus, self.run_id, wait=ctx.agent_wait, on_tick=self._tick),
                lambda n: ctx.warm.want(job.id, self.run_id, "tracker", n))
            if ring:
                ctx.ring_jobs.start(job.id)
            try:
                with agent_pool(ctx.bus, self.run_id, scenario, agent_wait=ctx.agent_wait,
                                on_tick=self._tick, on_event=event, on_lost=lost,
                                thread_share=share) as pool:
                    result = run_pipeline(
                        lambda: plan_over_zenoh(pool, scenario, progress=self.log,
                                                events=events, coevo=coevo,
                                                checkpoints=store_checkpoints(ctx.store, job.id)),
                        scenario, out, settings=track, started=started, progress=self.log,
                        trackers=trackers, planned_hook=planned, figures=False)
            finally:
                ctx.ring_jobs.end(job.id)
        if figures:
            with FIGURES:
                write_figures(result, scenario, out, gif=track is not None and track.gif)
        code = run_outcome(result, Path(OUT), self.log, started, figures=figures, prog=PROG)
        return code, {p.name: p.read_bytes() for p in sorted(out.iterdir()) if p.is_file()}

    def _resumed(self, scenario):
        """The co-evolution from the job's last checkpoint, if it has one."""
        data = self.ctx.store.checkpoint(self.job.id)
        if data is None:
            return None
        import json
        coevo = checkpoint.from_dict(json.loads(data), scenario, source=f"job {self.job.id}")
        self.log.note(f"{PROG}: job {self.job.id} resumes after epoch {coevo.epoch} "
                      f"(start {self.attempt})")
        return coevo
