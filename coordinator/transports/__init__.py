"""The transports of `mapp run --transport NAME`: the module coordinator/transports/NAME.py.

A transport module has `HELP` (a line for --help) and `run(scenario, args, progress, started,
out, track, ros2) -> RunResult`: it plans and tracks one run through
`coordinator.pipeline.run_pipeline` with pools of its own (an `AgentPool` and a `TrackerPool`).
It may have `refusal(scenario, args, track) -> str | None`: why it cannot run this scenario on
this machine (asked before anything starts; `mapp run` exits 2 with it).
A new transport is a new module here; nothing else names it. Every `mapp` command lists the
transports, so a module imports only the standard library at its top (the rest inside `run`);
a module whose name starts with `_` is not a transport.
"""
from __future__ import annotations

import importlib
import pkgutil
from types import ModuleType


def names() -> list[str]:
    """The transports, `zenoh` (the default) first."""
    found = [m.name for m in pkgutil.iter_modules(__path__) if not m.name.startswith("_")]
    return sorted(found, key=lambda name: (name != "zenoh", name))


def transport(name: str) -> ModuleType:
    return importlib.import_module(f"{__name__}.{name}")


def help_lines() -> list[str]:
    """`NAME: HELP` for each transport (one that cannot be imported says why, so that the other
    commands still work)."""
    out = []
    for name in names():
        try:
            out.append(f"{name}: {transport(name).HELP}")
        except Exception as exc:   # a broken transport must not break mapp validate
            out.append(f"{name}: cannot be loaded ({type(exc).__name__}: {exc})")
    return out
