"""Progress of a run: a live bar on a terminal, plain log lines otherwise."""
from __future__ import annotations

import sys
import time

from common.planner.coevolution import EpochRecord


class Progress:
    def __init__(self, epochs: int, n_robots: int, stream=None, live: bool | None = None):
        self.epochs = epochs
        self.n = n_robots
        self.stream = stream or sys.stderr
        self.live = self.stream.isatty() if live is None else live
        self.started = time.perf_counter()

    def line(self, record: EpochRecord) -> str:
        free = sum(v == 0.0 for v in record.robot_violations)
        return (f"epoch {record.epoch:>3}/{self.epochs}  cost {record.cost:10.3f}  "
                f"violation {record.violation:10.4g}  conflict-free {free}/{self.n}  "
                f"accepted {len(record.accepted)}  {time.perf_counter() - self.started:6.1f} s")

    def epoch(self, record: EpochRecord) -> None:
        text = self.line(record)
        if self.live:
            width = 24
            done = min(width, int(width * record.epoch / max(self.epochs, 1)))
            bar = "#" * done + "-" * (width - done)
            end = "\n" if record.epoch >= self.epochs else ""
            self.stream.write(f"\r[{bar}] {text}{end}")
        else:
            self.stream.write(text + "\n")
        self.stream.flush()

    def note(self, text: str) -> None:
        prefix = "\n" if self.live else ""
        self.stream.write(f"{prefix}{text}\n")
        self.stream.flush()


def budget(cfg) -> str:
    """A run's budget as `mapp run` and `mapp-coordinator` announce it: its epochs, and how
    it grows while the plan fails the dense check."""
    text = f"{cfg.epochs} epochs x {cfg.evaluations} evaluations"
    if cfg.extra_epochs:
        extra = int(round(cfg.evaluations * cfg.extra_budget))
        text += (f", then up to {cfg.extra_epochs} more x {extra} while the plan fails the "
                 "dense check")
    return text
