"""Keys and messages of `mapp serve` (docs/protocol.md, "The planning service").

Everything lives under `mapp/S/` (S: the service id): the service's presence and inbox, the
warm pool's workers (`pool/<kind>/<worker>`), the clients, and one run namespace per start of
a job (`job/<job>/<attempt>`), in which the job's agents and trackers speak the protocol of a
run (common.wire.protocol) as `mapp run`'s do. The messages use the same envelope and checks.
"""
from __future__ import annotations

import re

from common.wire import protocol as P

SERVICE_ID = re.compile(r"^[A-Za-z0-9_-]{1,64}$")
DEFAULT_SERVICE = "service"
DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"   # the port rmw_zenohd uses
KINDS = ("agent", "tracker")
FILE_CHUNK = 1 << 20                      # a file travels in pieces of 1 MiB


def service_alive(service: str) -> str:
    return P.key(service, "alive")


def service_inbox(service: str) -> str:
    return P.key(service, "inbox")


def worker_alive(service: str, kind: str = "*", worker: str = "*") -> str:
    return P.key(service, "pool", kind, worker, "alive")


def worker_inbox(service: str, kind: str, worker: str) -> str:
    return P.key(service, "pool", kind, worker, "inbox")


def client_alive(service: str, client: str = "*") -> str:
    return P.key(service, "client", client, "alive")


def client_inbox(service: str, client: str) -> str:
    return P.key(service, "client", client, "inbox")


def job_run(service: str, job: str, attempt: int) -> str:
    """The run namespace of one start of a job: a restarted job gets a fresh one, so workers
    still left in an interrupted attempt cannot mix with the new one."""
    return f"{service}/job/{job}/{attempt}"


_REQUEST = {"request": str, "reply_to": str}
P._FIELDS.update({
    # the warm pool
    "join": {"job_run": str, "job": str},
    "idle": {"kind": str, "pid": int, "host": str},
    # clients -> service
    "submit": {**_REQUEST, "scenario": dict, "options": dict},
    "list": dict(_REQUEST),
    "fetch_result": {**_REQUEST, "job": str},
    "cancel": {**_REQUEST, "job": str},
    "watch": {**_REQUEST, "job": str, "after": int},
    # service -> clients
    "submitted": {"request": str, "job": str},
    "refused": {"request": str, "reason": str, "code": int},
    "jobs": {"request": str, "jobs": list},
    "file": {"request": str, "job": str, "name": str, "offset": int, "size": int,
             "data": bytes},
    "outcome": {"request": str, "job": str, "state": str, "files": list},
    "line": {"job": str, "n": int, "text": str},
    "finished": {"job": str, "state": str},
})
