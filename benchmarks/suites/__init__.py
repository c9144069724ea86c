"""The benchmark suites by name: throughput, e2e, quality, scaling, profile, paper, spread,
generality, maps, diff_drive, service; each takes a BenchConfig and returns a JSON dict (`python -m benchmarks` runs them)."""
from __future__ import annotations

from .config import BenchConfig, stats
from .diff_drive_runs import diff_drive
from .distributed import SCALING_N, e2e, quality, scaling
from .evaluator_speed import evaluator_setup, throughput
from .generality_runs import generality, generality_rows, generality_summary
from .map_runs import maps
from .paper_budget import PAPER_LENGTHS_CM, PAPER_SCENARIOS, paper, spread
from .profiling import profile, profile_evaluator, profile_mapp
from .service import service

SUITES = ("throughput", "e2e", "quality", "scaling", "profile", "paper", "spread", "generality",
          "maps", "diff_drive", "service")

__all__ = ["SUITES", "BenchConfig", "stats", "SCALING_N", "PAPER_SCENARIOS", "PAPER_LENGTHS_CM",
           "evaluator_setup", "profile_mapp", "profile_evaluator", "generality_rows",
           "generality_summary", "throughput", "e2e", "quality", "scaling", "profile", "paper",
           "spread", "generality", "maps", "diff_drive", "service"]
