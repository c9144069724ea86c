"""`python -m benchmarks.zrun ARGS...`: exactly `mapp ARGS...`, plus a zenoh traffic counter.

`coordinator.transports.zenoh.run_embedded` opens the embedded router's session and plans through
`coordinator.planning.plan_over_zenoh` with the run's agent pool; this wrapper replaces that
function by one that first declares a subscriber on `mapp/<run>/**` on the pool's bus, then
calls the original. Every put of the run (coordinator to agents, agents to coordinator, shared curves,
progress) is routed through this router and so reaches the subscriber once; the counts go
into report.json under "bench_traffic". A snapshot is taken at every `progress` message (one
per closed epoch), which gives the traffic per epoch.

What is counted: puts and their payload bytes (msgpack), by key class, an agent's `fetch` of a
missing version and its answer included. Not counted: liveliness tokens, and zenoh's own
framing and keep-alives, so bytes are payload bytes, not bytes on the socket.
"""
from __future__ import annotations

import sys
import threading

_CLASSES = (
    ("coordinator/inbox", "agents_to_coordinator"),
    ("/inbox", "coordinator_to_agents"),   # mapp/<run>/agent/<id>/inbox
    ("/shared/", "shared_curves"),
    ("/progress", "progress"),
)


class TrafficCounter:
    def __init__(self, run_id: str):
        self.run_id = run_id
        self.lock = threading.Lock()
        self.messages = 0
        self.bytes = 0
        self.by_class: dict[str, list[int]] = {}
        self.epochs: list[dict] = []   # cumulative counts at each progress message

    def on_sample(self, key: str, payload: bytes) -> None:
        size = len(payload)
        cls = next((name for marker, name in _CLASSES if marker in key), "other")
        with self.lock:
            self.messages += 1
            self.bytes += size
            entry = self.by_class.setdefault(cls, [0, 0])
            entry[0] += 1
            entry[1] += size
            if cls == "progress":
                self.epochs.append({"messages": self.messages, "bytes": self.bytes})

    def summary(self) -> dict:
        with self.lock:
            per_epoch = []
            prev = {"messages": 0, "bytes": 0}
            for snap in self.epochs:
                per_epoch.append({"messages": snap["messages"] - prev["messages"],
                                  "bytes": snap["bytes"] - prev["bytes"]})
                prev = snap
            return {"run_id": self.run_id, "messages": self.messages, "bytes": self.bytes,
                    "by_class": {k: {"messages": v[0], "bytes": v[1]}
                                 for k, v in self.by_class.items()},
                    "per_epoch": per_epoch,
                    "counted": "puts on mapp/<run>/** and their payload bytes"}


def install() -> None:
    import coordinator.planning as planning

    original = planning.plan_over_zenoh

    def counted(pool, scenario, **kwargs):
        counter = TrafficCounter(pool.run)
        sub = pool.endpoint.bus.subscribe(f"mapp/{pool.run}/**", counter.on_sample)
        try:
            result = original(pool, scenario, **kwargs)
        finally:
            sub.undeclare()
        result.extra["bench_traffic"] = counter.summary()
        return result

    planning.plan_over_zenoh = counted


def main(argv: list[str] | None = None) -> int:
    install()
    from coordinator.cli import main as mapp_main
    return mapp_main(sys.argv[1:] if argv is None else argv)


if __name__ == "__main__":
    sys.exit(main())
