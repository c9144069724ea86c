"""Checkpoints written off the coordinator's critical path.

The coordinator serialises its state after every epoch; a writer thread does the atomic write
and its fsync (about 13 ms each on this project's CI machines, 21 times a run: 0.3 s of a ring
run's wall time), so the next epoch does not wait for the disk. Only the newest pending
checkpoint is written: an older one is never needed once a newer exists.
"""
from __future__ import annotations

import threading
from pathlib import Path

from common.planner import checkpoint
from common.planner.coevolution import Coevolution
from common.plans.plan import atomic_write_text, json_text


class CheckpointWriter:
    def __init__(self, path: Path):
        self.path = Path(path)
        self._pending: str | None = None
        self._closed = False
        self._error: OSError | None = None
        self._cond = threading.Condition()
        self._thread = threading.Thread(target=self._run, name="checkpoint-writer", daemon=True)
        self._thread.start()

    def save(self, coevo: Coevolution) -> None:
        """Queue the state as it is now (serialised here, so later changes do not leak in)."""
        text = json_text(checkpoint.to_dict(coevo))
        with self._cond:
            self._pending = text
            self._cond.notify()

    def close(self, timeout: float = 60.0) -> None:
        """Write what is pending, stop the thread; raise the first write error, if any."""
        with self._cond:
            self._closed = True
            self._cond.notify()
        self._thread.join(timeout)
        if self._thread.is_alive():
            raise OSError(f"{self.path}: checkpoint still not written after {timeout:.0f} s")
        if self._error is not None:
            raise self._error

    def abandon(self, timeout: float = 5.0) -> None:
        """close() for a run that is being interrupted or has failed: the last write gets a few
        seconds, and nothing raised here replaces the exception under way. (A Ctrl-C between
        the main thread's taking the lock in save() and its `with` block can leave the lock
        held, so the writer thread may never get it back; close() would wait its full
        timeout for that.)"""
        try:
            self.close(timeout)
        except OSError:
            pass

    def _run(self) -> None:
        while True:
            with self._cond:
                while self._pending is None and not self._closed:
                    self._cond.wait(timeout=1.0)
                if self._pending is None:
                    return                      # closed, nothing left to write
                text, self._pending = self._pending, None
            try:
                atomic_write_text(self.path, text)
            except OSError as exc:
                if self._error is None:
                    self._error = exc
