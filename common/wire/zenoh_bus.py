"""The `Bus` over zenoh (common.wire.bus): puts, subscribers and liveliness tokens of one
session. Control messages are put with congestion control BLOCK (zenoh's default for put
drops under load); only a `lossy` stream may be dropped."""
from __future__ import annotations

from contextlib import contextmanager
from typing import Callable, Iterator

import zenoh

from common.wire.session import open_session


class ZenohBus:
    def __init__(self, session: zenoh.Session):
        self.session = session   # also for what is zenoh's own (ROS 2 topics over rmw_zenoh)

    def publish(self, key: str, payload: bytes, *, lossy: bool = False) -> None:
        if lossy:
            self.session.put(key, payload, congestion_control=zenoh.CongestionControl.DROP,
                             express=True)
        else:
            self.session.put(key, payload, congestion_control=zenoh.CongestionControl.BLOCK)

    def subscribe(self, key_expr: str, on_sample: Callable[[str, bytes], None]):
        return self.session.declare_subscriber(
            key_expr, lambda s: on_sample(str(s.key_expr), s.payload.to_bytes()))

    def announce(self, key: str):
        return self.session.liveliness().declare_token(key)

    def watch(self, key_expr: str, on_change: Callable[[str, bool], None]):
        return self.session.liveliness().declare_subscriber(
            key_expr, lambda s: on_change(str(s.key_expr), s.kind == zenoh.SampleKind.PUT),
            history=True)


@contextmanager
def open_bus(config: zenoh.Config) -> Iterator[ZenohBus]:
    """A bus on a session that is always closed explicitly."""
    with open_session(config) as session:
        yield ZenohBus(session)
