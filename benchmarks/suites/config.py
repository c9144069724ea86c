"""What every suite is given (BenchConfig), how it summarises repeated measurements (stats), and
how far plans are from their lower bounds (arrival_gap, gap_stats)."""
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


def arrival_gap(report: dict) -> dict:
    """A run's summed arrival over its summed lower bound (report.json `lower_bound`,
    common/bounds/arrival.py) and the two sums, for a suite's row (None where the report has
    no such block)."""
    block = (report or {}).get("lower_bound") or {}
    return {"arrival_over_bound": block.get("ratio"),
            "sum_arrival_s": block.get("sum_arrival_s"), "sum_bound_s": block.get("sum_bound_s")}


def gap_stats(values) -> dict:
    """Median, 90th percentile and worst of the finite ratios (None when there are none); the
    percentile interpolates linearly between the sorted values (numpy's default)."""
    vals = sorted(float(v) for v in values if v is not None and math.isfinite(float(v)))
    if not vals:
        return {"median": None, "p90": None, "worst": None, "n": 0}
    import numpy as np
    return {"median": statistics.median(vals), "p90": float(np.percentile(vals, 90)),
            "worst": vals[-1], "n": len(vals)}
