"""The service's store: jobs, their scenarios and options, states, progress lines, the last
epoch's checkpoint, and the finished files, in one SQLite database (`STATE/jobs.sqlite`).

Every write is one transaction (WAL journal: a killed process loses no committed write, and a
reader never sees half of one). A service that restarts calls `recover()`: the jobs that were
running are queued again, first, and resume from their checkpoints.
"""
from __future__ import annotations

import json
import sqlite3
import threading
import time
from dataclasses import dataclass
from pathlib import Path

SCHEMA = """
CREATE TABLE IF NOT EXISTS jobs (
    seq INTEGER PRIMARY KEY AUTOINCREMENT,
    id TEXT UNIQUE NOT NULL,
    request TEXT UNIQUE NOT NULL,  -- the client's submission id: a resent submit is one job
    state TEXT NOT NULL,           -- queued, running, done, failed, cancelled
    scenario TEXT NOT NULL,        -- the scenario as planned (JSON), flags applied
    options TEXT NOT NULL,         -- tracking and figures (JSON)
    name TEXT NOT NULL, robots INTEGER NOT NULL, tracked INTEGER NOT NULL,
    epochs INTEGER NOT NULL, attempt INTEGER NOT NULL DEFAULT 0,
    epoch INTEGER NOT NULL DEFAULT -1, cost REAL, violation REAL,
    exit_code INTEGER, error TEXT, cancel INTEGER NOT NULL DEFAULT 0,
    submitted REAL NOT NULL, started REAL, finished REAL
);
CREATE TABLE IF NOT EXISTS lines (
    job TEXT NOT NULL, n INTEGER NOT NULL, text TEXT NOT NULL, epoch INTEGER,
    PRIMARY KEY (job, n)
);
CREATE TABLE IF NOT EXISTS checkpoints (job TEXT PRIMARY KEY, epoch INTEGER, data TEXT);
CREATE TABLE IF NOT EXISTS files (
    job TEXT NOT NULL, name TEXT NOT NULL, data BLOB NOT NULL, PRIMARY KEY (job, name)
);
"""
FINISHED = ("done", "failed", "cancelled")


@dataclass(frozen=True)
class Job:
    id: str
    state: str
    scenario: dict
    options: dict
    name: str
    robots: int
    tracked: bool
    epochs: int
    attempt: int
    epoch: int
    cost: float | None
    violation: float | None
    exit_code: int | None
    error: str | None
    cancel: bool
    submitted: float
    started: float | None
    finished: float | None

    def summary(self) -> dict:
        """What `mapp jobs` shows of it (the message `jobs` carries)."""
        return {"id": self.id, "state": self.state, "name": self.name, "robots": self.robots,
                "tracked": self.tracked, "epoch": self.epoch, "epochs": self.epochs,
                "cost": self.cost, "violation": self.violation, "exit_code": self.exit_code,
                "error": self.error, "submitted": self.submitted, "started": self.started,
                "finished": self.finished, "attempt": self.attempt}


_COLUMNS = ("id, state, scenario, options, name, robots, tracked, epochs, attempt, epoch, cost, "
            "violation, exit_code, error, cancel, submitted, started, finished")


def _job(row) -> Job:
    values = list(row)
    values[2], values[3] = json.loads(values[2]), json.loads(values[3])
    values[6], values[14] = bool(values[6]), bool(values[14])
    return Job(*values)


class Store:
    def __init__(self, folder: Path):
        folder.mkdir(parents=True, exist_ok=True)
        self.path = folder / "jobs.sqlite"
        self.lock = threading.Lock()
        self.db = sqlite3.connect(self.path, check_same_thread=False, isolation_level=None,
                                  timeout=30.0)
        self.db.execute("PRAGMA journal_mode=WAL")
        self.db.execute("PRAGMA synchronous=NORMAL")   # WAL: durable across a killed process
        with self.lock:
            self.db.executescript(SCHEMA)   # (idempotent; executescript commits by itself)

    def close(self) -> None:
        with self.lock:
            self.db.close()

    def _transaction(self):
        return _Transaction(self.db)

    # --- jobs -----------------------------------------------------------------------------
    def submit(self, request: str, scenario: dict, options: dict, *, name: str, robots: int,
               tracked: bool, epochs: int) -> tuple[str, bool]:
        """(the job's id, whether it is new): a request id already submitted gives its job."""
        with self.lock, self._transaction():
            row = self.db.execute("SELECT id FROM jobs WHERE request = ?", (request,)).fetchone()
            if row:
                return row[0], False
            seq = self.db.execute("SELECT COALESCE(MAX(seq), 0) + 1 FROM jobs").fetchone()[0]
            job = str(seq)
            self.db.execute(
                "INSERT INTO jobs (seq, id, request, state, scenario, options, name, robots, "
                "tracked, epochs, submitted) VALUES (?, ?, ?, 'queued', ?, ?, ?, ?, ?, ?, ?)",
                (seq, job, request, json.dumps(scenario), json.dumps(options), name, robots,
                 int(tracked), epochs, time.time()))
            return job, True

    def recover(self) -> list[str]:
        """After a restart: the jobs that were running are queued again (they keep their
        checkpoints and resume from them); their ids."""
        with self.lock, self._transaction():
            ids = [r[0] for r in self.db.execute("SELECT id FROM jobs WHERE state = 'running'")]
            self.db.execute("UPDATE jobs SET state = 'queued' WHERE state = 'running'")
            return ids

    def get(self, job: str) -> Job | None:
        with self.lock:
            row = self.db.execute(f"SELECT {_COLUMNS} FROM jobs WHERE id = ?", (job,)).fetchone()
        return _job(row) if row else None

    def jobs(self, states: tuple[str, ...] | None = None) -> list[Job]:
        """Jobs in submission order; interrupted ones (attempt > 0) first among the queued."""
        query = f"SELECT {_COLUMNS} FROM jobs"
        if states:
            query += f" WHERE state IN ({','.join('?' * len(states))})"
        with self.lock:
            rows = self.db.execute(query + " ORDER BY attempt = 0, seq", states or ()).fetchall()
        return [_job(r) for r in rows]

    def start(self, job: str) -> int:
        """The job runs (its next attempt, returned)."""
        with self.lock, self._transaction():
            self.db.execute("UPDATE jobs SET state = 'running', attempt = attempt + 1, "
                            "started = COALESCE(started, ?) WHERE id = ?", (time.time(), job))
            return self.db.execute("SELECT attempt FROM jobs WHERE id = ?", (job,)).fetchone()[0]

    def epoch_done(self, job: str, epoch: int, cost: float, violation: float,
                   checkpoint: str) -> None:
        """An epoch closed: its progress and its checkpoint, together."""
        with self.lock, self._transaction():
            self.db.execute("UPDATE jobs SET epoch = ?, cost = ?, violation = ? WHERE id = ?",
                            (epoch, _finite(cost), _finite(violation), job))
            self.db.execute("INSERT OR REPLACE INTO checkpoints (job, epoch, data) "
                            "VALUES (?, ?, ?)", (job, epoch, checkpoint))

    def checkpoint(self, job: str) -> str | None:
        with self.lock:
            row = self.db.execute("SELECT data FROM checkpoints WHERE job = ?", (job,)).fetchone()
        return row[0] if row else None

    def finish(self, job: str, state: str, *, exit_code: int, error: str | None = None,
               files: dict[str, bytes] | None = None) -> None:
        """The job's end, its files and its state in one transaction; its checkpoint goes."""
        assert state in FINISHED
        with self.lock, self._transaction():
            for name, data in (files or {}).items():
                self.db.execute("INSERT OR REPLACE INTO files (job, name, data) VALUES (?, ?, ?)",
                                (job, name, sqlite3.Binary(data)))
            self.db.execute("UPDATE jobs SET state = ?, exit_code = ?, error = ?, finished = ? "
                            "WHERE id = ?", (state, exit_code, error, time.time(), job))
            self.db.execute("DELETE FROM checkpoints WHERE job = ?", (job,))

    def cancel(self, job: str) -> str | None:
        """Ask a job to stop: a queued one is cancelled at once, a running one is marked (its
        runner stops it). Its state before, None for an unknown job."""
        with self.lock, self._transaction():
            row = self.db.execute("SELECT state FROM jobs WHERE id = ?", (job,)).fetchone()
            if row is None:
                return None
            if row[0] == "queued":
                self.db.execute("UPDATE jobs SET state = 'cancelled', cancel = 1, exit_code = 1,"
                                " error = 'cancelled', finished = ? WHERE id = ?",
                                (time.time(), job))
            elif row[0] == "running":
                self.db.execute("UPDATE jobs SET cancel = 1 WHERE id = ?", (job,))
            return row[0]

    # --- progress lines and files ---------------------------------------------------------
    def add_line(self, job: str, text: str, epoch: int | None = None) -> int:
        """Append one progress line of the job; its number (0, 1, ...)."""
        with self.lock, self._transaction():
            n = self.db.execute("SELECT COALESCE(MAX(n) + 1, 0) FROM lines WHERE job = ?",
                                (job,)).fetchone()[0]
            self.db.execute("INSERT INTO lines (job, n, text, epoch) VALUES (?, ?, ?, ?)",
                            (job, n, text, epoch))
            return n

    def lines(self, job: str, after: int = -1) -> list[tuple[int, str, int | None]]:
        with self.lock:
            return self.db.execute("SELECT n, text, epoch FROM lines WHERE job = ? AND n > ? "
                                   "ORDER BY n", (job, after)).fetchall()

    def line_count(self, job: str) -> int:
        with self.lock:
            return self.db.execute("SELECT COUNT(*) FROM lines WHERE job = ?",
                                   (job,)).fetchone()[0]

    def files(self, job: str) -> dict[str, bytes]:
        with self.lock:
            rows = self.db.execute("SELECT name, data FROM files WHERE job = ? ORDER BY name",
                                   (job,)).fetchall()
        return {name: bytes(data) for name, data in rows}


def _finite(value: float | None) -> float | None:
    return value if value is not None and abs(value) != float("inf") and value == value else None


class _Transaction:
    """BEGIN IMMEDIATE ... COMMIT (ROLLBACK on an exception) on an autocommit connection."""

    def __init__(self, db: sqlite3.Connection):
        self.db = db

    def __enter__(self):
        self.db.execute("BEGIN IMMEDIATE")
        return self.db

    def __exit__(self, kind, _value, _tb):
        self.db.execute("ROLLBACK" if kind else "COMMIT")
        return False
