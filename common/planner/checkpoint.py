"""Checkpoints of the coordinator's state after every epoch, for `mapp-coordinator --resume`.

Agents hold nothing that matters (explicit memory), so the accepted curves, their versions,
the running totals and the history are the whole state of a run. `to_dict` is what is saved
(by coordinator.checkpoint_writer, off the critical path), `load` reads it back.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from common.world import limits
from common.planner.coevolution import Coevolution, EpochRecord
from common.planner.messages import SharedCurve
from common.curves.encoding import Curve
from common.world.model import Scenario

CHECKPOINT_FORMAT = "mapp-checkpoint/1"


class CheckpointError(ValueError):
    pass


@dataclass(frozen=True)
class State:
    """What a checkpoint saves, as it was when captured (every piece immutable, or a copy)."""

    scenario: Scenario
    schedule: str
    epoch: int
    cost: float
    violation: float
    evaluations: int
    shared: tuple[SharedCurve, ...]
    history: tuple[dict, ...]


def capture(coevo: Coevolution) -> State:
    """The state to save, cheap enough for the coordinator's critical path: to_dict and its
    JSON can follow on another thread."""
    return State(coevo.scenario, coevo.schedule, coevo.epoch, coevo.cost, coevo.violation,
                 coevo.evaluations, tuple(coevo.shared),
                 tuple(dict(vars(h)) for h in coevo.history))


def to_dict(coevo: Coevolution | State) -> dict:
    state = coevo if isinstance(coevo, State) else capture(coevo)
    return {
        "format": CHECKPOINT_FORMAT,
        "scenario": state.scenario.to_dict(),
        "schedule": state.schedule,
        "epoch": state.epoch,
        "cost": state.cost,
        "violation": state.violation,
        "evaluations": state.evaluations,
        "shared": [{"robot": s.robot, "version": s.version, **s.curve.to_wire()}
                   for s in state.shared],
        "history": list(state.history),
    }


def load(path: Path, scenario: Scenario) -> Coevolution:
    """The coordinator's state from `path`; the scenario must be the one that was planned."""
    try:
        data = json.loads(limits.read_file(path, "plan_file_bytes"))
    except limits.LimitError as exc:
        raise CheckpointError(f"{path}: {exc}") from None
    except (OSError, ValueError, RecursionError) as exc:   # ValueError: JSON, UTF-8, digits
        raise CheckpointError(f"{path}: cannot read checkpoint: {str(exc)[:200]}") from None
    return from_dict(data, scenario, source=str(path))


def from_dict(data, scenario: Scenario, *, source: str = "checkpoint") -> Coevolution:
    """The coordinator's state from a checkpoint document (`to_dict`'s; `source` names it in
    errors), of `scenario`."""
    path = source
    if not isinstance(data, dict) or data.get("format") != CHECKPOINT_FORMAT:
        raise CheckpointError(f"{path}: not a {CHECKPOINT_FORMAT} file")
    try:
        coevo = Coevolution(scenario, data["schedule"])
    except (KeyError, TypeError, ValueError) as exc:
        raise CheckpointError(f"{path}: malformed checkpoint: {exc!r}") from exc
    # (the scenario as planned: with the free points the coordinator chose for it)
    if data.get("scenario") != coevo.scenario.to_dict():
        raise CheckpointError(f"{path}: the checkpoint is of another scenario or settings")
    try:
        shared = [SharedCurve(int(s["robot"]), int(s["version"]), Curve.from_wire(s))
                  for s in data["shared"]]
        if [s.robot for s in shared] != list(range(len(scenario.robots))):
            raise ValueError("shared: expected one curve per robot, in order")
        coevo.restore(shared, epoch=int(data["epoch"]),
                      cost=float("inf") if data["cost"] is None else float(data["cost"]),
                      violation=(float("inf") if data["violation"] is None
                                 else float(data["violation"])),
                      evaluations=int(data["evaluations"]),
                      history=[EpochRecord(**h) for h in data["history"]])
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise CheckpointError(f"{path}: malformed checkpoint: {exc!r}") from exc
    return coevo
