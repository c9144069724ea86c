"""`mapp run` whose coordinator is busy for SLOW_SETUP_S seconds before it assigns its agents
(tests/test_slow_setup.py): a set-up slower than the zenoh lease, in compiled code that holds
the GIL throughout (numba without nogil), the hardest case for the process's other threads."""
import os
import sys
import time

from numba import njit

import common.planner.coevolution as coevolution
from coordinator.cli import main

_prepare = coevolution.Coevolution.prepare


@njit(cache=False, nogil=False)
def _busy(n: int) -> float:
    s = 0.0
    for i in range(n):
        s += (i % 7) * 1e-9
    return s


def slow_prepare(self) -> None:
    end = time.perf_counter() + float(os.environ["SLOW_SETUP_S"])
    while time.perf_counter() < end:
        _busy(200_000_000)      # about 0.2-0.5 s a call, the GIL held
    _prepare(self)


coevolution.Coevolution.prepare = slow_prepare
if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
