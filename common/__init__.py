"""What every mapp process shares: the world, curves, the planner, plans, tracking, the wire
(docs/architecture.md)."""
from common import blas  # noqa: F401  (before numpy: see common/blas.py)
from common import _numba_cache  # noqa: F401  (before numba: see _numba_cache)
