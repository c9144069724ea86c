"""Markdown cells and tables: numbers to a few significant digits, median (min–max), a gap's
median / p90 / worst, yes/no."""
from __future__ import annotations

import math


def num(v, digits: int = 3) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "n/a"
    v = float(v)
    if v == 0:
        return "0"
    mag = abs(v)
    if mag >= 10 ** digits:
        return f"{v:,.0f}"
    decimals = max(0, digits - 1 - int(math.floor(math.log10(mag))))
    return f"{v:.{decimals}f}"


def med(s: dict | None, digits: int = 3, scale: float = 1.0) -> str:
    """'median (min-max)' of a stats dict; just the value when there was one run."""
    if not s or s.get("median") is None:
        return "n/a"
    m, lo, hi = (s[k] * scale for k in ("median", "min", "max"))
    if s.get("n", 1) <= 1 or lo == hi:
        return num(m, digits)
    return f"{num(m, digits)} ({num(lo, digits)}–{num(hi, digits)})"


def gap(s: dict | None) -> str:
    """'median / p90 / worst' of a gap_stats dict (benchmarks/suites/config.py): summed arrival
    over summed lower bound; n/a where no solved run reported one."""
    if not s or s.get("median") is None:
        return "n/a"
    return " / ".join(num(s[k], 3) for k in ("median", "p90", "worst"))


def yes(ok) -> str:
    return "n/a" if ok is None else ("**yes**" if ok else "**no**")


def table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join(" --- " for _ in header) + "|"]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)
