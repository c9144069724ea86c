"""Checkpoints written off the coordinator's critical path.

After every epoch the coordinator captures its state (`checkpoint.capture`: references to
immutable pieces, a few microseconds); a writer thread turns it into JSON and writes it: a
file's atomic write and fsync (about 13 ms each on this project's CI machines, 21 times a run:
0.3 s of a ring run's wall time), or the service store's transaction (about 4 ms with its
JSON), so the next epoch waits for neither. Only the newest pending checkpoint is written: an
older one is never needed once a newer exists, and a run resumed from either gives the same
plan.
"""
from __future__ import annotations

import threading
from pathlib import Path
from typing import Callable

from common.planner import checkpoint
from common.planner.coevolution import Coevolution
from common.plans.plan import atomic_write_text, json_text


class CheckpointWriter:
    """`target`: a file (written atomically), or a function that stores a checkpoint document
    (`checkpoint.to_dict`'s)."""

    def __init__(self, target: Path | Callable[[dict], None]):
        if callable(target):
            self.path, self._store = None, target
        else:
            self.path = Path(target)
            self._store = lambda doc: atomic_write_text(self.path, json_text(doc))
        self._pending: checkpoint.State | None = None
        self._closed = False
        self._error: Exception | None = None
        self._cond = threading.Condition()
        self._thread = threading.Thread(target=self._run, name="checkpoint-writer", daemon=True)
        self._thread.start()

    def save(self, coevo: Coevolution) -> None:
        """Queue the state as it is now (captured here, so later changes do not leak in)."""
        state = checkpoint.capture(coevo)
        with self._cond:
            self._pending = state
            self._cond.notify()

    def close(self, timeout: float = 60.0) -> None:
        """Write what is pending, stop the thread; raise the first write error, if any."""
        with self._cond:
            self._closed = True
            self._cond.notify()
        self._thread.join(timeout)
        if self._thread.is_alive():
            raise OSError(f"{self.path or 'store'}: checkpoint still not written after "
                          f"{timeout:.0f} s")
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
                state, self._pending = self._pending, None
            try:
                self._store(checkpoint.to_dict(state))
            except Exception as exc:   # OSError from a file, sqlite3.Error from the store
                if self._error is None:
                    self._error = exc
