"""The service's store (coordinator/service/store.py): a resent submission is one job, a
restart queues the running jobs again (first) with their checkpoints, and a write that fails
half-way leaves nothing of itself."""
from __future__ import annotations

import multiprocessing
import os
import signal

import pytest
from hypothesis import given, settings, strategies as st

from coordinator.service.store import Store


def submit(store: Store, request: str, robots: int = 2) -> str:
    job, _new = store.submit(request, {"robots": robots}, {"figures": False, "track": None},
                             name="s", robots=robots, tracked=False, epochs=3)
    return job


@settings(max_examples=40, deadline=None, derandomize=True)
@given(st.lists(st.integers(0, 6), min_size=1, max_size=30))
def test_a_resent_submission_is_one_job(tmp_path_factory, requests):
    store = Store(tmp_path_factory.mktemp("state"))
    jobs = {r: submit(store, f"req-{r}") for r in requests}
    again = {r: submit(store, f"req-{r}") for r in requests}
    assert jobs == again
    listed = [j.id for j in store.jobs()]
    assert len(listed) == len(set(listed)) == len(set(requests))
    first_seen = list(dict.fromkeys(requests))
    assert listed == [jobs[r] for r in first_seen]        # submission order
    store.close()


def test_a_restart_queues_the_running_jobs_first_with_their_checkpoints(tmp_path):
    store = Store(tmp_path)
    a, b, c = (submit(store, r) for r in ("a", "b", "c"))
    store.start(b)
    store.epoch_done(b, 4, 10.0, 0.0, '{"epoch": 4}')
    store.add_line(b, "epoch 4")
    store.close()
    store = Store(tmp_path)                               # the service starts again
    assert store.recover() == [b]
    queued = store.jobs(("queued",))
    assert [j.id for j in queued] == [b, a, c]
    assert queued[0].attempt == 1 and queued[0].epoch == 4
    assert store.checkpoint(b) == '{"epoch": 4}'
    assert store.start(b) == 2                            # a fresh run namespace
    store.finish(b, "done", exit_code=0, files={"plan.json": b"{}"})
    assert store.checkpoint(b) is None and store.files(b) == {"plan.json": b"{}"}
    assert store.lines(b) == [(0, "epoch 4", None)]
    store.close()


def test_a_failed_write_leaves_nothing_of_itself(tmp_path):
    store = Store(tmp_path)
    job = submit(store, "x")
    store.start(job)
    with pytest.raises(Exception):
        # the first file goes in, the second cannot: the whole finish is rolled back
        store.finish(job, "done", exit_code=0, files={"a.json": b"{}", "b.json": object()})
    assert store.get(job).state == "running" and store.files(job) == {}
    assert store.cancel(job) == "running" and store.get(job).cancel
    assert store.cancel("nope") is None
    store.close()


def _hold_a_write(path: str, started) -> None:
    store = Store(__import__("pathlib").Path(path))
    store.db.execute("BEGIN IMMEDIATE")
    store.db.execute("UPDATE jobs SET state = 'done'")
    started.set()
    signal.pause()                                        # killed before it commits


def test_a_writer_killed_mid_transaction_commits_nothing(tmp_path):
    store = Store(tmp_path)
    job = submit(store, "y")
    store.close()
    ctx = multiprocessing.get_context("spawn")
    started = ctx.Event()
    writer = ctx.Process(target=_hold_a_write, args=(str(tmp_path), started))
    writer.start()
    try:
        assert started.wait(60)
        os.kill(writer.pid, signal.SIGKILL)
    finally:
        writer.join(timeout=10)
    store = Store(tmp_path)
    assert store.get(job).state == "queued"
    store.close()
