"""The planning stage: Algorithm 1 driven through an agent pool, in process or over zenoh."""
from __future__ import annotations

import os
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Callable, Iterator

from common.planner.coevolution import Coevolution, InProcessPool, run_coevolution
from common.world.model import Scenario
from common.wire import protocol as P
from common.wire.bus import Bus

from .checkpoint_writer import CheckpointWriter
from .pipeline import RunResult, planned
from .pool import BusPool
from .progress import Progress


def compile_evaluator(progress) -> str | None:
    """Compile the evaluator (or load it from numba's cache) before any agent loads it, so that
    the agents load it instead of each compiling it; a reason where it cannot run here."""
    from common.planner.warmup import CompiledUnavailable, warm
    began = time.perf_counter()
    try:
        cold = warm()
    except CompiledUnavailable as exc:
        return str(exc)
    if cold:
        progress.note(f"compiled the evaluator in {time.perf_counter() - began:.1f} s (once: "
                      f"cached in {os.environ.get('NUMBA_CACHE_DIR')})")
    return None


def plan_inprocess(scenario: Scenario, progress: Progress) -> RunResult:
    """The reference driver: every agent an object in this process."""
    cpu0 = time.process_time()
    coevo = Coevolution(scenario)
    note_free_points(coevo, progress)
    coevo = run_coevolution(coevo, InProcessPool(coevo.scenario, coevo.geometry), progress.epoch)
    agents = [{"id": "inprocess", "pid": os.getpid(), "host": os.uname().nodename,
               "evaluations": coevo.evaluations, "cpu_s": time.process_time() - cpu0}]
    return planned(coevo, transport="inprocess", agents=agents)


def note_free_points(coevo: Coevolution, progress: Progress) -> None:
    """Say so where the paths got more free points than the scenario's setting."""
    if coevo.grew_free_points:
        cfg = coevo.scenario.planner
        who = ", ".join(f"{rid} {cfg.free_points_for(rid)}" for rid in coevo.grew_free_points)
        progress.note(f"more free points where no route seed cleared the obstacles with "
                      f"{cfg.free_points}: {who}")


@contextmanager
def coordinator_presence(bus: Bus, run_id: str):
    """The coordinator's liveliness token: workers exit when it disappears."""
    token = bus.announce(P.coordinator_alive(run_id))
    try:
        yield
    finally:
        token.undeclare()


@contextmanager
def agent_pool(bus: Bus, run_id: str, scenario: Scenario, *,
               agent_wait: float = 60.0, request_timeout: float = 600.0,
               on_tick: Callable[[], None] | None = None, on_lost: Callable | None = None,
               on_event: Callable[[str], None] | None = None,
               thread_share: Callable[[], int] | None = None) -> Iterator[BusPool]:
    """The run's agents over the bus; on leaving, every agent is told to stop."""
    pool = BusPool(bus, run_id, scenario, agent_wait=agent_wait,
                   request_timeout=request_timeout, on_event=on_event, on_tick=on_tick,
                   on_lost=on_lost, thread_share=thread_share).open()
    try:
        yield pool
    finally:
        pool.close()


def plan_over_zenoh(pool: BusPool, scenario: Scenario, *, progress: Progress,
                    events: list[str], coevo: Coevolution | None = None,
                    checkpoint_path: Path | None = None, checkpoints=None,
                    on_ready: Callable[[], None] | None = None) -> RunResult:
    """Give every robot an agent, run Algorithm 1 over the pool (over zenoh or any other
    bus), return the planned result.

    `coevo` resumes a checkpointed run; `checkpoint_path` is written (atomically, by a
    background thread) after every epoch, or `checkpoints` is told (an object with the
    CheckpointWriter's save, close and abandon). `on_ready()` runs once every robot has a
    ready agent, as planning starts. `events`: the pool's events so far (it appends to it).
    """
    began = time.perf_counter()
    timing: dict[str, float] = {}

    def stamp(name: str) -> None:   # seconds since the planning stage began
        timing[name] = round(time.perf_counter() - began, 3)

    coevo = coevo or Coevolution(scenario)
    stamp("set_up_s")
    note_free_points(coevo, progress)
    pool.use_scenario(coevo.scenario)   # as planned: with the free points chosen for it
    writer = checkpoints or (CheckpointWriter(checkpoint_path) if checkpoint_path is not None
                             else None)

    def on_epoch(record) -> None:
        if "epoch0_s" not in timing:
            stamp("epoch0_s")
        progress.epoch(record)
        if writer is not None:
            writer.save(coevo)

    # A resumed run's accepted curves must be fetchable by agents that never saw them.
    pool.accepted.update({(s.robot, s.version): s.curve for s in coevo.shared if s.version})
    try:
        coevo.prepare()    # the seed plan, while the agents start
        stamp("seed_plan_s")
        pool.assign_all()
        stamp("agents_ready_s")
        if on_ready is not None:
            on_ready()
        run_coevolution(coevo, pool, on_epoch=on_epoch)
    except BaseException:
        if writer is not None:
            writer.abandon()
        raise
    if writer is not None:
        writer.close()   # the last checkpoint is on disk when this returns
    stats = pool.transport_stats()
    epochs = max(coevo.epoch + 1, 1)
    messages = {**stats, "epochs_including_init": epochs,
                "messages_per_epoch": (stats["coordinator_messages_sent"]
                                       + stats["agent_messages_sent"]) / epochs,
                "bytes_per_epoch": (stats["coordinator_bytes_sent"]
                                    + stats["agent_bytes_sent"]) / epochs}
    result = planned(coevo, transport="zenoh", agents=pool.agent_entries(),
                     dropped=pool.dropped, events=events, messages=messages)
    result.extra["timing"] = timing   # docs/formats.md, report files
    return result
