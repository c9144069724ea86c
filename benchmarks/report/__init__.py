"""docs/benchmarks.md and docs/figures/*.png from the benchmark results (results.json)."""
from __future__ import annotations

from .acceptance import TARGETS, targets
from .charts import figures
from .markdown import med, num, table, yes
from .page import DEFAULT_PROFILE, PROFILE_BEGIN, PROFILE_END, preserved_profile, render

__all__ = ["render", "figures", "targets", "TARGETS", "PROFILE_BEGIN", "PROFILE_END",
           "DEFAULT_PROFILE", "preserved_profile", "num", "med", "yes", "table"]
