"""`BusPool`: the coordinator's side of the wire, an `AgentPool` over a bus
(common.wire.bus: zenoh, or the in-process reference).

Agents are discovered by their liveliness tokens and are interchangeable: robots go to agents
in the order the agents are known; an agent that is lost (token gone: process died, or frozen
past the zenoh lease) hands its robot and its pending request to a spare or a newly started
agent. Agents hold no state that matters (explicit memory rebuilds a subpopulation from the
accepted best), so a reassigned request gives exactly the same result.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

from common.planner.coevolution import EpochRecord
from common.planner.messages import EvolveRequest, EvolveResult
from common.curves.encoding import Curve
from common.world.model import Scenario
from common.wire import protocol as P
from common.wire.bus import Bus
from common.wire.endpoint import Endpoint


_HELD_MAX = 1000  # results kept across a reassignment (a run has at most one per robot pending)


class PoolError(RuntimeError):
    """The run cannot go on: no agent for a robot in time, or an agent reported an error."""


@dataclass
class AgentInfo:
    id: str
    robot: int | None = None
    pid: int | None = None
    host: str | None = None
    ready: bool = False
    alive: bool = True
    evaluations: int = 0
    cpu_s: float = 0.0
    robots_served: list[str] = field(default_factory=list)
    stats: dict = field(default_factory=dict)   # messages/bytes sent, peak memory, dropped


@dataclass
class Pending:
    request: EvolveRequest
    agent: str
    sent: float


class BusPool:
    def __init__(self, bus: Bus, run: str, scenario: Scenario, *,
                 request_timeout: float = 600.0, agent_wait: float = 60.0,
                 on_event: Callable[[str], None] | None = None,
                 on_tick: Callable[[], None] | None = None,
                 on_lost: Callable[["AgentInfo"], None] | None = None,
                 thread_share: Callable[[], int] | None = None):
        self.run = run
        # how many runs' agents compute side by side on the agents' cores (a service's ring
        # jobs at once): each evolve request says so, and the agent takes its share of them
        self.thread_share = thread_share
        self.scenario = scenario
        self.scenario_dict = scenario.to_dict()   # every assignment carries it (64 robots: 0.2 s each)
        self.n_control_of = P.n_control_of(scenario)
        self.request_timeout = request_timeout
        self.agent_wait = agent_wait
        self.on_event = on_event or (lambda text: None)
        self.on_tick = on_tick or (lambda: None)  # e.g. the local supervisor restarting agents
        self.on_lost = on_lost or (lambda agent: None)  # e.g. kill a frozen local process
        self.endpoint = Endpoint(bus, run, "coordinator")
        self.agents: dict[str, AgentInfo] = {}
        self.robot_agent: dict[int, str] = {}
        self.accepted: dict[tuple[int, int], Curve] = {}
        self.candidates: dict[int, EvolveResult] = {}
        # Results that arrive while a lost agent's robot is being reassigned: evolve() matches
        # them against its pending requests afterwards (they used to be dropped, and the run then
        # waited request_timeout for them).
        self.held: list[dict] = []
        # The curve accepted last, sent along with the next request that names it: under the
        # ring that request goes out at once, and the owner's own publication of the curve
        # would reach the next agent a hop later (measured: 1.75 ms per turn of waiting).
        self.last_accepted: tuple[int, int, Curve] | None = None
        self.next_request = 0
        self.dropped = self.endpoint.drops   # reason -> count, for the report
        self.lost_agents: list[str] = []
        self.listening = False   # from open() to close()

    def use_scenario(self, scenario: Scenario) -> None:
        """Plan `scenario` (the same one, with the planner settings the coordinator chose for
        it) from the next assignment on."""
        if scenario is not self.scenario:
            self.scenario = scenario
            self.scenario_dict = scenario.to_dict()
            self.n_control_of = P.n_control_of(scenario)

    # --- lifecycle ----------------------------------------------------------------------------
    def open(self) -> "BusPool":
        self.endpoint.listen(P.coordinator_inbox(self.run), "inbox")
        self.endpoint.watch(P.agent_alive(self.run), "alive")
        self.listening = True
        return self

    def close(self, reason: str = "run finished") -> None:
        """Tell every agent to stop and stop listening (once: later calls do nothing)."""
        if not self.listening:
            return
        for agent in self.agents.values():
            if agent.alive:
                self._send(P.agent_inbox(self.run, agent.id), "stop", reason=reason)
        self.listening = False
        self.endpoint.close()

    # --- messaging ----------------------------------------------------------------------------
    def _send(self, key: str, mtype: str, **body) -> None:
        self.endpoint.send(key, mtype, **body)

    def _drop(self, why: str) -> None:
        self.endpoint.drop(why)

    def pump(self, timeout: float) -> list[dict]:
        """Answer fetches, track agents' liveliness; return the other valid inbox messages."""
        self.on_tick()
        messages = []
        for received in self.endpoint.drain(timeout):
            if received.alive is not None:
                self._on_liveliness(P.last_segment(received.key, 2), received.alive)
            elif received.msg["type"] == "fetch":
                self._answer_fetch(received.msg)
            else:
                messages.append(received.msg)
        return messages

    def _answer_fetch(self, msg: dict) -> None:
        """An agent whose copy of a shared curve lags asks for it: the accepted curve, if known,
        goes to its inbox as a `shared` message."""
        curve = self.accepted.get((msg["robot"], msg["version"]))
        if curve is None:
            self._drop("fetch of an unknown version")
            return
        self._send(P.agent_inbox(self.run, msg["sender"]), "shared", robot=msg["robot"],
                   version=msg["version"], curve=curve.to_wire())

    def _on_liveliness(self, agent_id: str, alive: bool) -> None:
        if alive:
            if agent_id not in self.agents or not self.agents[agent_id].alive:
                self.agents[agent_id] = AgentInfo(agent_id)
        elif agent_id in self.agents and self.agents[agent_id].alive:
            agent = self.agents[agent_id]
            agent.alive = False
            if agent.robot is not None:
                self.lost_agents.append(agent_id)
                self.on_event(f"agent {agent_id} lost (robot "
                              f"{self.scenario.robots[agent.robot].id}); reassigning")
                del self.robot_agent[agent.robot]
                agent.robot = None
                self.on_lost(agent)

    # --- assignment ---------------------------------------------------------------------------
    def spares(self) -> list[AgentInfo]:
        return [a for a in self.agents.values() if a.alive and a.robot is None]

    def assign_all(self) -> None:
        """Give every robot an agent (`assign`)."""
        self.assign(range(len(self.scenario.robots)))

    def assign(self, robots) -> None:
        """Give each of `robots` without an agent a spare one (at the start all robots, later
        a lost agent's): each assignment goes out as soon as a spare agent is known, so the
        agents build their robots' geometry side by side; returns when every one of them has
        a ready agent. PoolError after agent_wait without progress: the wait starts again
        whenever an agent is assigned or turns ready (agent_wait is per robot)."""
        robots = list(robots)
        deadline = time.monotonic() + self.agent_wait
        resend: dict[str, float] = {}
        ready = 0
        while True:
            for robot in robots:
                spares = self.spares()
                if robot in self.robot_agent or not spares:
                    continue
                agent = spares[0]
                agent.robot, agent.ready = robot, False
                self.robot_agent[robot] = agent.id
                self._send_assign(agent)
                resend[agent.id] = time.monotonic() + 2.0
                deadline = max(deadline, time.monotonic() + self.agent_wait)
            agents = [self.agents[self.robot_agent[r]] for r in robots if r in self.robot_agent]
            waiting = [a for a in agents if not a.ready]
            if len(agents) - len(waiting) > ready:
                ready = len(agents) - len(waiting)
                deadline = max(deadline, time.monotonic() + self.agent_wait)
            if len(agents) == len(robots) and not waiting:
                for robot, agent in zip(robots, agents):
                    if self.scenario.robots[robot].id not in agent.robots_served:
                        agent.robots_served.append(self.scenario.robots[robot].id)
                return
            now = time.monotonic()
            if now > deadline:
                missing = next(r for r in robots if r not in self.robot_agent
                               or not self.agents[self.robot_agent[r]].ready)
                raise PoolError(f"no agent for robot {self.scenario.robots[missing].id} within "
                                f"{self.agent_wait:.0f} s ({sum(a.alive for a in self.agents.values())} "
                                "alive)")
            for agent in waiting:   # assignment is idempotent; a lost one is re-sent
                if now > resend.get(agent.id, 0.0):
                    resend[agent.id] = now + 2.0
                    self._send_assign(agent)
            for msg in self.pump(0.1):
                self._handle_stray(msg)

    def _send_assign(self, agent: AgentInfo) -> None:
        self._send(P.agent_inbox(self.run, agent.id), "assign", agent=agent.id,
                   robot=agent.robot, scenario=self.scenario_dict)

    def _handle_stray(self, msg: dict) -> None:
        if msg["type"] == "error":
            raise PoolError(f"agent {msg['sender']}: {msg['reason']}")
        if msg["type"] == "ready":
            agent = self.agents.get(msg["sender"])
            # a ready for an earlier assignment does not make the agent ready for this one
            if agent is not None and msg.get("robot", agent.robot) == agent.robot:
                agent.pid, agent.host, agent.ready = msg["pid"], msg["host"], True
            return
        if msg["type"] == "result" and len(self.held) < _HELD_MAX:
            self.held.append(msg)
            return
        self._drop(f"unexpected {msg['type']}")

    # --- AgentPool ----------------------------------------------------------------------------
    def evolve(self, requests: list[EvolveRequest]) -> list[EvolveResult]:
        pending: dict[int, Pending] = {}
        for request in requests:
            self.next_request += 1
            pending[self.next_request] = self._dispatch(self.next_request, request)
        results: dict[int, EvolveResult] = {}
        order = list(pending)
        while pending:
            held, self.held = self.held, []
            for msg in held + self.pump(0.05):
                if msg["type"] == "result" and msg["request"] in pending:
                    result = self._result(msg, pending[msg["request"]])
                    if result is not None:
                        results[msg["request"]] = result
                        del pending[msg["request"]]
                elif msg["type"] == "result":
                    self._drop("result for no pending request")
                elif msg["type"] == "error" and msg.get("request") in pending:
                    raise PoolError(f"agent {msg['sender']}: {msg['reason']}")
                else:
                    self._handle_stray(msg)
            now = time.monotonic()
            for rid, p in list(pending.items()):
                if p.request.robot not in self.robot_agent:   # its agent was lost
                    self.assign([p.request.robot])
                    pending[rid] = self._dispatch(rid, p.request)
                elif now - p.sent > self.request_timeout:
                    raise PoolError(f"agent {p.agent} gave no result for robot "
                                    f"{self.scenario.robots[p.request.robot].id} in "
                                    f"{self.request_timeout:.0f} s")
        return [results[rid] for rid in order]

    def _dispatch(self, rid: int, request: EvolveRequest) -> Pending:
        if request.robot not in self.robot_agent:
            self.assign([request.robot])
        agent = self.robot_agent[request.robot]
        inline = None
        if self.last_accepted is not None:
            robot, version, _curve = self.last_accepted
            if any(o.robot == robot and o.version == version for o in request.others):
                inline = self.last_accepted
        share = self.thread_share() if self.thread_share is not None else 1
        self._send(P.agent_inbox(self.run, agent), "evolve",
                   **P.evolve_body(rid, request, inline, share))
        return Pending(request, agent, time.monotonic())

    def _result(self, msg: dict, pending: Pending) -> EvolveResult | None:
        if msg["robot"] != pending.request.robot or msg["epoch"] != pending.request.epoch:
            self._drop("result does not match its request")
            return None
        try:
            result = P.result_from_wire(msg, self.n_control_of)
        except P.BadMessage:
            self._drop("bad curve")
            return None
        agent = self.agents.get(msg["sender"])
        if agent is not None:
            agent.evaluations += msg["evaluations"]
            agent.cpu_s += float(msg["cpu_s"])
            if isinstance(msg.get("stats"), dict):
                agent.stats = {k: v for k, v in msg["stats"].items()
                               if isinstance(v, (int, float)) and not isinstance(v, bool)}
        self.candidates[msg["request"]] = result
        return result

    def decided(self, result: EvolveResult, accepted: bool, version: int) -> None:
        rid = next((r for r, c in self.candidates.items() if c is result), None)
        self.candidates.pop(rid, None)
        if accepted:
            self.accepted[(result.robot, version)] = result.curve
            self.last_accepted = (result.robot, version, result.curve)
        agent = self.robot_agent.get(result.robot)
        if agent is not None and rid is not None:
            self._send(P.agent_inbox(self.run, agent), "decision", request=rid,
                       robot=result.robot, accepted=accepted, version=version)

    def epoch_done(self, record: EpochRecord) -> None:
        for agent in self.robot_agent.values():
            self._send(P.agent_inbox(self.run, agent), "epoch", epoch=record.epoch,
                       cost=record.cost, violation=record.violation)
        self._send(P.progress(self.run), "epoch", epoch=record.epoch, cost=record.cost,
                   violation=record.violation)

    def agent_entries(self) -> list[dict]:
        return [{"id": a.id, "pid": a.pid, "host": a.host, "evaluations": a.evaluations,
                 "cpu_s": a.cpu_s, "robots": a.robots_served, "alive": a.alive, **a.stats}
                for a in self.agents.values() if a.robots_served]

    def transport_stats(self) -> dict:
        """Messages and bytes of the whole run (the coordinator's plus every agent's)."""
        agents = [a.stats for a in self.agents.values()]
        return {
            "coordinator_messages_sent": self.endpoint.sent_messages,
            "coordinator_bytes_sent": self.endpoint.sent_bytes,
            "agent_messages_sent": sum(s.get("messages_sent", 0) for s in agents),
            "agent_bytes_sent": sum(s.get("bytes_sent", 0) for s in agents),
        }
