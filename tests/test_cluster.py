"""Cluster mode: separate mapp-coordinator and mapp-agent processes around a router.

The test process is the router (a zenoh session in router mode on a free loopback port), so it
can also attack the run with malformed, foreign and replayed messages.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import msgpack
import pytest

from common.wire import protocol as P
from common.wire.bus import Inbox
from common.wire.session import open_listening
from common.wire.zenoh_bus import ZenohBus
from helpers import pid_alive, read_json, reference_plan, stop_processes, wait_for

pytestmark = pytest.mark.timeout(240)


def start(module: str, *args: str, env=None) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", module, *args], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, start_new_session=True,
                            env={**os.environ, **(env or {})})


@pytest.fixture
def router():
    with open_listening() as (session, endpoint):
        yield session, endpoint


def test_bad_messages_are_dropped_and_counted_and_plan_unchanged(router, tmp_path):
    session, endpoint = router
    run = "attacked"
    captured = []
    seen_agents = Inbox()
    tap = session.declare_subscriber(P.coordinator_inbox(run),
                                     lambda s: captured.append(s.payload.to_bytes()))
    alive = ZenohBus(session).watch(P.agent_alive(run), seen_agents.liveliness("alive"))
    procs = [start("agent_worker.agent_service", "--connect", endpoint, "--run-id", run)
             for _ in range(2)]
    coord = start("coordinator.cluster", "scenario1-2", "--connect", endpoint, "--run-id", run,
                  "--out", str(tmp_path), "--no-figures", "--no-track", "--seed", "4", "--epochs", "30",
                  "--evaluations", "1000")
    procs.append(coord)
    try:
        agents = set()
        deadline = time.monotonic() + 60
        while len(agents) < 2 and time.monotonic() < deadline:
            item = seen_agents.get(0.2)
            if item:
                agents.add(P.last_segment(item[1], 2))
        assert len(agents) == 2
        assert wait_for(lambda: len(captured) >= 3, 60), "no traffic to replay"
        good = msgpack.unpackb(captured[-1])
        bad = [
            b"\x00junk\xff",                                            # not msgpack
            msgpack.packb([1, 2, 3]),                                   # not a map
            msgpack.packb({**good, "schema": 99}),                      # wrong version
            msgpack.packb({**good, "run": "another-run"}),              # wrong run
            msgpack.packb({**good, "type": "result", "curve": "x", "seq": 10**9}),  # malformed
            b"\x92" + b"\x00" * (P.MAX_MESSAGE_BYTES + 10),             # oversized
            captured[0],                                                # replayed
        ]
        for _ in range(3):
            for payload in bad:
                session.put(P.coordinator_inbox(run), payload)
                for agent in agents:
                    session.put(P.agent_inbox(run, agent), payload)
                session.put(P.shared(run, "r1"), payload)
            time.sleep(0.2)
        output, _ = coord.communicate(timeout=180)
        assert coord.returncode == 0, output
    finally:
        tap.undeclare()
        alive.undeclare()
        stop_processes(procs)
    plan = read_json(tmp_path / "plan.json")
    ref = reference_plan("scenario1-2", 4, "ring", epochs=30, evaluations=1000)
    assert plan["robots"] == ref["robots"]
    dropped = read_json(tmp_path / "report.json")["dropped_messages"]
    assert sum(dropped.values()) >= 3 * 6, dropped
    assert any("replayed" in k for k in dropped) and any("schema" in k for k in dropped)
    assert any("another run" in k for k in dropped) and any("oversized" in k for k in dropped)


def test_coordinator_resumes_from_checkpoint_with_the_same_plan(router, tmp_path):
    session, endpoint = router
    run = "resumed"
    common = ["scenario1-2", "--connect", endpoint, "--run-id", run, "--out", str(tmp_path),
              "--no-figures", "--no-track", "--seed", "5", "--epochs", "10", "--evaluations", "800"]
    procs = [start("agent_worker.agent_service", "--connect", endpoint, "--run-id", run)
             for _ in range(2)]
    coord = start("coordinator.cluster", *common)
    try:
        ckpt = tmp_path / "checkpoint.json"
        assert wait_for(lambda: ckpt.exists() and read_json(ckpt)["epoch"] >= 3, 120)
        os.kill(coord.pid, signal.SIGKILL)
        coord.wait(timeout=10)
        interrupted_at = read_json(ckpt)["epoch"]
        assert interrupted_at < 10
        # Agents notice the coordinator is gone and exit by themselves.
        assert wait_for(lambda: all(p.poll() is not None for p in procs), 60)
        procs = [start("agent_worker.agent_service", "--connect", endpoint, "--run-id", run)
                 for _ in range(2)]
        coord = start("coordinator.cluster", *common, "--resume")
        procs.append(coord)
        output, _ = coord.communicate(timeout=180)
        assert coord.returncode == 0, output
        assert f"resuming after epoch {interrupted_at}" in output
    finally:
        stop_processes(procs)
    plan = read_json(tmp_path / "plan.json")
    ref = reference_plan("scenario1-2", 5, "ring", epochs=10, evaluations=800)
    assert plan["robots"] == ref["robots"]
    report = read_json(tmp_path / "report.json")
    assert [h["epoch"] for h in report["history"]] == list(range(11))


def test_spare_agent_takes_over_a_frozen_one(router, tmp_path):
    session, endpoint = router
    run = "frozen"
    env = {"MAPP_ZENOH_LEASE_MS": "1500"}
    assigned = []
    tap = session.declare_subscriber(
        P.key(run, "agent", "*", "inbox"),
        lambda s: assigned.append(msgpack.unpackb(s.payload.to_bytes()).get("agent")))
    procs = [start("agent_worker.agent_service", "--connect", endpoint, "--run-id", run, env=env)
             for _ in range(3)]  # one spare
    coord = start("coordinator.cluster", "scenario1-2", "--connect", endpoint, "--run-id", run,
                  "--out", str(tmp_path), "--no-figures", "--no-track", "--seed", "6",
                  "--epochs", "16",
                  "--evaluations", "1000", env=env)
    try:
        ckpt = tmp_path / "checkpoint.json"
        assert wait_for(lambda: ckpt.exists() and read_json(ckpt)["epoch"] >= 2, 120)
        victim = next(a for a in assigned if a)      # an agent that was given a robot
        pid = int(victim.split("-")[-2])             # agent ids are host-pid-random
        os.kill(pid, signal.SIGSTOP)
        output, _ = coord.communicate(timeout=180)
        tap.undeclare()
        assert coord.returncode == 0, output
        assert "lost" in output
    finally:
        for p in procs:
            if p.poll() is None:
                os.kill(p.pid, signal.SIGCONT)
        stop_processes(procs + [coord])
    plan = read_json(tmp_path / "plan.json")
    ref = reference_plan("scenario1-2", 6, "ring", epochs=16, evaluations=1000)
    assert plan["robots"] == ref["robots"]
    assert not pid_alive(coord.pid)


def test_outputs_are_written_before_the_agents_are_stopped(router, tmp_path):
    """A deployment that ends when the first worker exits (compose's --exit-code-from) must
    find the run's files complete: the coordinator writes them before stopping its agents."""
    session, endpoint = router
    run = "writes-first"
    agents = [start("agent_worker.agent_service", "--connect", endpoint, "--run-id", run)
              for _ in range(2)]
    coord = start("coordinator.cluster", "scenario1-2", "--connect", endpoint, "--run-id", run,
                  "--out", str(tmp_path), "--no-track", "--epochs", "2", "--evaluations", "200")
    outputs = [tmp_path / n for n in ("plan.json", "report.json", "paths.png", "convergence.png")]
    try:
        # the moment the first agent is gone, everything must already be on disk
        assert wait_for(lambda: any(a.poll() is not None for a in agents), 120, step=0.02)
        present = [p.name for p in outputs if p.exists()]
        output, _ = coord.communicate(timeout=60)
        assert coord.returncode == 0, output
    finally:
        stop_processes([*agents, coord])
    assert present == [p.name for p in outputs]


def test_a_cluster_coordinator_dispatches_the_plan_to_trackers(router, tmp_path):
    """mapp-coordinator plays the same role as mapp run: after planning, the run's mapp-tracker
    processes execute the plan, and the report (written again) holds the execution."""
    session, endpoint = router
    run = "tracked"
    workers = [start(module, "--connect", endpoint, "--run-id", run)
               for module in ("agent_worker.agent_service", "agent_worker.tracker_service") * 2]
    coord = start("coordinator.cluster", "scenario1-2", "--connect", endpoint, "--run-id", run,
                  "--out", str(tmp_path), "--no-figures", "--seed", "2", "--epochs", "3",
                  "--evaluations", "300")
    try:
        output, _ = coord.communicate(timeout=180)
        assert coord.returncode == 0, output
        assert "tracked with Du" in output
        # the budget it chose, as mapp run announces it
        assert ("3 epochs x 300 evaluations, then up to 20 more x 900 while the plan fails "
                "the dense check") in output
        assert wait_for(lambda: all(w.poll() is not None for w in workers), 30)
    finally:
        stop_processes([*workers, coord])
    report = read_json(tmp_path / "report.json")
    execution = report["execution"]
    assert execution["collisions"] == 0 and len(execution["robots"]) == 2
    assert all(r["arrival_time_s"] is not None for r in execution["robots"])
    assert read_json(tmp_path / "plan.json")["robots"] == reference_plan(
        "scenario1-2", 2, "ring", epochs=3, evaluations=300)["robots"]
