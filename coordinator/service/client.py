"""The client side of `mapp serve` (`mapp submit`, `mapp jobs`, `mapp result`, `mapp cancel`):
requests to the service's inbox, answers on the client's own inbox, with a timeout on every
wait. A request is re-sent until it is answered (the service answers a re-sent one as the
first: a submission is queued once), also across a restart of the service.
"""
from __future__ import annotations

import os
import time
import uuid
from pathlib import Path
from typing import Callable

from common.wire import service_protocol as S
from common.wire.bus import Bus
from common.wire.endpoint import Endpoint

TERMINAL = {"submitted", "refused", "jobs", "outcome"}
RESEND_S = 3.0


class ServiceError(RuntimeError):
    """No answer from the service, or a refusal (`code`: the exit code it calls for)."""

    def __init__(self, reason: str, code: int = 1):
        super().__init__(reason)
        self.code = code


class Client:
    def __init__(self, bus: Bus, service: str):
        import socket
        self.service = service
        self.id = f"client-{socket.gethostname()}-{os.getpid()}-{os.urandom(3).hex()}".replace(
            ".", "_")
        self.endpoint = Endpoint(bus, service, self.id)
        self.backlog: list[dict] = []   # messages read while waiting for something else
        self.service_up = False
        self.service_returns = 0        # times the service appeared (a restart counts)
        self.token = None

    def __enter__(self) -> "Client":
        ep = self.endpoint
        ep.listen(S.client_inbox(self.service, self.id), "inbox")
        ep.watch(S.service_alive(self.service), "service")
        self.token = ep.announce(S.client_alive(self.service, self.id))
        return self

    def __exit__(self, *_exc) -> None:
        self.token.undeclare()
        self.endpoint.close()

    def _pump(self, timeout: float) -> None:
        for item in self.endpoint.drain(timeout):
            if item.tag == "service":
                if item.alive and not self.service_up:
                    self.service_returns += 1
                self.service_up = bool(item.alive)
            else:
                self.backlog.append(item.msg)

    def wait_service(self, timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while not self.service_up and time.monotonic() < deadline:
            self._pump(0.1)
        return self.service_up

    def ask(self, mtype: str, *, timeout: float = 60.0, **body) -> tuple[dict, list[dict]]:
        """Send a request; (its answer, the messages of the request that came before it, e.g.
        a result's file pieces). ServiceError after `timeout` without an answer, or with a
        refusal."""
        request = uuid.uuid4().hex
        deadline = time.monotonic() + timeout
        sent_at = -RESEND_S
        parts: list[dict] = []
        while time.monotonic() < deadline:
            if self.service_up and time.monotonic() - sent_at >= RESEND_S:
                self.endpoint.send(S.service_inbox(self.service), mtype, request=request,
                                   reply_to=self.id, **body)
                sent_at = time.monotonic()
            self._pump(0.1)
            mine = [m for m in self.backlog if m.get("request") == request]
            self.backlog = [m for m in self.backlog if m.get("request") != request]
            for msg in mine:
                if msg["type"] == "refused":
                    raise ServiceError(msg["reason"], msg["code"])
                if msg["type"] in TERMINAL:
                    return msg, parts
                parts.append(msg)
        raise ServiceError(f"no answer from service {self.service!r} within {timeout:.0f} s")

    def follow(self, job: str, on_line: Callable[[dict], None], *, after: int = -1,
               timeout: float | None = None) -> str:
        """Every line of the job after `after`, in order, as it comes, until the job has
        finished; its final state. The watch is renewed whenever the service comes back."""
        next_n = after + 1
        held: dict[int, dict] = {}
        finished: dict | None = None
        watched_at = None
        requests: set[str] = set()
        deadline = None if timeout is None else time.monotonic() + timeout
        while deadline is None or time.monotonic() < deadline:
            if self.service_up and watched_at != self.service_returns:
                requests.add(uuid.uuid4().hex)
                self.endpoint.send(S.service_inbox(self.service), "watch", job=job,
                                   after=next_n - 1, request=max(requests), reply_to=self.id)
                watched_at = self.service_returns
            self._pump(0.2)
            for msg in self._take(job, requests):
                if msg["type"] == "refused":
                    raise ServiceError(msg["reason"], msg["code"])
                if msg["type"] == "line" and msg["n"] >= next_n:
                    held[msg["n"]] = msg
                elif msg["type"] == "finished":
                    finished = msg
            while next_n in held:
                on_line(held.pop(next_n))
                next_n += 1
            if finished is not None and next_n >= finished.get("lines", 0):
                return finished["state"]
        raise ServiceError(f"job {job} did not finish within {timeout:.0f} s")

    def _take(self, job: str, requests: set[str]) -> list[dict]:
        """The job's lines and end, and the answers to the watch requests, from the backlog."""
        def mine(m: dict) -> bool:
            return ((m.get("job") == job and m["type"] in ("line", "finished"))
                    or m.get("request") in requests)
        taken = [m for m in self.backlog if mine(m)]
        self.backlog = [m for m in self.backlog if not mine(m)]
        return taken

    def result(self, job: str, timeout: float = 120.0) -> tuple[dict, dict[str, bytes]]:
        """(the job's outcome message, its files); the files are checked for completeness."""
        outcome, parts = self.ask("fetch_result", job=job, timeout=timeout)
        pieces: dict[str, dict[int, bytes]] = {}
        for msg in parts:
            if msg["type"] == "file":
                pieces.setdefault(msg["name"], {})[msg["offset"]] = msg["data"]
        files = {}
        for name, size in outcome["files"]:
            data = b"".join(chunk for _, chunk in sorted(pieces.get(name, {}).items()))
            if len(data) != size:
                raise ServiceError(f"job {job}: {name} arrived incomplete ({len(data)} of "
                                   f"{size} bytes)")
            files[name] = data
        return outcome, files


def write_files(out: Path, files: dict[str, bytes]) -> None:
    """The job's files into `out`, each written atomically (a temporary file, then renamed)."""
    out.mkdir(parents=True, exist_ok=True)
    for name, data in files.items():
        if "/" in name or name.startswith("."):
            continue   # only plain names: a file of the job stays in `out`
        tmp = out / f".{name}.{os.getpid()}.tmp"
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, out / name)
