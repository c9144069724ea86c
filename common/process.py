"""The running process: facts every role reports, and how a command ends."""
from __future__ import annotations

import os
import resource
import sys
from typing import NoReturn


def log(text: str) -> None:
    """One line to stderr, at once (a worker's log is its stderr)."""
    print(text, file=sys.stderr, flush=True)


def peak_rss_mb() -> float:
    """Peak resident memory of this process, in MiB.

    VmHWM (Linux) belongs to the process's own address space. ru_maxrss is only the fallback:
    Linux keeps it across fork and exec, so a process started by a big parent (a benchmark
    driver of 230 MB) would report the parent's peak instead of its own.
    """
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024.0     # kB
    except (OSError, ValueError, IndexError):
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # KiB on Linux


def exit_now(code: int) -> NoReturn:
    """End a command's process once its work is done: flush the output, then skip the
    interpreter's teardown of numba's compiled functions, matplotlib and the other imported
    modules (about 0.45 s for `mapp run`, 0.2 s CPU for each worker, spent while the others
    finish). Only for a process whose files are written and closed and whose zenoh sessions
    are closed: atexit handlers and unjoined threads do not run."""
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):   # a closed or broken pipe: nothing more to say
            pass
    os._exit(code)
