"""Several hosts on one machine: network namespaces joined by veth links through a bridge.

Router, coordinator and two agents each run in their own namespace (their own network stack,
reachable only through the links this test creates); the plan must equal the loopback one.
Needs root and iproute2; skipped otherwise.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
import textwrap

import pytest

from helpers import read_json, reference_plan, stop_processes

pytestmark = [
    pytest.mark.timeout(240),
    pytest.mark.skipif(os.geteuid() != 0 or shutil.which("ip") is None,
                       reason="needs root and iproute2 (ip netns) to build test hosts"),
]

SUBNET = "10.213.77"  # only ever assigned inside the namespaces this test creates
ROUTER_SCRIPT = textwrap.dedent("""
    import signal, sys, threading
    from common.wire.session import make_config, open_session
    done = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: done.set())
    with open_session(make_config("router", listen=[sys.argv[1]])):
        print("router up", flush=True)
        done.wait(300)
""")


def sh(*args: str) -> None:
    subprocess.run(args, check=True, capture_output=True, timeout=30)


@pytest.fixture
def hosts():
    tag = f"{os.getpid() % 100000}"
    names = {role: f"mapp-{role}-{tag}" for role in ("router", "coord", "agent1", "agent2")}
    bridge = "br0"
    try:
        for ns in names.values():
            sh("ip", "netns", "add", ns)
            sh("ip", "-n", ns, "link", "set", "lo", "up")
        r = names["router"]
        sh("ip", "-n", r, "link", "add", bridge, "type", "bridge")
        sh("ip", "-n", r, "addr", "add", f"{SUBNET}.1/24", "dev", bridge)
        sh("ip", "-n", r, "link", "set", bridge, "up")
        for k, role in enumerate(("coord", "agent1", "agent2"), start=2):
            ns, host_end, ns_end = names[role], f"vh{k}{tag}"[:15], f"vn{k}{tag}"[:15]
            sh("ip", "link", "add", host_end, "type", "veth", "peer", "name", ns_end)
            sh("ip", "link", "set", host_end, "netns", r)
            sh("ip", "link", "set", ns_end, "netns", ns)
            sh("ip", "-n", r, "link", "set", host_end, "master", bridge)
            sh("ip", "-n", r, "link", "set", host_end, "up")
            sh("ip", "-n", ns, "addr", "add", f"{SUBNET}.{k}/24", "dev", ns_end)
            sh("ip", "-n", ns, "link", "set", ns_end, "up")
        yield names
    finally:
        for ns in names.values():
            subprocess.run(["ip", "netns", "del", ns], capture_output=True, timeout=30)


def in_ns(ns: str, *args: str) -> subprocess.Popen:
    return subprocess.Popen(["ip", "netns", "exec", ns, sys.executable, *args],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            cwd=os.getcwd(), env={**os.environ})


def test_run_across_four_hosts_matches_loopback(hosts, tmp_path):
    endpoint = f"tcp/{SUBNET}.1:7447"
    procs = [in_ns(hosts["router"], "-c", ROUTER_SCRIPT, endpoint)]
    try:
        assert "router up" in procs[0].stdout.readline()
        for role in ("agent1", "agent2"):
            procs.append(in_ns(hosts[role], "-m", "agent_worker.agent_service", "--connect", endpoint,
                               "--run-id", "hosts"))
        coord = in_ns(hosts["coord"], "-m", "coordinator.cluster", "scenario1-2", "--connect",
                      endpoint, "--run-id", "hosts", "--out", str(tmp_path), "--no-figures", "--no-track",
                      "--seed", "7", "--epochs", "4", "--evaluations", "400")
        procs.append(coord)
        output, _ = coord.communicate(timeout=180)
        assert coord.returncode == 0, output
    finally:
        stop_processes(procs)
    plan = read_json(tmp_path / "plan.json")
    assert plan["robots"] == reference_plan("scenario1-2", 7, "ring", 4, 400)["robots"]
    report = read_json(tmp_path / "report.json")
    assert len({a["pid"] for a in report["agents"]}) == 2
