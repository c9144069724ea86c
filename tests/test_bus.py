"""The transport seam (common/wire/bus.py): key expressions as zenoh matches them, the
in-process hub's liveliness, and the pools, workers and service running on the in-process
reference exactly as over zenoh, with no zenoh imported by `--transport inprocess`."""
from __future__ import annotations

import io
import subprocess
import sys
import threading

from hypothesis import given, settings, strategies as st

from agent_worker.agent_service import AgentService
from agent_worker.lobby import Lobby
from common.planner.coevolution import Coevolution, InProcessPool, run_coevolution
from common.wire.bus import Inbox, matches
from common.wire.inprocess_bus import Hub
from common.world.scenario import load_scenario
from coordinator.outputs import build_plan
from coordinator.planning import agent_pool, coordinator_presence, plan_over_zenoh
from coordinator.progress import Progress
from helpers import reference_plan

CHUNK = st.sampled_from(["a", "b", "agent", "x1"])
KEY = st.lists(CHUNK, min_size=1, max_size=5).map("/".join)
EXPR = st.lists(st.one_of(CHUNK, st.just("*"), st.just("**")), min_size=1,
                max_size=5).map("/".join)


@settings(max_examples=300, deadline=None, derandomize=True)
@given(EXPR, KEY)
def test_key_expressions_match_as_zenoh_matches_them(expr, key):
    import zenoh
    try:
        ke = zenoh.KeyExpr.autocanonize(expr)
    except zenoh.ZError:
        return
    assert matches(str(ke), key) == ke.intersects(zenoh.KeyExpr(key))


def test_the_hub_tells_watchers_of_tokens_present_come_and_gone():
    hub = Hub()
    a, b, watcher = hub.bus(), hub.bus(), hub.bus()
    a.announce("mapp/r/agent/a/alive")
    inbox = Inbox()
    watcher.watch("mapp/r/agent/*/alive", inbox.liveliness("alive"))
    token = b.announce("mapp/r/agent/b/alive")
    seen = [inbox.get(0.1)[1:3] for _ in range(2)]
    assert seen == [("mapp/r/agent/a/alive", True), ("mapp/r/agent/b/alive", True)]
    token.undeclare()
    a.close()                                    # a party that ends loses its tokens
    assert [inbox.get(0.1)[1:3] for _ in range(2)] == [("mapp/r/agent/b/alive", False),
                                                       ("mapp/r/agent/a/alive", False)]
    got = []
    watcher.subscribe("mapp/r/**", lambda key, payload: got.append((key, payload)))
    b.publish("mapp/r/shared/r1", b"x")
    b.publish("mapp/other/shared/r1", b"y")
    assert got == [("mapp/r/shared/r1", b"x")]


def test_agents_over_the_in_process_bus_plan_as_the_reference_driver():
    scenario = load_scenario("scenario1-4").with_planner(seed=3, epochs=3, evaluations=300)
    hub, run = Hub(), "hubrun"
    coordinator = hub.bus()
    agents = [AgentService(hub.bus(), run, f"agent{i}", idle_timeout=30) for i in range(5)]
    threads = [threading.Thread(target=a.serve, daemon=True) for a in agents]
    with coordinator_presence(coordinator, run):
        for t in threads:
            t.start()
        with agent_pool(coordinator, run, scenario, agent_wait=30) as pool:
            result = plan_over_zenoh(pool, scenario, events=[],
                                     progress=Progress(3, 4, stream=io.StringIO()))
    for t in threads:
        t.join(timeout=10)
    assert not any(t.is_alive() for t in threads), "the agents were told to stop"
    reference = build_plan(run_coevolution(Coevolution(scenario), InProcessPool(scenario)))
    assert result.plan == reference
    assert len(result.agents) == 4 and {a["id"] for a in result.agents} < {a.id for a in agents}


def test_the_service_runs_on_the_in_process_bus_too(tmp_path):
    from coordinator.service.client import Client
    from coordinator.service.server import Service
    hub, service_id = Hub(), "hubservice"
    service = Service(hub.bus(), service_id, tmp_path / "state")

    def agent(bus, run, worker_id, previous):
        return AgentService(bus, run, worker_id, core=getattr(previous, "core", None))

    lobbies = [Lobby(hub.bus(), service_id, "agent", f"w{i}", agent, idle_timeout=2.0)
               for i in range(2)]
    threads = [threading.Thread(target=x.serve, daemon=True) for x in (service, *lobbies)]
    for t in threads:
        t.start()
    scenario = load_scenario("scenario1-2").with_planner(seed=5, epochs=3, evaluations=300)
    try:
        with Client(hub.bus(), service_id) as client:
            assert client.wait_service(10)
            answer, _ = client.ask("submit", scenario=scenario.to_dict(),
                                   options={"figures": False, "track": None})
            lines = []
            assert client.follow(answer["job"], lambda m: lines.append(m["text"]),
                                 timeout=120) == "done"
            outcome, files = client.result(answer["job"])
    finally:
        service.stopping = True
        for t in threads:
            t.join(timeout=15)
    assert not any(t.is_alive() for t in threads)
    import json
    assert json.loads(files["plan.json"]) == reference_plan("scenario1-2", 5, "ring")
    assert outcome["summary"]["exit_code"] == 0 and sorted(files) == ["plan.json",
                                                                      "report.json"]
    assert lines[0].startswith("mapp submit scenario1-2: 2 robots, seed 5")


def test_a_warm_agent_given_its_robot_again_plans_it_without_being_replaced(tmp_path):
    """A service's next job of the same scenario: the agent keeps its robot's core and
    answers the seeded epoch-0 request (it used to fail there and be replaced, about 0.9 s
    per job on two cores)."""
    import json
    from common.world.scenario import scenario_from_dict
    from coordinator.service.client import Client
    from coordinator.service.server import Service
    two = load_scenario("scenario1-2").with_planner(seed=5, epochs=2, evaluations=100)
    doc = two.to_dict()
    doc["robots"] = doc["robots"][:1]   # one robot, one agent: it is given the same robot
    scenario = scenario_from_dict(doc, file="<test>")
    hub, service_id = Hub(), "hubservice"
    service = Service(hub.bus(), service_id, tmp_path / "state", agent_wait=10.0)
    lobby = Lobby(hub.bus(), service_id, "agent", "w0",
                  lambda bus, run, worker_id, previous: AgentService(
                      bus, run, worker_id, core=getattr(previous, "core", None)),
                  idle_timeout=2.0)
    threads = [threading.Thread(target=x.serve, daemon=True) for x in (service, lobby)]
    for t in threads:
        t.start()
    outcomes = []
    try:
        with Client(hub.bus(), service_id) as client:
            assert client.wait_service(10)
            for _ in range(2):
                answer, _ = client.ask("submit", scenario=scenario.to_dict(),
                                       options={"figures": False, "track": None})
                state = client.follow(answer["job"], lambda m: None, timeout=120)
                outcomes.append((state, client.result(answer["job"])[1]))
    finally:
        service.stopping = True
        for t in threads:
            t.join(timeout=15)
    reference = build_plan(run_coevolution(Coevolution(scenario), InProcessPool(scenario)))
    for state, files in outcomes:
        assert state == "done"
        assert json.loads(files["plan.json"]) == reference
        assert not json.loads(files["report.json"])["events"]   # no agent lost
    assert lobby.jobs_served == 2


def test_mapp_run_with_the_in_process_transport_imports_no_zenoh(tmp_path):
    code = ("import sys; from coordinator.cli import main; "
            f"rc = main(['run', 'scenario1-2', '--transport', 'inprocess', '--no-figures', "
            f"'--epochs', '1', '--evaluations', '60', '--out', {str(tmp_path)!r}]); "
            "print(rc, 'zenoh' in sys.modules)")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=240)
    assert proc.stdout.split() == ["0", "False"], proc.stdout + proc.stderr
