"""A plan entry's motions (docs/formats.md, "motions"): the turn on the spot before its drive,
the drive along its curve (forward, or in reverse), the turn after it. One reader for the
dense check and the trackers; `plan.check_plan` refuses malformed lists first (by field), and
`checked_motions` runs that check for a reader that gets an entry from elsewhere (the wire)."""
from __future__ import annotations

import math
from dataclasses import dataclass

from common.plans.plan import DRIVE, TURN, PlanError, check_entry_motions
from common.world.motion import FORWARD, REVERSE


@dataclass(frozen=True)
class Turn:
    """A turn on the spot by `angle` rad (counter-clockwise positive) in [start, end] s."""
    angle: float
    start: float
    duration: float

    @property
    def end(self) -> float:
        return self.start + self.duration


@dataclass(frozen=True)
class Drive:
    direction: str
    start: float
    duration: float
    speed: float


@dataclass(frozen=True)
class EntryMotions:
    """A plan entry's motions (docs/formats.md). An entry without them (the paper's) drives
    its curve forward and turns nowhere."""
    model: str | None = None        # the entry's `model`; None: it names none
    start_turn: Turn | None = None
    drive: Drive | None = None
    goal_turn: Turn | None = None

    @property
    def direction(self) -> str:
        return self.drive.direction if self.drive else FORWARD

    @property
    def heading_offset(self) -> float:
        """The robot's heading less the curve's tangent while it drives."""
        return math.pi if self.direction == REVERSE else 0.0

    @property
    def reverse(self) -> bool:
        return self.direction == REVERSE

    @property
    def turn_seconds(self) -> tuple[float, float]:
        """(start turn, goal turn) durations in seconds, 0 for a turn that is not there."""
        return (self.start_turn.duration if self.start_turn else 0.0,
                self.goal_turn.duration if self.goal_turn else 0.0)

    @property
    def turns(self) -> tuple[tuple[str, Turn], ...]:
        return tuple((name, t) for name, t in (("start", self.start_turn),
                                               ("goal", self.goal_turn)) if t is not None)


def motions_of(entry: dict) -> EntryMotions:
    """The motions of a plan entry whose fields plan.check_plan accepted: the turn before the
    drive is the start turn, the one after it the goal turn."""
    start_turn = drive = goal_turn = None
    for m in entry.get("motions") or ():
        if m["kind"] == DRIVE:
            drive = Drive(m["direction"], float(m["start"]), float(m["duration"]),
                          float(m["speed"]))
        elif m["kind"] == TURN:
            turn = Turn(float(m["angle"]), float(m["start"]), float(m["duration"]))
            if drive is None:
                start_turn = turn
            else:
                goal_turn = turn
    return EntryMotions(entry.get("model"), start_turn, drive, goal_turn)


def checked_motions(entry: dict) -> EntryMotions | None:
    """The motions of an entry not known to have passed check_plan; None without any (the
    paper's robot), ValueError naming the robot and the field for a malformed list."""
    if entry.get("motions") is None:
        return None
    try:
        check_entry_motions(f"robot {entry.get('id')!r}", entry)
    except PlanError as exc:
        raise ValueError(str(exc)) from None
    return motions_of(entry)


def finish_time(entry: dict) -> float:
    """When a plan entry's robot is done: its arrival (departure + travel time), or the end of
    its turn on the spot at the goal."""
    arrival = float(entry.get("departure") or 0.0) + float(entry["travel_time"])
    goal = motions_of(entry).goal_turn
    return arrival if goal is None else max(arrival, goal.end)
