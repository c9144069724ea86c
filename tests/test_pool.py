"""The coordinator's pool against scripted agents (a fake bus, no zenoh): what it does with
messages that arrive while it reassigns the robot of a lost agent."""
from __future__ import annotations

import msgpack

from common.wire import protocol as P
from common.planner.coevolution import Coevolution
from common.world.scenario import load_scenario
from coordinator.pool import BusPool

RUN = "pooltest"


class Nothing:
    def undeclare(self):
        pass


class ScriptedAgents:
    """A bus whose publish() plays the agents: `on(type, to)` says what arrives in reply."""

    def __init__(self):
        self.pool: BusPool | None = None
        self.seq: dict[str, int] = {}
        self.script = {}
        self.sent = []
        self.messages = []

    # subscriptions: the test delivers into the pool's inbox itself
    def subscribe(self, key, callback):
        return Nothing()

    def watch(self, key, callback):
        return Nothing()

    def publish(self, key, payload, **_kw):
        msg = msgpack.unpackb(payload, raw=False)
        to = P.last_segment(key, 2)
        self.sent.append((msg["type"], to))
        self.messages.append(msg)
        for action in self.script.pop((msg["type"], to), []):
            action(msg)

    def on(self, mtype, to, *actions):
        self.script.setdefault((mtype, to), []).extend(actions)

    def deliver(self, sender, mtype, **body):
        self.seq[sender] = self.seq.get(sender, 0) + 1
        payload = P.encode(mtype, RUN, sender, self.seq[sender], **body)
        self.pool.endpoint.inbox.queue.put(("inbox", P.coordinator_inbox(RUN), None, payload))

    def liveliness(self, agent, alive):   # the test plays the tokens
        self.pool.endpoint.inbox.queue.put(("alive", P.agent_alive(RUN, agent), alive, b""))

    def ready(self, agent, robot):
        return lambda msg: self.deliver(agent, "ready", agent=agent, pid=1, host="h", robot=robot)

    def result(self, agent, coevo, robot):
        def reply(msg):
            curve = coevo.geometry.encodings[robot].straight_reference()
            self.deliver(agent, "result", request=msg["request"], epoch=msg["epoch"],
                         robot=robot, curve=curve.to_wire(), cost=1.0, violation=0.0,
                         evaluations=5, cpu_s=0.01, trace=[], stats={})
        return reply


def scripted_pool(schedule: str):
    """A pool over scenario1-2 whose robots went to the scripted agents a and b."""
    scenario = load_scenario("scenario1-2")
    coevo = Coevolution(scenario, schedule)
    agents = ScriptedAgents()
    pool = BusPool(agents, RUN, scenario, request_timeout=5.0, agent_wait=5.0).open()
    agents.pool = pool
    for name, robot in (("a", 0), ("b", 1)):
        agents.liveliness(name, True)
        agents.on("assign", name, agents.ready(name, robot))
    pool.assign_all()
    assert pool.robot_agent == {0: "a", 1: "b"}
    return coevo, agents, pool


def test_a_result_that_arrives_during_a_reassignment_is_kept():
    coevo, agents, pool = scripted_pool("parallel")

    # a dies as soon as it is asked and a spare c appears; b's result arrives while c is being
    # assigned a's robot, before c is ready
    asked_b = []
    agents.on("evolve", "a", lambda msg: agents.liveliness("a", False),
              lambda msg: agents.liveliness("c", True))
    agents.on("evolve", "b", asked_b.append)
    agents.on("assign", "c", lambda msg: agents.result("b", coevo, 1)(asked_b[0]),
              agents.ready("c", 0))
    agents.on("evolve", "c", agents.result("c", coevo, 0))
    results = pool.evolve([coevo.request(r, 0, coevo.shared) for r in (0, 1)])

    assert [r.robot for r in results] == [0, 1]
    assert pool.robot_agent == {0: "c", 1: "b"} and pool.lost_agents == ["a"]
    assert pool.dropped == {}
    assert ("evolve", "c") in agents.sent


def test_the_curve_accepted_last_goes_along_with_the_next_request():
    coevo, agents, pool = scripted_pool("ring")
    agents.on("evolve", "a", agents.result("a", coevo, 0))
    (result,) = pool.evolve([coevo.request(0, 1, coevo.shared)])
    assert coevo.consider(result)
    pool.decided(result, True, coevo.shared[0].version)
    agents.on("evolve", "b", agents.result("b", coevo, 1))
    pool.evolve([coevo.request(1, 1, coevo.shared)])
    to_b = [m for m in agents.messages if m["type"] == "evolve" and m["robot"] == 1][-1]
    assert to_b["others"] == {"0": coevo.shared[0].version}
    assert to_b["inline"]["robot"] == 0 and to_b["inline"]["version"] == coevo.shared[0].version
    assert to_b["inline"]["curve"] == result.curve.to_wire()
    to_a = [m for m in agents.messages if m["type"] == "evolve" and m["robot"] == 0][-1]
    assert "inline" not in to_a                      # nothing accepted before it


class RecordingSession:
    """A bus that records what an agent sends; nobody answers its fetches."""

    def __init__(self):
        self.sent = []

    def publish(self, key, payload, **_kw):
        self.sent.append(msgpack.unpackb(payload, raw=False))

    @property
    def queries(self) -> int:
        return sum(m["type"] == "fetch" for m in self.sent)


def assigned_agent(session):
    from agent_worker.agent_service import AgentService
    scenario = load_scenario("scenario1-2").with_planner(evaluations=40, population_factor=1)
    agent = AgentService(session, RUN, "a1", version_timeout=0.5)
    agent._on_assign({"agent": "a1", "robot": 0, "scenario": scenario.to_dict()})
    assert session.sent[-1]["type"] == "ready"
    return agent, Coevolution(scenario)


def evolve_message(coevo, inline):
    curve = coevo.geometry.encodings[1].straight_reference()
    msg = {"type": "evolve", "request": 7, "epoch": 3, "robot": 0, "reference": 0,
           "others": {"1": 5}}
    if inline:
        msg["inline"] = {"robot": 1, "version": 5, "curve": curve.to_wire()}
    return msg


def test_an_agent_takes_the_curve_sent_along_with_its_request():
    session = RecordingSession()
    agent, coevo = assigned_agent(session)
    agent._on_evolve(evolve_message(coevo, inline=True))
    assert session.sent[-1]["type"] == "result" and session.sent[-1]["request"] == 7
    assert session.queries == 0                     # no wait for a publication, no fetch


def test_without_the_curve_an_agent_asks_and_then_reports_the_missing_version():
    session = RecordingSession()
    agent, coevo = assigned_agent(session)
    msg = evolve_message(coevo, inline=True)
    msg["inline"]["curve"]["weights"] = [-1.0]      # malformed: dropped, not trusted
    agent._on_evolve(msg)
    assert agent.dropped == 1 and session.queries == 1
    assert session.sent[-1]["type"] == "error" and "no version 5" in session.sent[-1]["reason"]


def test_an_agent_given_malformed_routes_or_seed_counts_them_and_still_answers():
    """The seed plan and the route seeds only spare an agent work: a malformed one is counted
    as dropped and the agent answers with what it computes itself (the coordinator would
    otherwise wait request_timeout for nothing)."""
    session = RecordingSession()
    agent, coevo = assigned_agent(session)
    msg = evolve_message(coevo, inline=True)
    msg["routes"] = [{"free": [[0.0, float("nan")]], "weights": [1.0]}]
    msg["seed"] = {"planned": None, "others": {"9": {}}}
    agent._on_evolve(msg)
    assert agent.dropped == 2
    assert session.sent[-1]["type"] == "result" and session.sent[-1]["request"] == 7


def test_a_late_ready_of_an_earlier_assignment_does_not_make_an_agent_ready():
    """Agents are assigned all at once; an agent's ready counts only for the robot it has now,
    and the wait for all of them starts again whenever one turns ready."""
    scenario = load_scenario("scenario1-2")
    agents = ScriptedAgents()
    pool = BusPool(agents, RUN, scenario, request_timeout=5.0, agent_wait=5.0).open()
    agents.pool = pool
    agents.liveliness("a", True)
    agents.liveliness("b", True)

    def stale_then_lost(msg):   # a ready for robot 1 (an earlier assignment); this one lost
        agents.ready("a", 1)(msg)
        agents.on("assign", "a", agents.ready("a", 0))    # answered when it is re-sent
    agents.on("assign", "a", stale_then_lost)
    agents.on("assign", "b", agents.ready("b", 1))
    pool.assign_all()
    assert agents.sent.count(("assign", "a")) == 2        # not ready until the re-sent one
    assert pool.robot_agent == {0: "a", 1: "b"}
    assert all(a.ready for a in pool.agents.values())
    assert [a.robots_served for a in (pool.agents["a"], pool.agents["b"])] == [["r1"], ["r2"]]
