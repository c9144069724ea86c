"""The transport seam: what every pool and worker needs from the network, and nothing more.

A `Bus` publishes payloads on keys, delivers those on a key expression to a callback, and
carries liveliness tokens (a process's presence: declared while it lives, gone when it ends or
its link is lost). Callbacks only enqueue (an `Inbox`); the owning thread does the work.
`common.wire.zenoh_bus` is the implementation over zenoh, `common.wire.inprocess_bus` the
reference one inside a process; a new transport is one such module. This module and every
user of a bus import no transport.

Key expressions are zenoh's: `/`-separated chunks, `*` one chunk, `**` any number of chunks.
"""
from __future__ import annotations

import queue
from typing import Callable, Protocol


class Handle(Protocol):
    def undeclare(self) -> None:
        """Stop the subscription, or withdraw the token."""


class Bus(Protocol):
    def publish(self, key: str, payload: bytes, *, lossy: bool = False) -> None:
        """Deliver `payload` to every subscription matching `key`; never dropped under load
        unless `lossy` (a stream where the next sample supersedes the last)."""

    def subscribe(self, key_expr: str, on_sample: Callable[[str, bytes], None]) -> Handle:
        """`on_sample(key, payload)` for everything published on a matching key."""

    def announce(self, key: str) -> Handle:
        """This process's liveliness token on `key`."""

    def watch(self, key_expr: str, on_change: Callable[[str, bool], None]) -> Handle:
        """`on_change(key, alive)` for matching tokens: those already declared first (True),
        then each appearance (True) and disappearance (False)."""


def matches(expr: str, key: str) -> bool:
    """Whether the key expression `expr` matches the concrete `key`."""
    return _match(expr.split("/"), key.split("/"))


def _match(expr: list[str], key: list[str]) -> bool:
    if not expr:
        return not key
    head, rest = expr[0], expr[1:]
    if head == "**":
        return any(_match(rest, key[i:]) for i in range(len(key) + 1))
    if not key:
        return False
    return (head == "*" or head == key[0]) and _match(rest, key[1:])


class Inbox:
    """Subscription callbacks only enqueue; the owning thread does all the work with timeouts.
    Items are (tag, key, alive, payload): `alive` is None for a published payload, True or
    False for a liveliness change."""

    def __init__(self, maxsize: int = 10000):
        self.queue: queue.Queue = queue.Queue(maxsize=maxsize)
        self.dropped = 0

    def _put(self, item) -> None:
        try:
            self.queue.put_nowait(item)
        except queue.Full:
            self.dropped += 1

    def callback(self, tag: str) -> Callable[[str, bytes], None]:
        return lambda key, payload: self._put((tag, key, None, payload))

    def liveliness(self, tag: str) -> Callable[[str, bool], None]:
        return lambda key, alive: self._put((tag, key, alive, b""))

    def get(self, timeout: float):
        """(tag, key, alive, payload) or None after `timeout` seconds."""
        try:
            return self.queue.get(timeout=timeout)
        except queue.Empty:
            return None
