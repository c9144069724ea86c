"""`mapp-agent`: one interchangeable worker that owns one robot's subpopulation.

It announces itself with a liveliness token, waits for the coordinator to assign it a robot,
then runs LSHADE-COP whenever asked, against exactly the shared-curve versions the request
names. It keeps the latest shared curves of the others from its subscription; when its copy
lags it waits, then asks the coordinator (`fetch`), and never evaluates against stale data.
A warm agent of `mapp serve` does this once per job it joins (agent_worker.lobby), keeping its
robot's core when the next job plans the same scenario for the same robot.
"""
from __future__ import annotations

import os
import socket
import sys
import time
from dataclasses import replace

from common import compiled
from common.planner import threads
from common.planner.agent import AgentCore
from common.planner.warmup import CompiledUnavailable, warm
from common.curves.encoding import Curve
from common.world.scenario import ScenarioError, scenario_from_dict
from common.wire import protocol as P
from common.wire.bus import Bus

from .worker import Worker, run_worker, worker_arguments


ASK_AFTER_S = 0.3


class MissingVersion(RuntimeError):
    pass


class AgentService(Worker):
    role = "agent"

    def __init__(self, bus: Bus, run: str, agent_id: str, *,
                 idle_timeout: float = 300.0, version_timeout: float = 10.0,
                 core: AgentCore | None = None):
        super().__init__(bus, run, agent_id, idle_timeout=idle_timeout)
        self.version_timeout = version_timeout
        self.core = core   # a previous job's, reused if this one plans the same robot
        self.robot_ids: tuple[str, ...] = ()
        self.cache: dict[int, dict[int, Curve]] = {}   # robot -> version -> curve
        self.candidates: dict[int, Curve] = {}          # request id -> candidate curve
        self.published = False   # whether this agent published its curve since the last epoch

    def inbox_key(self) -> str:
        return P.agent_inbox(self.run, self.id)

    def alive_key(self) -> str:
        return P.agent_alive(self.run, self.id)

    def extra_subscriptions(self) -> list[tuple[str, str]]:
        return [(P.shared(self.run), "shared")]

    def handlers(self) -> dict:
        return {"assign": self._on_assign, "evolve": self._on_evolve,
                "decision": self._on_decision, "epoch": self._on_epoch, "stop": self.on_stop,
                "shared": self._store_shared}   # the coordinator's answer to a fetch

    def on_tagged(self, tag: str, msg: dict) -> None:
        if tag == "shared" and msg["type"] == "shared":
            self._store_shared(msg)

    # --- handlers -----------------------------------------------------------------------------
    def _on_assign(self, msg: dict) -> None:
        if msg["agent"] != self.id:
            return
        try:
            scenario = scenario_from_dict(msg["scenario"], file="<assign message>")
        except ScenarioError as exc:
            self.to_coordinator("error", reason=f"bad scenario in assignment: {exc}")
            return
        robot = msg["robot"]
        if not 0 <= robot < len(scenario.robots):
            self.to_coordinator("error", reason=f"robot index {robot} out of range")
            return
        # Under the ring one agent computes while the others wait: its population may take
        # every core. Under the parallel schedule all agents compute at once: one thread each.
        threads.use(None if scenario.planner.schedule == "ring" else 1)
        if self.core is not None and (self.core.robot, self.core.scenario) == (robot, scenario):
            # the coordinator re-sent it while this agent was loading, or a service's next
            # job plans the same robot of the same scenario (a new AgentService: what the
            # messages are read with is set here too)
            self.robot_ids = scenario.robot_ids
            self.n_control_of = P.n_control_of(scenario)
            self._ready(robot)
            return
        try:
            # Loaded here, not at start: `mapp run` starts its agents while it compiles (or
            # loads) the evaluator itself, so that their imports overlap its compiling, and
            # assigns them only once numba's cache holds every kernel.
            warm(route_seeds=False)
        except CompiledUnavailable as exc:
            self.to_coordinator("error", reason=f"agent {self.id}: {exc}")
            return
        self.core = AgentCore(scenario, robot)
        self.core.geometry.compiled_field   # the clearance grid, before the first request
        self.robot_ids = scenario.robot_ids
        self.n_control_of = P.n_control_of(scenario)
        self.cache = {}
        self.candidates = {}
        self._ready(robot)

    def _ready(self, robot: int) -> None:
        self.to_coordinator("ready", agent=self.id, pid=os.getpid(), host=socket.gethostname(),
                            robot=robot)

    def _store_shared(self, msg: dict) -> None:
        if self.core is None or not 0 <= msg["robot"] < len(self.robot_ids):
            return
        try:
            curve = P.curve_from_wire(msg["curve"], self.n_control_of(msg["robot"]))
        except P.BadMessage:
            self.drop("bad curve")
            return
        self._remember(msg["robot"], msg["version"], curve)

    def _remember(self, robot: int, version: int, curve: Curve) -> None:
        versions = self.cache.setdefault(robot, {})
        versions[version] = curve
        for old in sorted(versions)[:-4]:  # a few versions back cover the parallel snapshot
            del versions[old]

    def process_stats(self) -> dict:
        """The worker's, and the threads its last run evaluated its population with."""
        return {**super().process_stats(), "threads": threads.count()}

    def _on_evolve(self, msg: dict) -> None:
        if self.core is None or msg["robot"] != self.core.robot:
            self.to_coordinator("error", request=msg["request"],
                                reason=f"agent {self.id} is not assigned robot {msg['robot']}")
            return
        try:
            wanted = P.evolve_versions(msg)
            share = P.evolve_share(msg)
        except P.BadMessage as exc:
            self.drop(str(exc))
            return
        if self.core.scenario.planner.schedule == "ring":
            # its share of the cores while other runs' agents compute too (a service's ring
            # jobs at once); plans do not depend on the thread count
            threads.use(share=share)
        if "inline" in msg:   # the curve accepted last, sent along (see BusPool._dispatch)
            self._store_inline(msg["inline"])
        try:
            request = P.evolve_request(msg, wanted, self._resolve)
        except MissingVersion as exc:
            self.to_coordinator("error", request=msg["request"], reason=str(exc))
            return
        # The seed plan (epoch 0) and the route seeds are the coordinator's to spare the agent
        # work: a malformed one is counted and left out, and the agent computes its own (the
        # same, as both are deterministic) instead of leaving the request unanswered.
        if "seed" in msg:
            try:
                request = replace(request, seed=P.seed_from_wire(
                    msg["seed"], self.core.robot, self.n_control_of))
            except P.BadMessage as exc:
                self.drop(str(exc))
        if "routes" in msg:
            try:
                request = replace(request, routes=P.routes_from_wire(
                    msg["routes"], self.core.encoding.n_free))
            except P.BadMessage as exc:
                self.drop(str(exc))
        result = self.core.run(request)
        self.candidates = {msg["request"]: result.curve}
        self.to_coordinator("result", **P.result_body(msg["request"], result,
                                                      self.process_stats()))

    def _store_inline(self, inline) -> None:
        try:
            robot, version, curve = P.inline_from_wire(inline, len(self.robot_ids),
                                                       self.n_control_of)
        except P.BadMessage as exc:
            self.drop(str(exc))        # the owner's publication or a fetch still provide it
            return
        self._remember(robot, version, curve)

    def _on_decision(self, msg: dict) -> None:
        curve = self.candidates.pop(msg["request"], None)
        if curve is None or self.core is None or msg["robot"] != self.core.robot:
            return
        if msg["accepted"]:
            self.cache.setdefault(self.core.robot, {})[msg["version"]] = curve
            self._publish_own(msg["version"])

    def _on_epoch(self, msg: dict) -> None:
        # Every agent publishes its best once per epoch: an accepted candidate went out with
        # its decision, the others re-publish their latest here (publishing every curve
        # twice cost scenario1-8 about 0.05 s of its 3 s over zenoh on two cores, 2026-12-22).
        if self.core is not None and not self.published:
            versions = self.cache.get(self.core.robot)
            if versions:
                self._publish_own(max(versions))
        self.published = False

    def _publish_own(self, version: int) -> None:
        self.published = True
        curve = self.cache[self.core.robot][version]
        self.send(P.shared(self.run, self.robot_ids[self.core.robot]), "shared",
                  robot=self.core.robot, version=version, curve=curve.to_wire())

    # --- versions -----------------------------------------------------------------------------
    def _resolve(self, robot: int, version: int) -> Curve:
        """The shared curve `version` of `robot`: cached, awaited, or fetched from the coordinator."""
        if version == 0:
            return self.core.geometry.encodings[robot].straight_reference()
        deadline = time.monotonic() + self.version_timeout
        asked = False
        while True:
            curve = self.cache.get(robot, {}).get(version)
            if curve is not None:
                return curve
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise MissingVersion(f"agent {self.id}: no version {version} of robot "
                                     f"{self.robot_ids[robot]} after {self.version_timeout:.0f} s")
            # The owner's publication normally arrives within milliseconds; after a short
            # wait (or for a newcomer's empty cache) ask the coordinator directly.
            if not asked and remaining < self.version_timeout - ASK_AFTER_S:
                asked = True
                self.to_coordinator("fetch", robot=robot, version=version)
                continue
            _arrived, item = self.next_item(min(remaining, 0.05))
            if item is None:
                continue
            if item.tag == "shared" or (item.tag == "inbox" and item.msg["type"] == "shared"):
                self.handle(item)
            else:
                self.deferred.append(item)  # handled after this request


def main(argv: list[str] | None = None) -> int:
    args = worker_arguments("mapp-agent", __doc__.splitlines()[0]).parse_args(argv)
    problem = compiled.unavailable()   # fail here, not inside the first request
    if problem:
        print(f"mapp-agent: {problem}", file=sys.stderr)
        return 1
    if args.service is not None:
        try:   # a warm agent of a service: its kernels are loaded before it offers itself
            warm(route_seeds=False)
        except CompiledUnavailable as exc:
            print(f"mapp-agent: {exc}", file=sys.stderr)
            return 1
    return run_worker("mapp-agent", args, lambda bus, run, worker_id, previous: AgentService(
        bus, run, worker_id, idle_timeout=args.idle_timeout,
        core=previous.core if previous is not None else None))


if __name__ == "__main__":
    sys.exit(main())
