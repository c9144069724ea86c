"""What every worker process shares: its session, inbox, coordinator watch and message checks."""
from __future__ import annotations

import argparse
import os
import signal
import socket
import time
from collections import deque

from common.process import exit_now, log, peak_rss_mb
from common.wire import protocol as P
from common.wire.bus import Bus
from common.wire.endpoint import Endpoint, Received


def default_worker_id() -> str:
    return f"{socket.gethostname()}-{os.getpid()}-{os.urandom(3).hex()}".replace(".", "_")


def raise_keyboard_interrupt(*_args) -> None:
    raise KeyboardInterrupt


def stop_on_sigterm() -> None:
    """SIGTERM takes the same clean path as Ctrl-C: sessions are closed on the way out."""
    signal.signal(signal.SIGTERM, raise_keyboard_interrupt)


class Worker:
    """Base of `mapp-agent` and `mapp-tracker`: subclasses name their keys and handlers."""

    role = "worker"

    def __init__(self, bus: Bus, run: str, worker_id: str, *, idle_timeout: float = 300.0):
        self.bus = bus
        self.run = run
        self.id = worker_id
        self.idle_timeout = idle_timeout
        self.endpoint = Endpoint(bus, run, worker_id)
        self.deferred: deque[Received] = deque()   # read while waiting for something else
        self.coordinator_seen = False
        self.coordinator_gone = False
        self.stopping = False

    # --- subclass hooks -----------------------------------------------------------------------
    def inbox_key(self) -> str:
        raise NotImplementedError

    def alive_key(self) -> str:
        raise NotImplementedError

    def extra_subscriptions(self) -> list[tuple[str, str]]:
        """(key expression, tag) pairs to subscribe to besides the inbox."""
        return []

    def handlers(self) -> dict:
        """message type -> method(msg) for inbox messages."""
        return {"stop": self.on_stop}

    def on_tagged(self, tag: str, msg: dict) -> None:
        """A valid message from an extra subscription."""

    # --- messaging ----------------------------------------------------------------------------
    def send(self, key: str, mtype: str, *, lossy: bool = False, **body) -> None:
        self.endpoint.send(key, mtype, lossy=lossy, **body)

    def drop(self, why: str) -> None:
        self.endpoint.drop(why)

    @property
    def dropped(self) -> int:
        return self.endpoint.dropped

    def process_stats(self) -> dict:
        """What this process sent and its peak memory, for the report."""
        return {"messages_sent": self.endpoint.sent_messages,
                "bytes_sent": self.endpoint.sent_bytes, "max_rss_mb": peak_rss_mb(),
                "dropped": self.dropped}

    def to_coordinator(self, mtype: str, **body) -> None:
        self.send(P.coordinator_inbox(self.run), mtype, **body)

    def next_item(self, timeout: float) -> tuple[bool, Received | None]:
        """(whether anything arrived, the valid item read from it) within `timeout`."""
        item = self.endpoint.inbox.get(timeout)
        return item is not None, None if item is None else self.endpoint.read(item)

    # --- main loop ----------------------------------------------------------------------------
    def serve(self) -> int:
        self.endpoint.listen(self.inbox_key(), "inbox")
        for key, tag in self.extra_subscriptions():
            self.endpoint.listen(key, tag)
        self.endpoint.watch(P.coordinator_alive(self.run), "coordinator")
        # Announce only once the inbox listens: the coordinator may write the moment it sees us.
        token = self.endpoint.announce(self.alive_key())
        try:
            return self._loop()
        finally:
            token.undeclare()
            self.endpoint.close()

    def _loop(self) -> int:
        last_activity = time.monotonic()
        while not self.stopping:
            if self.deferred:
                arrived, item = True, self.deferred.popleft()
            else:
                arrived, item = self.next_item(0.5)
            if not arrived:
                if self.coordinator_gone:
                    log(f"{self.role} {self.id}: coordinator gone, exiting")
                    return 0
                # Once the run's coordinator is up, wait for it however long it plans (trackers
                # hear nothing until the plan is made); it tells us to stop, or its token goes.
                if (not self.coordinator_seen
                        and time.monotonic() - last_activity > self.idle_timeout):
                    log(f"{self.role} {self.id}: no coordinator and no work for "
                        f"{self.idle_timeout:.0f} s, exiting")
                    return 0
                continue
            last_activity = time.monotonic()
            if item is not None:
                self.handle(item)
        return 0

    def handle(self, item: Received) -> None:
        if item.tag == "coordinator":
            if item.alive:
                self.coordinator_seen = True
            elif self.coordinator_seen:
                self.coordinator_gone = True
            return
        if item.tag != "inbox":
            self.on_tagged(item.tag, item.msg)
            return
        handler = self.handlers().get(item.msg["type"])
        if handler is None:
            self.drop(f"unexpected {item.msg['type']}")
            return
        handler(item.msg)

    def on_stop(self, msg: dict) -> None:
        log(f"{self.role} {self.id}: stop ({msg['reason']})")
        self.stopping = True


def worker_arguments(prog: str, description: str) -> argparse.ArgumentParser:
    """The command line every worker shares: run id, zenoh endpoints or config, worker id."""
    p = argparse.ArgumentParser(prog=prog, description=description)
    p.add_argument("--run-id", default=os.environ.get("MAPP_RUN_ID", "default"))
    p.add_argument("--connect", action="append", help="zenoh endpoint, e.g. tcp/127.0.0.1:7447")
    p.add_argument("--listen", action="append", help="zenoh endpoint to listen on")
    p.add_argument("--config", help="zenoh config file (json5)")
    p.add_argument("--id", dest="worker_id", default=None, help="worker id (default host-pid-random)")
    p.add_argument("--idle-timeout", type=float, default=float(os.environ.get(
        "MAPP_AGENT_IDLE_TIMEOUT", "300")),
                   help="seconds to wait for the run's coordinator (with --service: for the "
                        "service) before exiting (default 300)")
    p.add_argument("--service", default=os.environ.get("MAPP_SERVICE") or None, metavar="ID",
                   help="join the warm pool of `mapp serve` ID (e.g. `service`, its default) "
                        "and serve its jobs one after the other, instead of one run")
    p.add_argument("--parent-pid", type=int, default=None, help=argparse.SUPPRESS)
    return p


def run_worker(prog: str, args: argparse.Namespace, make_service) -> int:
    """Validate the shared arguments, open the session, serve one run (or, with --service, the
    service's jobs), end the process (`exit_now`); exit codes as in docs/formats.md.
    `make_service(bus, run, worker_id, previous)` makes the worker of one run (`previous`: the
    one of this process's previous job, or None)."""
    if not P.RUN_ID.match(args.run_id):
        log(f"{prog}: --run-id: {args.run_id!r} must match [A-Za-z0-9_-]{{1,64}}")
        return 2
    from common.wire.service_protocol import SERVICE_ID
    if args.service is not None and not SERVICE_ID.match(args.service):
        log(f"{prog}: --service: {args.service!r} must match [A-Za-z0-9_-]{{1,64}}")
        return 2
    stop_on_sigterm()
    import zenoh
    from common.wire.session import config_from_env_and_args
    from common.wire.zenoh_bus import open_bus
    try:
        config = config_from_env_and_args(args.connect, args.listen, args.config)
    except Exception as exc:  # zenoh raises ZError on a bad config file
        log(f"{prog}: bad zenoh configuration: {exc}")
        return 2
    worker_id = args.worker_id or default_worker_id()
    try:
        with open_bus(config) as bus:
            if args.service is None:
                code = make_service(bus, args.run_id, worker_id, None).serve()
            else:
                from .lobby import Lobby
                code = Lobby(bus, args.service, prog.split("-")[-1], worker_id, make_service,
                             idle_timeout=args.idle_timeout, parent_pid=args.parent_pid).serve()
    except KeyboardInterrupt:
        code = 0
    except zenoh.ZError as exc:
        log(f"{prog}: zenoh: {exc}")
        code = 1
    exit_now(code)

