"""The shared clock through real tracker processes over zenoh: the worst admissible push on the
4-robot scenario, no two bodies ever closer than the sum of their radii, while the router replays
the trackers' own progress messages and forges progress far ahead. (The 8-robot scenario under
the same push runs in-process in test_tracked_runs.)"""
from __future__ import annotations

import os
import threading

import numpy as np
import pytest

from common.wire import protocol as P
from common.wire.session import open_listening
from common.wire.zenoh_bus import ZenohBus
from coordinator.local import AgentSupervisor
from coordinator.planning import coordinator_presence
from coordinator.pipeline import track_options
from coordinator.tracker_pool import BusTrackerPool, track_inprocess
from test_tracked_runs import planned

pytestmark = pytest.mark.timeout(600)


def test_worst_case_on_scenario1_4_through_tracker_processes_keeps_bodies_apart(tmp_path):
    scenario, plan = planned("scenario1-4", 3)
    options = track_options(plan, scenario, None, mode="worst")   # the largest accepted Du
    assert options.disturbance > 0.01 and options.time_scale == 0
    run_id = f"clock-{os.getpid()}"
    n = len(scenario.robots)
    with open_listening() as (session, endpoint), \
            coordinator_presence(ZenohBus(session), run_id):
        captured: list[bytes] = []
        tap = session.declare_subscriber(P.clock(run_id),
                                         lambda sample: captured.append(sample.payload.to_bytes()))
        done = threading.Event()

        def attack():
            """Every 50 ms: an old progress message of a tracker again, and, from a process
            that drives no robot, every robot's progress a million seconds ahead for the next
            few sample steps (so it arrives before the true samples of those steps)."""
            seq = 0
            while not done.wait(0.05):
                if not captured:
                    continue
                session.put(P.clock(run_id, "r1"), captured[len(captured) // 2])
                front = P.decode(captured[-1], run_id)["k"]
                for robot in scenario.robots:
                    for k in range(front + 2, front + 8, 2):
                        seq += 1
                        session.put(P.clock(run_id, robot.id), P.encode(
                            "progress", run_id, "intruder", seq, robot=robot.id, k=k,
                            progress=1e6, t=0.0, s=0.0, x=0.0, y=0.0, psi=0.0))
        attacker = threading.Thread(target=attack)
        trackers = AgentSupervisor(endpoint, run_id, n, tmp_path / "logs",
                                   module="agent_worker.tracker_service")
        attacker.start()
        try:
            pool = BusTrackerPool(ZenohBus(session), run_id, wait=60.0, on_tick=trackers.check)
            summary, execution = pool.execute(plan, scenario, options)
        finally:
            done.set()
            attacker.join()
            tap.undeclare()
            trackers.stop()
    assert len(captured) > 1000
    assert len({t["pid"] for t in summary["trackers"]}) == n
    assert summary["fault"] is None and summary["success"]
    xy = execution.poses[:, :, :2]
    for i in range(n):
        for j in range(i + 1, n):
            gap = np.hypot(*(xy[i] - xy[j]).T).min()
            assert gap >= scenario.robots[i].radius + scenario.robots[j].radius, (i, j, gap)
    for robot in summary["robots"]:
        assert robot["within_tube"] and robot["arrival_time_s"] is not None, robot
    assert summary["time_cost_s"] > 0            # everyone waited for the pushed-back robots
    # lockstep over zenoh is the in-process execution, step for step: the replayed and forged
    # messages changed nothing
    reference, _ = track_inprocess(plan, scenario, options)
    assert reference["min_separation_m"] == summary["min_separation_m"]
    assert reference["time_cost_s"] == summary["time_cost_s"]
