"""`mapp serve`: the evaluator compiled (or loaded), the state folder locked, the router
embedded (or joined), the warm workers started, then the service's loop until Ctrl-C or
SIGTERM. Jobs that run then stay `running` in the store and resume on the next start."""
from __future__ import annotations

import fcntl
import os
import signal
import sys
from pathlib import Path

from common.wire.service_protocol import DEFAULT_ENDPOINT

PROG = "mapp serve"


def default_state(service: str) -> Path:
    """The per-user state folder: $XDG_STATE_HOME/mapp/SERVICE (~/.local/state/mapp/SERVICE)."""
    base = os.environ.get("XDG_STATE_HOME") or str(Path.home() / ".local" / "state")
    return Path(base) / "mapp" / service

def _say(text: str) -> None:
    print(f"{PROG}: {text}", file=sys.stderr, flush=True)


def _lock(state: Path):
    """An exclusive lock on the state folder (None if another mapp serve holds it)."""
    state.mkdir(parents=True, exist_ok=True)
    handle = open(state / "serve.lock", "a+")
    try:
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        handle.close()
        return None
    handle.seek(0)
    handle.truncate()
    handle.write(f"{os.getpid()}\n")
    handle.flush()
    return handle


def worker_endpoint(listen: list[str] | None, connect: list[str] | None) -> str:
    """Where the local workers connect: the router joined, else the embedded one (an address
    that listens on every interface is reached on the loopback)."""
    if connect:
        return connect[0]
    endpoint = (listen or [DEFAULT_ENDPOINT])[0]
    return endpoint.replace("/0.0.0.0:", "/127.0.0.1:").replace("/[::]:", "/[::1]:")


def cmd_serve(args) -> int:
    for name in ("agents", "trackers"):
        value = getattr(args, name)
        if value is not None and value < 0:
            _say(f"--{name}: must be >= 0")
            return 2
    state = Path(args.state) if args.state else default_state(args.service)
    try:
        lock = _lock(state)
    except OSError as exc:
        _say(f"--state {state}: cannot use the state folder ({exc.strerror or exc})")
        return 2
    if lock is None:
        _say(f"--state {state}: in use by another mapp serve")
        return 2
    return _serve(args, state)


def _serve(args, state: Path) -> int:
    import zenoh
    from common.wire.session import make_config
    from common.wire.zenoh_bus import open_bus
    from .local_workers import LocalWorkers
    from .server import Service
    # as the workers do: without --listen, MAPP_ZENOH_CONNECT / MAPP_ZENOH_CONFIG (a container)
    env_connect = [e for e in os.environ.get("MAPP_ZENOH_CONNECT", "").split(",") if e]
    connect = args.connect or (None if args.listen else env_connect or None)
    config_file = args.config or ((os.environ.get("MAPP_ZENOH_CONFIG") or None) if connect
                                  else None)
    listen = args.listen or (None if connect else [DEFAULT_ENDPOINT])
    try:
        config = make_config(None if config_file else ("router" if listen else "client"),
                             connect=connect, listen=listen, config_file=config_file)
    except Exception as exc:
        _say(f"bad zenoh configuration: {exc}")
        return 2
    endpoint = worker_endpoint(listen, connect)
    agents = args.agents
    trackers = agents if args.trackers is None else args.trackers
    signal.signal(signal.SIGTERM, _interrupt)
    from coordinator.planning import compile_evaluator
    from coordinator.progress import Progress
    try:
        with open_bus(config) as bus:   # the router first: clients may connect and wait
            problem = compile_evaluator(Progress(0, 0))   # before any agent loads the kernels
            if problem:
                _say(problem)
                return 1
            local = LocalWorkers(args.service, endpoint, {"agent": agents, "tracker": trackers},
                                 state / "logs", config=config_file, on_event=_say)
            service = Service(bus, args.service, state, local_workers=local,
                              agent_wait=args.agent_wait)
            where = f"listening on {', '.join(listen)}" if listen else f"on {endpoint}"
            return service.serve(ready=lambda: _say(
                f"service {args.service!r} {where}, {agents} agents and {trackers} trackers "
                f"starting here, state {state}"))
    except KeyboardInterrupt:
        _say("stopped; running jobs resume when the service starts again")
        return 0
    except zenoh.ZError as exc:
        _say(f"zenoh: {exc} (is another mapp serve or router on "
             f"{', '.join(listen or connect)}?)")
        return 1


def _interrupt(*_args) -> None:
    raise KeyboardInterrupt
