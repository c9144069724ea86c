"""One BLAS thread per process, set before numpy loads.

The planner's matrix products are small (a few hundred rows) and every robot already has a
process of its own, so BLAS worker threads only spin: with OpenBLAS's default of one thread
per core, a run used twice the CPU for the same wall time. A user's own setting wins.
"""
import os

for _name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_name, "1")
