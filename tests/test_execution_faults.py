"""Faults during a tracked execution over zenoh: a tracker killed, frozen, or fed a NaN pose.

Every robot must stand still within the clock's stop bound of the last progress of the robot at
fault, the run exits 4 saying so on its last line, and report.json names the robot, the instant
and where every robot stood."""
from __future__ import annotations

import os
import signal
from pathlib import Path

import pytest

from common.tracking.clock import stop_bound_s
from common.tracking.defaults import DEFAULT_DT
from helpers import SMALL, mapp, pid_alive, processes_with, read_json, start_mapp, wait_for

pytestmark = pytest.mark.timeout(300)
TESTS = Path(__file__).resolve().parent


def assert_stopped_in_time(ex: dict, robot: str) -> dict:
    fault = ex["fault"]
    assert fault is not None and fault["robot"] == robot, fault
    assert {p["id"] for p in fault["positions"]} == {r["id"] for r in ex["robots"]}
    assert all(p["x"] is not None and p["y"] is not None for p in fault["positions"])
    assert fault["last_motion_t"] <= fault["last_progress_t"] + stop_bound_s(DEFAULT_DT) + 1e-6
    assert ex["collisions"] == 0 and ex["success"] is False
    return fault


def last_line(text: str) -> str:
    return text.strip().splitlines()[-1]


def test_a_nan_pose_stops_every_robot(tmp_path):
    out = tmp_path / "o"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(TESTS.parent), str(TESTS)]),
           "MAPP_TRACKER_MODEL": "fault_models:from_env", "MAPP_TEST_FAULT": "r1:nan:5"}
    proc = mapp("run", "scenario1-2", "--out", str(out), "--no-figures", *SMALL, env=env)
    assert proc.returncode == 4, proc.stderr
    assert "execution failed" in last_line(proc.stderr) and "r1" in last_line(proc.stderr)
    ex = read_json(out / "report.json")["execution"]
    fault = assert_stopped_in_time(ex, "r1")
    assert "not finite" in fault["reason"] and 5.0 <= fault["t"] <= 5.1
    assert read_json(out / "plan.json")["feasible"]


def tracked_run_with(tmp_path, action, *, env_extra=None):
    """A real-time run of scenario1-2 on a router of the test's own; once a robot's progress
    says it has driven 2 s, `action(pid)` one tracker."""
    import threading

    import msgpack

    from common.wire.session import make_config, open_listening
    env = {**os.environ, **(env_extra or {})}
    lease = int(env.get("MAPP_ZENOH_LEASE_MS", "0")) or None
    under_way = threading.Event()

    def on_progress(sample) -> None:
        message = msgpack.unpackb(sample.payload.to_bytes())
        if isinstance(message, dict) and message.get("t", 0.0) >= 2.0:
            under_way.set()

    with open_listening(lambda ep: make_config("router", listen=[ep], lease_ms=lease)) as (
            router, endpoint):
        tap = router.declare_subscriber("mapp/*/clock/*", on_progress)
        proc = start_mapp("run", "scenario1-2", "--no-figures", "--out", str(tmp_path / "o"),
                          "--time-scale", "1", "--connect", endpoint, *SMALL, env=env)
        run_tag = f"-{proc.pid}-"
        try:
            assert under_way.wait(120), "the robots never got under way"
            trackers = sorted(set(processes_with(run_tag)) & set(processes_with("tracker_service")))
            assert len(trackers) == 2
            action(trackers[0])
            output, _ = proc.communicate(timeout=120)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
            tap.undeclare()
    assert not [p for p in processes_with(run_tag) if pid_alive(p)]
    ex = read_json(tmp_path / "o" / "report.json")["execution"]
    victim = next(t for t in ex["trackers"] if t.get("pid") == trackers[0])
    return proc.returncode, output, ex, victim


def test_a_tracker_killed_mid_motion_stops_every_robot(tmp_path):
    code, output, ex, victim = tracked_run_with(
        tmp_path, lambda pid: os.kill(pid, signal.SIGKILL))
    assert code == 4, output
    assert "lost" in last_line(output) and "execution failed" in last_line(output)
    fault = assert_stopped_in_time(ex, victim["robot"])
    # the execution ended at the stop (simulated time), not at the end of its budget (60 s)
    assert ex["clock"]["final_time_s"] <= fault["t"] + 1.0
    assert victim["lost"] and fault["lost"] == [victim["robot"]]
    assert 1.0 < fault["last_progress_t"] < 6.0
    lost = next(r for r in ex["robots"] if r["id"] == victim["robot"])
    assert lost["record_from"] == "progress stream"


def test_a_frozen_tracker_stops_every_robot(tmp_path):
    code, output, ex, victim = tracked_run_with(
        tmp_path, lambda pid: os.kill(pid, signal.SIGSTOP),
        env_extra={"MAPP_ZENOH_LEASE_MS": "3000"})
    assert code == 4, output
    fault = assert_stopped_in_time(ex, victim["robot"])
    assert "no progress" in fault["reason"] or "lost" in fault["reason"]
    assert 1.0 < fault["last_progress_t"] < 6.0


def test_mapp_coordinator_exits_4_when_its_execution_stopped_on_a_fault(tmp_path):
    """The cluster roles: router, agents, trackers and mapp-coordinator as separate processes;
    one tracker's robot jumps 0.3 m sideways mid-motion."""
    import subprocess
    import sys

    from common.wire.session import open_listening
    from helpers import stop_processes
    run = "faulty"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(TESTS.parent), str(TESTS)]),
           "MAPP_TRACKER_MODEL": "fault_models:from_env", "MAPP_TEST_FAULT": "r2:jump:4"}

    def start(module, *args):
        return subprocess.Popen([sys.executable, "-m", module, "--connect", endpoint,
                                 "--run-id", run, *args], stdout=subprocess.PIPE,
                                stderr=subprocess.STDOUT, text=True, start_new_session=True,
                                env=env)
    with open_listening() as (_, endpoint):
        workers = [start(m) for m in ("agent_worker.agent_service", "agent_worker.tracker_service") * 2]
        coord = start("coordinator.cluster", "scenario1-2", "--out", str(tmp_path),
                      "--no-figures", "--epochs", "3", "--evaluations", "300")
        try:
            output, _ = coord.communicate(timeout=180)
        finally:
            stop_processes([*workers, coord])
    assert coord.returncode == 4, output
    assert "execution failed" in last_line(output) and "r2" in last_line(output)
    ex = read_json(tmp_path / "report.json")["execution"]
    fault = assert_stopped_in_time(ex, "r2")
    assert "jumped" in fault["reason"]
