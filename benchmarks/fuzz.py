"""Every outward face of `mapp` under a memory cap and a time limit, one case after another.

    python -m benchmarks.fuzz [--examples N]   # the long setting of tests/test_fuzz_faces.py

A case is a `mapp` command line (`run`, `validate`, `import`, `scenarios`). `Faces` runs the
cases in a worker interpreter (`python -m benchmarks.fuzz --worker`) that caps its own address
space (RLIMIT_AS: its size once started plus `MEMORY_BYTES`) and then runs each case in
process, `coordinator.cli.main(argv)` with stdout and stderr captured. What can come back:

- an exit code with the captured output (`Outcome.code`);
- `traceback`: the case raised (a MemoryError under the cap is one too);
- `hang`: no answer within `TIME_LIMIT_S` (the worker is killed and a fresh one started);
- `died`: the worker died (a crash in native code, the kernel's OOM killer).

The worker talks on two pipes of its own, so that whatever a case prints on file descriptors
1 and 2 cannot mix with the answers.
"""
from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import resource
import select
import signal
import subprocess
import sys
import time
import traceback
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
MEMORY_BYTES = 2 << 30   # what a case may add to the worker's address space
TIME_LIMIT_S = 60.0      # per case, generous for a loaded machine


@dataclass
class Outcome:
    argv: list[str]
    code: int | None = None        # the exit code, None unless the case ended normally
    stdout: str = ""
    stderr: str = ""
    traceback: str | None = None
    hang: bool = False
    died: bool = False
    seconds: float = 0.0
    rss_mb: float = 0.0            # the worker's peak resident memory so far

    def problem(self) -> str | None:
        """What went wrong in a way no input may cause, or None."""
        if self.hang:
            return f"no answer within {TIME_LIMIT_S:g} s"
        if self.died:
            return "the worker died (native crash or memory)"
        if self.traceback:
            return "traceback:\n" + self.traceback
        return None


# --------------------------------------------------------------------------- the worker


def _address_space() -> int:
    with open("/proc/self/status") as status:
        for line in status:
            if line.startswith("VmSize:"):
                return int(line.split()[1]) * 1024
    return 0


def worker(commands: int, answers: int) -> None:
    """Read one JSON argv per line from `commands`, answer each with a JSON line on `answers`."""
    sys.path.insert(0, str(ROOT))
    from coordinator import cli
    from common.planner.warmup import warm
    warm()
    cap = _address_space() + MEMORY_BYTES
    resource.setrlimit(resource.RLIMIT_AS, (cap, cap))
    inbox, outbox = os.fdopen(commands, "r"), os.fdopen(answers, "w")
    for line in inbox:
        argv = json.loads(line)
        out, err, tb, code = io.StringIO(), io.StringIO(), None, None
        started = time.perf_counter()
        try:
            with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
                code = cli.main(argv)
        except SystemExit as exc:   # argparse
            code = exc.code if isinstance(exc.code, int) else 2
        except BaseException:   # noqa: BLE001 - what the fuzzer looks for
            tb = traceback.format_exc()
        rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        outbox.write(json.dumps({"code": code, "stdout": out.getvalue()[-4000:],
                                 "stderr": err.getvalue()[-4000:], "traceback": tb,
                                 "seconds": time.perf_counter() - started, "rss_mb": rss})
                     + "\n")
        outbox.flush()


# --------------------------------------------------------------------------- the parent


class Faces:
    """A worker interpreter running cases (restarted after a hang or a death)."""

    def __init__(self, time_limit: float = TIME_LIMIT_S):
        self.time_limit = time_limit
        self.proc: subprocess.Popen | None = None

    def __enter__(self) -> "Faces":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _start(self) -> None:
        to_worker_r, self._to_worker = os.pipe()
        self._from_worker, from_worker_w = os.pipe()
        env = {**os.environ, "PYTHONPATH": str(ROOT)}
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "benchmarks.fuzz", "--worker", str(to_worker_r),
             str(from_worker_w)], pass_fds=(to_worker_r, from_worker_w), cwd=ROOT, env=env,
            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            start_new_session=True)
        os.close(to_worker_r)
        os.close(from_worker_w)
        self._buffer = b""

    def close(self) -> None:
        if self.proc is None:
            return
        for fd in (self._to_worker, self._from_worker):
            with contextlib.suppress(OSError):
                os.close(fd)
        if self.proc.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(self.proc.pid, signal.SIGKILL)   # the worker's own session only
        self.proc.wait(timeout=30)
        self.proc = None

    def run(self, argv: list[str], start_timeout: float = 300.0) -> Outcome:
        """Run one case; the first one also waits for the worker's start-up (numba's cache)."""
        limit = self.time_limit
        if self.proc is None:
            self._start()
            limit += start_timeout
        os.write(self._to_worker, (json.dumps(argv) + "\n").encode())
        started = time.monotonic()
        while b"\n" not in self._buffer:
            left = limit - (time.monotonic() - started)
            ready, _, _ = select.select([self._from_worker], [], [], max(0.0, left))
            if not ready:
                self.close()
                return Outcome(argv, hang=True, seconds=time.monotonic() - started)
            chunk = os.read(self._from_worker, 1 << 16)
            if not chunk:
                self.close()
                return Outcome(argv, died=True, seconds=time.monotonic() - started)
            self._buffer += chunk
        line, self._buffer = self._buffer.split(b"\n", 1)
        return Outcome(argv, **json.loads(line))


def main() -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.fuzz", description=__doc__.split(
        "\n")[0])
    p.add_argument("--examples", type=int, default=300, help="hypothesis examples per face")
    p.add_argument("--worker", nargs=2, type=int, help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.worker:
        worker(*args.worker)
        return 0
    import pytest
    os.environ["MAPP_FUZZ_EXAMPLES"] = str(args.examples)
    return pytest.main(["-q", "-p", "no:cacheprovider", str(ROOT / "tests/test_fuzz_faces.py")])


if __name__ == "__main__":
    sys.exit(main())
