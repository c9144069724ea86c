"""The worker processes: `mapp-agent` (one robot's subpopulation) and `mapp-tracker` (one
robot's tracker)."""
import common  # noqa: F401  (before numpy: see common/blas.py)
