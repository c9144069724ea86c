"""`Endpoint`: one process's end of the wire, the only place messages are sent and received.

Sends are numbered (the sequence number the receivers' replay guard checks) and counted;
everything a process subscribes to, liveliness included, lands in one inbox that the owning
thread drains with a timeout. Every drop is counted, by reason.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from common.wire import protocol as P
from common.wire.bus import Bus, Inbox


@dataclass(frozen=True)
class Received:
    """One item of the inbox: a valid message (`msg`), a liveliness change (`alive` True or
    False), or a sample taken as it is (`msg` None, `alive` None: a listen(..., decode=False))."""
    tag: str
    key: str
    msg: dict | None = None
    alive: bool | None = None


class Endpoint:
    def __init__(self, bus: Bus, run: str, sender: str):
        self.bus = bus
        self.run = run
        self.sender = sender
        self.inbox = Inbox()
        self.guard = P.ReplayGuard()
        self.seq = 0
        self.sent_messages = 0
        self.sent_bytes = 0
        self.drops: dict[str, int] = {}
        self._guards: dict[str, P.ReplayGuard | None] = {}   # tag -> its guard (None: raw)
        self._liveliness: set[str] = set()
        self._entities: list = []

    # --- subscriptions ------------------------------------------------------------------------
    def listen(self, key: str, tag: str, *, guard: P.ReplayGuard | None = None,
               decode: bool = True) -> None:
        """Messages on `key` come tagged `tag`, checked by `guard` (default: the endpoint's;
        a stream whose order another subscription cannot tell needs its own)."""
        self._guards[tag] = (guard or self.guard) if decode else None
        self._entities.append(self.bus.subscribe(key, self.inbox.callback(tag)))

    def watch(self, key: str, tag: str) -> None:
        """Liveliness tokens on `key` (those already there first) come tagged `tag`."""
        self._liveliness.add(tag)
        self._entities.append(self.bus.watch(key, self.inbox.liveliness(tag)))

    def announce(self, key: str):
        """This process's liveliness token (the caller undeclares it to disappear)."""
        return self.bus.announce(key)

    def close(self) -> None:
        for entity in reversed(self._entities):
            entity.undeclare()
        self._entities = []

    # --- sending ------------------------------------------------------------------------------
    def numbered(self, mtype: str, **body: Any) -> bytes:
        """The next message of this sender, encoded (send puts it)."""
        self.seq += 1
        return P.encode(mtype, self.run, self.sender, self.seq, **body)

    def send(self, key: str, mtype: str, *, lossy: bool = False, **body: Any) -> None:
        """Put a message; control messages are never dropped under load, a `lossy` one (the
        pose stream, where the next sample supersedes the last) may be."""
        payload = self.numbered(mtype, **body)
        self.sent_messages += 1
        self.sent_bytes += len(payload)
        self.bus.publish(key, payload, lossy=lossy)

    # --- receiving ----------------------------------------------------------------------------
    def drop(self, why: str) -> None:
        self.drops[why] = self.drops.get(why, 0) + 1

    @property
    def dropped(self) -> int:
        return sum(self.drops.values())

    def receive(self, timeout: float) -> Received | None:
        """The next valid item, waiting up to `timeout`; invalid messages are counted and
        skipped (the wait is not restarted for them)."""
        item = self.inbox.get(timeout)
        while item is not None:
            received = self.read(item)
            if received is not None:
                return received
            item = self.inbox.get(0.0)
        return None

    def drain(self, timeout: float) -> list[Received]:
        """Everything that arrived, after waiting up to `timeout` for the first item."""
        out = []
        received = self.receive(timeout)
        while received is not None:
            out.append(received)
            received = self.receive(0.0)
        return out

    def read(self, item) -> Received | None:
        """An inbox item (tag, key, alive, payload) read: None for an invalid message (counted)."""
        tag, key, alive, payload = item
        if tag in self._liveliness:
            return Received(tag, key, alive=bool(alive))
        guard = self._guards.get(tag, self.guard)
        if guard is None:
            return Received(tag, key)
        msg, why = guard.accept(payload, self.run)
        if msg is None:
            self.drop(why)
            return None
        return Received(tag, key, msg)
