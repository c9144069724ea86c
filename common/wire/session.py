"""Opening zenoh sessions the same way in every process.

Sessions never scout by multicast: endpoints are always explicit, so tests bind only
loopback and two runs never find each other by accident.
"""
from __future__ import annotations

import json
import os
import socket
from contextlib import contextmanager
from typing import Callable, Iterator

import zenoh


def free_port(host: str = "127.0.0.1") -> int:
    """A port that was free a moment ago: it is released before anyone binds it, so another
    process may take it first. Listen with `listening_session`, which retries then."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return s.getsockname()[1]


def listening_session(configure: Callable[[str], zenoh.Config] | None = None, *,
                      host: str = "127.0.0.1", scheme: str = "tcp",
                      attempts: int = 20) -> tuple[zenoh.Session, str]:
    """An open session listening on a free port of `host`, and its endpoint ("tcp/host:port");
    the caller closes it. `configure(endpoint)` makes its config (default: a router listening
    there). A port taken between free_port() and zenoh's bind makes the open fail: then
    another one is tried."""
    configure = configure or (lambda endpoint: make_config("router", listen=[endpoint]))
    for attempt in range(attempts):
        endpoint = f"{scheme}/{host}:{free_port(host)}"
        try:
            return zenoh.open(configure(endpoint)), endpoint
        except zenoh.ZError as exc:
            if "in use" not in str(exc) or attempt == attempts - 1:
                raise
    raise AssertionError("unreachable")


@contextmanager
def open_listening(configure: Callable[[str], zenoh.Config] | None = None,
                   **kw) -> Iterator[tuple[zenoh.Session, str]]:
    """listening_session(), closed on exit."""
    session, endpoint = listening_session(configure, **kw)
    try:
        yield session, endpoint
    finally:
        session.close()


def make_config(mode: str | None = "client", connect: list[str] | None = None,
                listen: list[str] | None = None, config_file: str | None = None,
                connect_timeout_s: float = 10.0, lease_ms: int | None = None) -> zenoh.Config:
    """A zenoh config: the file if given (then endpoints given here override it, and `mode` if
    not None; without a file, None means client).

    `lease_ms` (or MAPP_ZENOH_LEASE_MS) is how long a silent peer stays alive: a frozen
    process loses its liveliness tokens after it (zenoh's default is 10 s).
    """
    config = zenoh.Config.from_file(config_file) if config_file else zenoh.Config()
    if not config_file or mode:
        config.insert_json5("mode", json.dumps(mode or "client"))
    config.insert_json5("scouting/multicast/enabled", "false")
    if not config_file:
        # open() of a router or peer otherwise waits scouting/delay (500 ms) for scouted peers;
        # with multicast off and explicit endpoints there are none to wait for (a config file
        # that enables gossip keeps its own delay).
        config.insert_json5("scouting/delay", "0")
    lease_ms = lease_ms or int(os.environ.get("MAPP_ZENOH_LEASE_MS", "0")) or None
    if lease_ms:
        config.insert_json5("transport/link/tx/lease", str(int(lease_ms)))
    if connect:
        config.insert_json5("connect/endpoints", json.dumps(connect))
        config.insert_json5("connect/timeout_ms", str(int(connect_timeout_s * 1000)))
    if listen is not None:
        config.insert_json5("listen/endpoints", json.dumps(listen))
    return config


def config_from_env_and_args(connect: list[str] | None, listen: list[str] | None,
                             config_file: str | None, mode: str | None = None) -> zenoh.Config:
    """Command-line endpoints win over MAPP_ZENOH_CONNECT / MAPP_ZENOH_LISTEN / MAPP_ZENOH_CONFIG;
    the mode is `mode`, else the config file's, else client."""
    env_connect = [e for e in os.environ.get("MAPP_ZENOH_CONNECT", "").split(",") if e]
    env_listen = [e for e in os.environ.get("MAPP_ZENOH_LISTEN", "").split(",") if e]
    return make_config(mode, connect or env_connect or None, listen or env_listen or None,
                       config_file or os.environ.get("MAPP_ZENOH_CONFIG") or None)


@contextmanager
def open_session(config: zenoh.Config) -> Iterator[zenoh.Session]:
    """A session that is always closed explicitly (an unclosed one hangs the interpreter)."""
    session = zenoh.open(config)
    try:
        yield session
    finally:
        session.close()
