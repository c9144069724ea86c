"""What every suite is given (BenchConfig) and how it summarises repeated measurements (stats)."""
from __future__ import annotations

import math
import statistics
from dataclasses import dataclass, field
from pathlib import Path

from ..runner import REPO


@dataclass
class BenchConfig:
    quick: bool = False
    repeats: int = 3
    scaling_repeats: int | None = None      # default: repeats
    workdir: Path = field(default_factory=lambda: REPO / "out" / "bench")
    log: object = None                      # callable(str) or None

    def note(self, text: str) -> None:
        if self.log:
            self.log(text)


def stats(values) -> dict:
    """Median, min and max of the finite values (None when there are none)."""
    vals = [float(v) for v in values if v is not None and math.isfinite(float(v))]
    if not vals:
        return {"median": None, "min": None, "max": None, "n": 0, "values": []}
    return {"median": statistics.median(vals), "min": min(vals), "max": max(vals),
            "n": len(vals), "values": vals}
