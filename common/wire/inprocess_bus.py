"""The reference transport: a `Hub` inside one process, and the `Bus` of each party on it.

Publishing calls every matching subscription's callback in the publisher's thread (callbacks
only enqueue). Tokens live until undeclared or until their bus is closed, which is how a party
that ends disappears for the others. No network, no zenoh: the pools and workers run on it
exactly as over zenoh, as threads of one process.
"""
from __future__ import annotations

import itertools
import threading
from typing import Callable

from common.wire.bus import matches


class Hub:
    """What the parties of one process share: subscriptions, liveliness watches, tokens."""

    def __init__(self):
        self.lock = threading.RLock()
        self.subscriptions: dict[int, tuple[str, Callable]] = {}
        self.watches: dict[int, tuple[str, Callable]] = {}
        self.tokens: dict[int, str] = {}
        self.ids = itertools.count(1)
        self.published = 0

    def bus(self) -> "HubBus":
        return HubBus(self)


class _Entry:
    def __init__(self, bus: "HubBus", table: dict, entry_id: int, on_gone=None):
        self.bus, self.table, self.id, self.on_gone = bus, table, entry_id, on_gone

    def undeclare(self) -> None:
        with self.bus.hub.lock:
            value = self.table.pop(self.id, None)
            self.bus.entries.discard(self)
        if value is not None and self.on_gone is not None:
            self.on_gone(value)


class HubBus:
    """One party's bus on a Hub (what a session is over zenoh)."""

    def __init__(self, hub: Hub):
        self.hub = hub
        self.entries: set[_Entry] = set()
        self.closed = False

    def _declare(self, table: dict, value, on_gone=None) -> _Entry:
        with self.hub.lock:
            if self.closed:
                raise RuntimeError("the bus is closed")
            entry = _Entry(self, table, next(self.hub.ids), on_gone)
            table[entry.id] = value
            self.entries.add(entry)
            return entry

    def publish(self, key: str, payload: bytes, *, lossy: bool = False) -> None:
        with self.hub.lock:
            targets = [cb for expr, cb in self.hub.subscriptions.values() if matches(expr, key)]
            self.hub.published += 1
        for callback in targets:
            callback(key, bytes(payload))

    def subscribe(self, key_expr: str, on_sample: Callable[[str, bytes], None]) -> _Entry:
        return self._declare(self.hub.subscriptions, (key_expr, on_sample))

    def announce(self, key: str) -> _Entry:
        with self.hub.lock:
            entry = self._declare(self.hub.tokens, key, on_gone=self._token_gone)
            watchers = self._watchers(key)
        for callback in watchers:
            callback(key, True)
        return entry

    def watch(self, key_expr: str, on_change: Callable[[str, bool], None]) -> _Entry:
        with self.hub.lock:
            entry = self._declare(self.hub.watches, (key_expr, on_change))
            present = [k for k in self.hub.tokens.values() if matches(key_expr, k)]
            for key in present:   # under the lock: no change can overtake the history
                on_change(key, True)
        return entry

    def _watchers(self, key: str) -> list[Callable]:
        return [cb for expr, cb in self.hub.watches.values() if matches(expr, key)]

    def _token_gone(self, key: str) -> None:
        with self.hub.lock:
            watchers = self._watchers(key)
            if key in self.hub.tokens.values():   # another party still holds the same key
                return
        for callback in watchers:
            callback(key, False)

    def close(self) -> None:
        """Undeclare everything of this party (its tokens disappear for the others)."""
        with self.hub.lock:
            entries = list(self.entries)
        for entry in entries:
            entry.undeclare()
        with self.hub.lock:
            self.closed = True
