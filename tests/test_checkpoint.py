"""Checkpoints: the writer thread keeps the newest state and reports a failed write."""
from __future__ import annotations

import pytest

from common.planner import checkpoint
from common.planner.coevolution import Coevolution
from common.world.scenario import load_scenario
from coordinator.checkpoint_writer import CheckpointWriter


def test_the_writer_leaves_the_newest_state_on_disk(tmp_path):
    scenario = load_scenario("scenario1-2")
    coevo = Coevolution(scenario)
    path = tmp_path / "checkpoint.json"
    writer = CheckpointWriter(path)
    for epoch in range(30):
        coevo.epoch = epoch
        writer.save(coevo)
    coevo.epoch = 99            # changed after the last save: must not leak into the file
    writer.close()
    assert checkpoint.load(path, scenario).epoch == 29
    assert not list(tmp_path.glob(".checkpoint.json.*"))     # no temporary files left


def test_a_failed_write_is_raised_by_close(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    writer = CheckpointWriter(blocker / "checkpoint.json")   # its folder cannot exist
    writer.save(Coevolution(load_scenario("scenario1-2")))
    with pytest.raises(OSError):
        writer.close()


def test_an_interrupted_run_does_not_wait_out_a_stuck_writer(tmp_path):
    """A Ctrl-C right after save() took the writer's lock can leave the lock held: the writer
    thread then never writes again. close() waits its full timeout and raises; abandon(), what
    an interrupted run calls, gives up after its short one and raises nothing over the
    interrupt."""
    writer = CheckpointWriter(tmp_path / "checkpoint.json")
    # how long each close waits for the writer thread (judged so, not by a wall-time bound)
    waits, join = [], writer._thread.join
    writer._thread.join = lambda timeout=None: (waits.append(timeout), join(timeout))[1]
    writer._cond.acquire()                 # the lock a cut-short `with` block leaves behind
    try:
        writer.abandon(timeout=0.3)        # raises nothing
        assert waits == [0.3] and writer._thread.is_alive()
        with pytest.raises(OSError, match="still not written"):
            writer.close(timeout=0.1)
    finally:
        writer._cond.release()
