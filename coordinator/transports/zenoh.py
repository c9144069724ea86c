"""`mapp run --transport zenoh` (the default): one agent process per robot (and a tracker per
robot for a tracked run) on an embedded zenoh router on a free loopback port, or on the router
at --connect."""
from __future__ import annotations

import os
import re
from contextlib import contextmanager
from pathlib import Path

HELP = "agent processes over zenoh (default)"


def refusal(scenario, args, track) -> str | None:
    """More agent and tracker processes than this machine's memory holds."""
    from coordinator.local import workers_problem
    return workers_problem(len(scenario.robots) * (1 if track is None else 2))


def run(scenario, args, progress, started: float, out: Path, track, ros2):
    """Agent (and tracker) processes on a local zenoh router, or the one at --connect."""
    return run_embedded(scenario, progress, started, out, args.agent_wait, track,
                        on_ready=None if args.no_figures else preload_figures,
                        figures=not args.no_figures, connect=args.connect,
                        tracker_args=ros2.worker_args() if ros2 else None)


def preload_figures() -> None:
    """Import matplotlib (about 0.5 s) in the background once the agents plan: the coordinator
    mostly waits for them, and under the ring schedule a core is idle. (Not earlier: the agents'
    start-up needs both cores.) The figures' own import then waits for this one to finish. Not a
    daemon: a run that fails right after this exits once the import is done, not in the middle."""
    import importlib
    import threading
    threading.Thread(target=importlib.import_module, args=("coordinator.figures",),
                     name="preload-figures").start()


def run_embedded(scenario, progress, started, out: Path, agent_wait: float, track,
                 on_ready=None, figures: bool = True, connect: str | None = None,
                 tracker_args: list[str] | None = None):
    """The pipeline over an embedded zenoh router on a free loopback port (or the router at
    `connect`), one agent (and tracker, started with `tracker_args`) per robot. The agents are
    told to stop once the plan is made; the outputs are written while they exit."""
    from common.wire.zenoh_bus import ZenohBus
    from coordinator import planning   # looked up at call time: benchmarks/zrun.py wraps it
    from coordinator.pipeline import run_pipeline
    from coordinator.pool import PoolError
    from coordinator.tracker_pool import BusTrackerPool, TrackingError
    # Run ids are [A-Za-z0-9_-]{1,64} (they are key segments); scenario names may be anything.
    name = re.sub(r"[^A-Za-z0-9_-]", "_", scenario.name)[:48]
    run_id = f"{name}-{os.getpid()}-{os.urandom(3).hex()}"
    n = len(scenario.robots)
    with _router(connect) as (session, endpoint), \
            planning.coordinator_presence(bus := ZenohBus(session), run_id):
        if tracker_args and "--ros2" in tracker_args and not connect:
            progress.note(f"ROS 2 topics on the embedded router {endpoint} (--connect joins "
                          "rmw_zenohd's router instead)")
        supervisors = start_workers(endpoint, run_id, n, out / "logs", progress,
                                    tracked=track is not None, tracker_args=tracker_args)

        def tick():
            for sup in supervisors:
                sup.check()

        events: list[str] = []

        def event(text: str) -> None:
            events.append(text)
            progress.note(text)

        tracker_pool = BusTrackerPool(bus, run_id, wait=agent_wait, on_tick=tick)
        try:
            with planning.agent_pool(bus, run_id, scenario, agent_wait=agent_wait,
                                     on_tick=tick, on_event=event,
                                     on_lost=lambda agent: supervisors[0].kill(agent.pid)) as pool:

                def agents_done() -> None:   # agents told to stop: no restarts from here
                    pool.close()
                    supervisors[0].stopping = True

                return run_pipeline(
                    lambda: planning.plan_over_zenoh(pool, scenario, progress=progress,
                                                     events=events, on_ready=on_ready,
                                                     checkpoint_path=out / "checkpoint.json"),
                    scenario, out, settings=track, started=started, progress=progress,
                    trackers=tracker_pool, planned_hook=agents_done, figures=figures)
        except (PoolError, TrackingError) as exc:
            raise RuntimeError(str(exc)) from exc
        finally:
            supervisors[0].stop()
            # Trackers are told to stop by an execution; without one (no feasible plan, a refused
            # disturbance, an error) they would wait out the grace period: end them now.
            for sup in supervisors[1:]:
                sup.stop(grace=5.0 if tracker_pool.told_stop else 0.0)


@contextmanager
def _router(connect: str | None):
    """(session, endpoint): a client of the router at `connect`, else an embedded router on a
    free loopback port (bound with retry: common.wire.session.open_listening)."""
    from common.wire.session import make_config, open_listening, open_session
    if connect:
        with open_session(make_config("client", connect=[connect])) as session:
            yield session, connect
    else:
        with open_listening() as (session, endpoint):
            yield session, endpoint


def start_workers(endpoint: str, run_id: str, n: int, logs: Path, progress, *, tracked: bool,
                  tracker_args: list[str] | None) -> list:
    """The agents, the compiled evaluator (compiled or loaded while they import; they load it
    once assigned), then for a tracked run the trackers (they load their kernels at start:
    only now is the cache full). Their supervisors, the agents' first."""
    supervisors = local_workers(endpoint, run_id, n, logs, on_event=progress.note)
    from coordinator.planning import compile_evaluator
    problem = compile_evaluator(progress)
    if problem:
        supervisors[0].stop(grace=0.0)
        raise RuntimeError(problem)
    if tracked:
        supervisors += local_workers(endpoint, run_id, n, logs, trackers=True,
                                     tracker_args=tracker_args, on_event=progress.note)
    return supervisors


def local_workers(endpoint: str, run_id: str, n: int, logs: Path, *, trackers: bool = False,
                  tracker_args: list[str] | None = None, on_event) -> list:
    """n agent processes (or trackers: for a tracked run they start before planning and wait,
    so that their start-up overlaps it), as one supervisor in a list."""
    from coordinator.local import AgentSupervisor
    kind = ({"module": "agent_worker.tracker_service", "extra_args": tracker_args} if trackers
            else {})
    return [AgentSupervisor(endpoint, run_id, n, logs, on_event=on_event, **kind)]
