"""The shared clock's rule (common.tracking.clock): messages can only slow robots down; departures."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from common.tracking.clock import (LEAD_S, LockstepClock, ProgressFault, ProgressMonitor, SharedClock, lag_bound)
from common.tracking.tracker import PathTracker
from common.tracking.simulation import simulate

ROBOTS = ["a", "b", "c"]


def run_clock(deliveries, steps=60, dt=0.01):
    """s after each step, hearing `deliveries[k]` (robot, sample step, progress) at step k."""
    clock = SharedClock(ROBOTS, dt)
    out = []
    for k in range(steps):
        for robot, step, progress in deliveries.get(k, []):
            clock.hear(robot, step, progress)
        out.append(clock.advance())
    return np.array(out)


@settings(max_examples=60, deadline=None, derandomize=True)
@given(rates=st.lists(st.floats(0.2, 1.5), min_size=3, max_size=3),
       fate=st.lists(st.tuples(st.integers(0, 3), st.integers(0, 8)), min_size=90, max_size=90))
def test_late_lost_or_repeated_progress_only_holds_the_clock_back(rates, fate):
    dt = 0.01
    # progress samples every 2 steps, growing at each robot's own rate (running maxima)
    samples = [(r, k, rates[i] * k * dt) for k in range(0, 60, 2) for i, r in enumerate(ROBOTS)]
    exact = {}
    for robot, k, p in samples:
        exact.setdefault(k, []).append((robot, k, p))
    disturbed = {}
    for (robot, k, p), (what, delay) in zip(samples, fate):
        if what == 0:          # lost
            continue
        at = k + delay if what in (1, 3) else k      # late (or late and repeated)
        disturbed.setdefault(at, []).append((robot, k, p))
        if what >= 2:          # repeated, possibly long after
            disturbed.setdefault(at + delay + 1, []).append((robot, k, p))
    reference, seen = run_clock(exact), run_clock(disturbed)
    assert np.all(seen <= reference + 1e-12)
    assert np.all(np.diff(seen) >= 0) and np.all(np.diff(seen) <= dt + 1e-12)
    # and never more than LEAD_S past the least progress truly reached
    truth = np.array([min(r * k * dt for r in rates) for k in range(60)])
    assert np.all(seen <= truth + LEAD_S + 1e-12)


def test_an_older_sample_never_replaces_a_newer_one():
    clock = SharedClock(["a"], 0.01)
    clock.hear("a", 10, 0.1)
    clock.hear("a", 4, 0.04)       # late
    clock.hear("a", 10, 0.5)       # same step again, other value: ignored
    assert clock.known["a"] == (10, 0.1)


def test_progress_monitor_faults():
    m = ProgressMonitor(0.01)
    m.update(0.0, (0.0, 0.0, 0.0), max_speed=0.12)
    m.update(0.01, (0.001, 0.0, 0.0), max_speed=0.12)
    for bad in [(0.02, (math.nan, 0.0, 0.0)), (0.02, (0.3, 0.0, 0.0)), (0.2, (0.002, 0, 0)),
                (-0.5, (0.002, 0, 0))]:
        try:
            ProgressMonitor(**vars(m)).update(*bad, max_speed=0.12)
        except ProgressFault:
            continue
        raise AssertionError(f"{bad} is not a fault")


def test_a_late_odometry_sample_followed_at_once_by_the_next_is_no_fault():
    """Odometry every 5 steps at 0.1 m/s (dt 0.01): one sample 3 steps late, the next on time
    a step after it, each covering its own 5 steps of motion. A jump beyond what the waits
    explain is still a fault."""
    m = ProgressMonitor(0.01)
    steps = [0, 5, 10, 18, 19, 24]            # the sample due at step 15 came at 18
    x_at = {k: 0.001 * (5 * i) for i, k in enumerate(steps)}
    for k in range(25):
        known = max(j for j in steps if j <= k)
        m.update(x_at[known] / 0.1, (x_at[known], 0.0, 0.0), max_speed=0.12)
    with pytest.raises(ProgressFault):
        ProgressMonitor(**vars(m)).update(m.best + 0.2, (x_at[24] + 0.001, 0, 0), max_speed=0.12)


def straight(y, x0=-1.0, x1=1.0):
    return np.column_stack([np.linspace(x0, x1, 300), np.full(300, y)])


def test_a_departure_holds_the_robot_at_its_start():
    a = PathTracker(straight(0.0), 0.1, name="a")
    b = PathTracker(straight(0.5), 0.1, name="b", departure=3.0)
    ex = simulate([a, b], dt=0.01, t_max=30.0, clock=LockstepClock(["a", "b"], 0.01))
    before = ex.plan_time[1] < 3.0
    assert np.ptp(ex.poses[1, before, :2], axis=0).max() < 1e-12
    assert ex.poses[1, ~before, 0].max() > 0.5
    assert abs(ex.arrival_time[1] - (3.0 + 2.0 / 0.1)) < 0.5
    assert abs(ex.arrival_time[0] - 20.0) < 0.5        # a does not wait for b's departure
    assert ex.progress_spread() <= lag_bound(0.01)
