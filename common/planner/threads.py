"""How many threads evaluate one robot's population: `use(n)` for a process, `threaded(rows)`
for a batch.

Under the ring schedule one agent runs while every other waits, so on a machine with more than
one core its population can be shared among threads: the compiled kernels' threaded variants
(`kernels.own_terms_threaded`, `temporal_kernels.temporal_pairs_threaded`) hand whole candidates
to threads, each computed by one thread with the same arithmetic in the same order, so a plan is
bit for bit the same at any thread count. Under the parallel schedule every agent computes at
once and the agents already fill the cores: there, and in every process that does not ask for
threads, a population is evaluated by one thread.

Threads need a thread-safe numba threading layer: TBB, or OpenMP (libgomp, which Debian's
compilers bring). numba's own fallback, workqueue, starts its threads too slowly to gain
anything (measured 2026-12-22: slower than one thread at every population size of
scenario1-8), so without the other two everything stays on one thread.

`MAPP_THREADS` caps the count for every process started with it (1: no threads), e.g. for
benchmarks that run several plans side by side.
"""
from __future__ import annotations

import importlib
import math
import os

# A threaded batch is cut into shares of at least this many candidates, and one too small for
# two shares is evaluated on one thread: the start of a parallel section costs about what a
# few candidates' evaluation does (measured on two cores: even at 10 candidates, a gain at 20).
_MIN_ROWS = 8
SMALLEST_BATCH = 2 * _MIN_ROWS   # the fewest candidates the threaded kernels take

_LAYERS = (("tbb", "numba.np.ufunc.tbbpool"), ("omp", "numba.np.ufunc.omppool"))

_threads = 1
_layer: str | None | bool = False   # False: not looked for yet


def layer() -> str | None:
    """The thread-safe numba threading layer this process can load ("tbb", "omp"), or None."""
    global _layer
    if _layer is False:
        _layer = None
        # libgomp reads its wait policy when it loads. An idle thread spins a while before
        # it sleeps: long enough to bridge the gap between two kernels of a generation, short
        # enough to give the cores back to the coordinator, the router and the other agents
        # once the run is over. Measured on two cores (scenario1-8 through a warm service,
        # 2026-12-22): libgomp's default spin 4.44 s, sleeping at once (PASSIVE) 3.53 s, one
        # thread 3.31 s, a spin count of 10k 3.08 s, 30k 2.98 s, 100k 3.24 s.
        if "OMP_WAIT_POLICY" not in os.environ:
            os.environ.setdefault("GOMP_SPINCOUNT", "30000")
        for name, module in _LAYERS:
            try:
                importlib.import_module(module)
            except Exception:   # not installed, or its shared library missing (ImportError)
                continue
            import numba
            numba.config.THREADING_LAYER = name
            _layer = name
            break
    return _layer


def _cpu_quota() -> int | None:
    """The CPUs a cgroup v2 quota allows this process (a container's `--cpus`), rounded up;
    None without a quota. The affinity mask does not show it: a container limited to 2 CPUs
    on a 64-core host sees 64."""
    try:
        quota, period = open("/sys/fs/cgroup/cpu.max").read().split()[:2]
        if quota != "max":
            return max(1, math.ceil(int(quota) / int(period)))
    except (OSError, ValueError, ZeroDivisionError):
        pass
    return None


def available() -> int:
    """The threads this process could use: the cores it may run on (its affinity, and its
    container's CPU quota), at most MAPP_THREADS and numba's NUMBA_NUM_THREADS; 1 without a
    thread-safe layer."""
    try:
        cores = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        cores = os.cpu_count() or 1
    quota = _cpu_quota()
    if quota is not None:
        cores = min(cores, quota)
    cap = os.environ.get("MAPP_THREADS", "").strip()
    if cap:
        try:
            cores = min(cores, max(1, int(cap)))
        except ValueError:
            pass   # a malformed cap is ignored, as numba ignores a malformed NUMBA_NUM_THREADS
    if cores <= 1:
        return 1
    import numba
    cores = min(cores, numba.config.NUMBA_NUM_THREADS)
    return cores if cores > 1 and layer() is not None else 1


def use(n: int | None = None, *, share: int = 1) -> int:
    """Evaluate populations with up to `n` threads from now on (None: `available()`, or its
    `share`-th part, at least 1, while as many processes compute side by side; 1: one
    thread); the count in effect, which is at most `available()`."""
    global _threads
    most = available()
    count = max(1, most // share) if n is None else max(1, min(int(n), most))
    if count > 1:
        import numba
        numba.set_num_threads(count)
    _threads = count
    return count


def count() -> int:
    """The threads populations are evaluated with in this process (1 unless `use` said more)."""
    return _threads


def threaded(rows: int) -> bool:
    """Whether a batch of `rows` candidates goes to the threaded kernels: where it makes two
    shares or more."""
    return shares(rows) >= 2


def shares(rows: int) -> int:
    """How many shares a threaded batch of `rows` candidates is cut into: one per thread, but
    none of fewer than _MIN_ROWS candidates (on a many-core machine the last generations'
    few candidates would otherwise be spread one or two per thread)."""
    return max(1, min(_threads, rows // _MIN_ROWS))
