"""The coordinator's pool against scripted agents (a fake session, no zenoh): what it does with
messages that arrive while it reassigns the robot of a lost agent."""
from __future__ import annotations

import msgpack
import zenoh

from common import protocol as P
from common.coevolution import Coevolution
from common.scenario import load_scenario
from coordinator.pool import ZenohPool

RUN = "pooltest"


class NoQueries:
    def try_recv(self):
        return None


class ScriptedAgents:
    """A session whose put() plays the agents: `on(type, to)` says what arrives in reply."""

    def __init__(self):
        self.pool: ZenohPool | None = None
        self.seq: dict[str, int] = {}
        self.script = {}
        self.sent = []

    def put(self, key, payload, **_kw):
        msg = msgpack.unpackb(payload, raw=False)
        to = P.last_segment(key, 2)
        self.sent.append((msg["type"], to))
        for action in self.script.pop((msg["type"], to), []):
            action(msg)

    def on(self, mtype, to, *actions):
        self.script.setdefault((mtype, to), []).extend(actions)

    def deliver(self, sender, mtype, **body):
        self.seq[sender] = self.seq.get(sender, 0) + 1
        payload = P.encode(mtype, RUN, sender, self.seq[sender], **body)
        self.pool.inbox.queue.put(("inbox", P.coordinator_inbox(RUN), zenoh.SampleKind.PUT,
                                   payload))

    def liveliness(self, agent, kind):
        self.pool.inbox.queue.put(("alive", P.agent_alive(RUN, agent), kind, b""))

    def ready(self, agent, robot):
        return lambda msg: self.deliver(agent, "ready", agent=agent, pid=1, host="h", robot=robot)

    def result(self, agent, coevo, robot):
        def reply(msg):
            curve = coevo.geometry.encodings[robot].straight_reference()
            self.deliver(agent, "result", request=msg["request"], epoch=msg["epoch"],
                         robot=robot, curve=curve.to_wire(), cost=1.0, violation=0.0,
                         evaluations=5, cpu_s=0.01, trace=[], stats={})
        return reply


def test_a_result_that_arrives_during_a_reassignment_is_kept():
    scenario = load_scenario("scenario1-2")
    coevo = Coevolution(scenario, "parallel")
    agents = ScriptedAgents()
    pool = ZenohPool(agents, RUN, scenario, request_timeout=5.0, agent_wait=5.0)
    pool.queryable = NoQueries()
    agents.pool = pool
    for name in ("a", "b"):
        agents.liveliness(name, zenoh.SampleKind.PUT)
    agents.on("assign", "a", agents.ready("a", 0))
    agents.on("assign", "b", agents.ready("b", 1))
    pool.assign_all()
    assert pool.robot_agent == {0: "a", 1: "b"}

    # a dies as soon as it is asked and a spare c appears; b's result arrives while c is being
    # assigned a's robot, before c is ready
    asked_b = []
    agents.on("evolve", "a", lambda msg: agents.liveliness("a", zenoh.SampleKind.DELETE),
              lambda msg: agents.liveliness("c", zenoh.SampleKind.PUT))
    agents.on("evolve", "b", asked_b.append)
    agents.on("assign", "c", lambda msg: agents.result("b", coevo, 1)(asked_b[0]),
              agents.ready("c", 0))
    agents.on("evolve", "c", agents.result("c", coevo, 0))
    results = pool.evolve([coevo.request(r, 0, coevo.shared) for r in (0, 1)])

    assert [r.robot for r in results] == [0, 1]
    assert pool.robot_agent == {0: "c", 1: "b"} and pool.lost_agents == ["a"]
    assert pool.dropped == {}
    assert ("evolve", "c") in agents.sent
