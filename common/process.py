"""Facts about the running process that every role reports."""
from __future__ import annotations

import resource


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
