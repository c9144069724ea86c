"""The transports of `mapp run --transport NAME`: the module coordinator/transports/NAME.py.

A transport module has `HELP` (a line for --help) and `run(scenario, args, progress, started,
out, track, ros2) -> RunResult`: it plans and tracks one run through
`coordinator.pipeline.run_pipeline` with pools of its own (an `AgentPool` and a `TrackerPool`).
A new transport is a new module here; nothing else names it.
"""
from __future__ import annotations

import importlib
import pkgutil
from types import ModuleType


def names() -> list[str]:
    """The transports, `zenoh` (the default) first."""
    found = sorted(m.name for m in pkgutil.iter_modules(__path__) if not m.name.startswith("_"))
    return sorted(found, key=lambda name: name != "zenoh")


def transport(name: str) -> ModuleType:
    return importlib.import_module(f"{__name__}.{name}")
