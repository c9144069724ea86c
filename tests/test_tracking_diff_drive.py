"""Diff-drive trackers (issue #30): turns on the spot at the start and the goal, reversed
drives, the margin that books a turn's drift, the clock's view of a turning robot, and the
commands a ROS 2 base gets. Plan entries are built here by hand per the plan format's
`model`/`motions` (docs/formats.md)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from common.tracking.clock import LockstepClock
from common.tracking.from_plan import (TrackOptions, make_tracker, margin_problems,
                                       safe_disturbance, turn_seconds)
from common.tracking.margins import turn_allowance
from common.tracking.records import merge_records, record_to_wire
from common.tracking.motions import TURN_TOL, DiffDriveTracker
from common.tracking.simulation import simulate
from common.tracking.tracker import PathTracker
from common.world.model import Robot
from common.world.motion import model_of, wrap
from test_acceleration_limits import Recording
from test_dense_check import line

DT = 0.01
OMEGA_MAX, ALPHA_MAX = 0.8, 2.0


def robot(rid, start, goal, reverse=False, alpha_max=ALPHA_MAX, a_max=None) -> Robot:
    return Robot(rid, tuple(start), tuple(goal), model="diff-drive", reverse=reverse,
                 alpha_max=alpha_max, a_max=a_max, omega_max=OMEGA_MAX)


def plan_entry(r: Robot, reverse: bool = False, departure: float | None = None) -> dict:
    """A straight drive from r's start to its goal, with the turns on the spot that its start
    and goal headings need, each planned for exactly the model's turn time."""
    p0, p1 = r.start[:2], r.goal[:2]
    e = line(r.id, p0, p1)
    e["length"] = float(np.hypot(*np.subtract(p1, p0)))
    model = model_of(r)
    tangent = math.atan2(p1[1] - p0[1], p1[0] - p0[0]) + (math.pi if reverse else 0.0)
    a_start, a_goal = wrap(tangent - r.start[2]), wrap(r.goal[2] - tangent)
    t_start, t_goal = model.turn_time(a_start), model.turn_time(a_goal)
    e["departure"] = t_start if departure is None else departure
    arrival = e["departure"] + e["travel_time"]
    e["model"] = "diff-drive"
    e["motions"] = [
        {"kind": "turn", "angle": a_start, "start": 0.0, "duration": t_start},
        {"kind": "drive", "direction": "reverse" if reverse else "forward",
         "start": e["departure"], "duration": e["travel_time"], "speed": e["speed"]},
        {"kind": "turn", "angle": a_goal, "start": arrival, "duration": t_goal}]
    return e


def run(robots, entries, du=0.0, mode="random", t_max=None, clock=True):
    trackers, models = [], []
    for i, (r, e) in enumerate(zip(robots, entries)):
        m = Recording(*r.start, omega_max=r.omega_max, a_max=r.a_max, alpha_max=r.alpha_max)
        models.append(m)
        trackers.append(make_tracker(r, i, e, TrackOptions(disturbance=du, mode=mode), model=m))
    ex = simulate(trackers, dt=DT, t_max=t_max,
                  clock=LockstepClock([r.id for r in robots], DT) if clock else None)
    return ex, trackers, models


def moving_span(model: Recording, which: slice) -> float:
    """Seconds from the first to the last step with a turn-rate command in `which` steps."""
    w = np.array(model.sent)[which, 1]
    k = np.flatnonzero(w != 0.0)
    return 0.0 if not len(k) else (k[-1] - k[0] + 1) * DT


def angle_error(a: float, b: float) -> float:
    return abs(wrap(a - b))


# --- a single robot -----------------------------------------------------------------------------
@pytest.mark.parametrize("alpha_max", [ALPHA_MAX, None])
def test_a_robot_turns_on_the_spot_then_drives_and_ends_on_its_goal_pose(alpha_max):
    r = robot("a", (0.0, 0.0, math.pi / 2), (1.0, 0.0, math.pi / 2), alpha_max=alpha_max)
    e = plan_entry(r)
    ex, (tr,), (m,) = run([r], [e])
    assert isinstance(tr, DiffDriveTracker) and ex.fault is None
    x, y, psi = ex.poses[0, -1]
    assert math.hypot(x - 1.0, y) <= 0.005 + 1e-6          # parked within the goal tolerance
    assert angle_error(psi, math.pi / 2) <= TURN_TOL        # and turned to the goal heading
    sent = np.array(m.sent)
    # the start turn is on the spot: no linear command, the body stays where it stood
    k_drive = int(np.flatnonzero(sent[:, 0] != 0.0)[0])
    assert np.all(sent[:k_drive, 0] == 0.0) and np.abs(sent[:k_drive, 1]).max() > 0.5
    assert np.abs(ex.poses[0, :k_drive, :2]).max() < 1e-12
    assert angle_error(ex.poses[0, k_drive, 2], 0.0) <= TURN_TOL   # turned onto the path first
    # arrival = first parked instant, before the goal turn; the goal turn ends later
    assert ex.arrival_time[0] == pytest.approx(e["departure"] + e["travel_time"], abs=0.1)
    assert ex.finish_time[0] >= ex.arrival_time[0] + model_of(r).turn_time(math.pi / 2) - DT
    assert ex.summary()["robots"][0]["finish_time_s"] == ex.finish_time[0]
    # and so does the record a tracker process sends
    assert merge_records([record_to_wire(ex)]).finish_time[0] == ex.finish_time[0]


@pytest.mark.parametrize("a_max", [None, 0.5])
def test_a_reversed_drive_goes_back_first_and_arrives_on_the_goal_heading(a_max):
    # the goal is behind the robot: it backs up along +x, heading pi (tangent + pi)
    r = robot("a", (0.0, 0.0, math.pi / 2), (1.0, 0.0, -math.pi / 2), reverse=True,
              a_max=a_max)
    e = plan_entry(r, reverse=True)
    if a_max is not None:   # the ramped timing the plan would carry
        from common.plans.ramp import SpeedProfile
        e["travel_time"] = SpeedProfile(e["length"], e["speed"], a_max).travel_time
        e["motions"][1]["duration"] = e["travel_time"]
        e["motions"][2]["start"] = e["departure"] + e["travel_time"]
        e["a_max"] = a_max
    ex, (tr,), (m,) = run([r], [e])
    assert ex.fault is None and tr.parked
    sent = np.array(m.sent)
    driving = sent[:, 0] != 0.0
    assert driving.any() and np.all(sent[driving, 0] < 0.0)   # backwards, all the way
    k = np.flatnonzero(driving)
    headings = ex.poses[0, k[0]:k[-1], 2]
    assert max(angle_error(h, math.pi) for h in headings) < 0.05   # back first along +x
    assert ex.poses[0, -1, 0] == pytest.approx(1.0, abs=0.006)
    assert angle_error(ex.poses[0, -1, 2], -math.pi / 2) <= TURN_TOL
    assert ex.max_deviation_body()[0] < 1e-3


@pytest.mark.parametrize("angle", [math.pi / 2, -2.5, 0.3])
def test_turns_take_their_model_s_time_and_keep_omega_max_and_alpha_max(angle):
    r = robot("a", (0.0, 0.0, wrap(angle * -1.0)), (1.0, 0.0, angle))
    e = plan_entry(r)
    ex, (tr,), (m,) = run([r], [e])
    assert ex.fault is None
    sent = np.array(m.sent)
    assert np.abs(sent[:, 1]).max() <= OMEGA_MAX + 1e-12
    change = np.abs(np.diff(np.vstack([[0.0, 0.0], sent]), axis=0)).max(axis=0) / DT
    assert change[1] <= ALPHA_MAX * (1 + 1e-9)
    need = model_of(r).turn_time(angle)
    k_drive = int(np.flatnonzero(sent[:, 0] != 0.0)[0])
    start_span = moving_span(m, slice(0, k_drive))
    goal_span = moving_span(m, slice(k_drive + int(e["travel_time"] / DT), None))
    # never faster than the model allows (the command grid may gain one step on the ramp),
    # and no slower than a few steps more
    for span in (start_span, goal_span):
        assert need - DT - 1e-9 <= span <= need + 0.1
    assert tr.turn_times["start turn"][0] == 0.0


def test_a_turn_stops_when_the_clock_stops():
    """A clock that stops advancing (a fault elsewhere) stops a turn as it stops a drive."""
    r = robot("a", (0.0, 0.0, math.pi / 2), (1.0, 0.0, math.pi / 2))
    tr = make_tracker(r, 0, plan_entry(r), TrackOptions())

    def frozen(k, t, trackers):
        s = min(t, 0.5)
        return s, [trackers[0].progress()]
    ex = simulate([tr], dt=DT, t_max=3.0, clock=frozen)
    headings = ex.poses[0, :, 2]
    # it turns until s stops at 0.5 s, brakes at alpha_max (at most omega / alpha more), stands
    still = int(round((0.5 + OMEGA_MAX / ALPHA_MAX) / DT)) + 2
    assert headings[still] != pytest.approx(math.pi / 2)
    assert np.all(headings[still:] == headings[still])
    assert ex.held[0, still:].all()


def test_progress_is_at_the_start_while_turning_and_parked_while_turning_at_the_goal():
    r = robot("a", (0.0, 0.0, math.pi / 2), (1.0, 0.0, math.pi / 2))
    e = plan_entry(r, departure=4.0)        # it stands between its turn and its departure
    ex, (tr,), _ = run([r], [e])
    assert ex.fault is None
    start_end = tr.turn_times["start turn"][1]
    turning = ex.times < start_end
    assert np.all(ex.progress[0, turning] == 4.0)          # the departure time: at the start
    goal_from = tr.turn_times["goal turn"][0]
    assert np.all(np.isinf(ex.progress[0, ex.times >= goal_from]))   # parked
    assert ex.parked[0, ex.times >= goal_from].all()


def test_an_entry_without_motions_gets_the_plain_tracker():
    r = Robot("a", (0.0, 0.0, 0.0), (1.0, 0.0, 0.0))
    e = line("a", (0.0, 0.0), (1.0, 0.0))
    tr = make_tracker(r, 0, e, TrackOptions())
    assert type(tr) is PathTracker and tr.sign == 1.0 and tr.drive_model is tr.model
    assert turn_seconds(e) == (0.0, 0.0)


# --- the margin ----------------------------------------------------------------------------
def test_the_margin_books_the_turns_drift_and_today_s_calls_are_unchanged():
    r = robot("a", (0.0, 0.0, math.pi / 2), (1.0, 0.0, math.pi / 2))
    e = plan_entry(r)
    t_start, t_goal = turn_seconds(e)
    assert t_start == t_goal == pytest.approx(model_of(r).turn_time(math.pi / 2))
    plain = safe_disturbance([r], [e["speed"]])
    assert safe_disturbance([r], [e["speed"]], entries=[line("a", (0, 0), (1, 0))]) == plain
    with_turns = safe_disturbance([r], [e["speed"]], entries=[e])
    assert 0.0 < with_turns < plain
    assert safe_disturbance([r], [e["speed"]], entries={"a": e}) == with_turns
    assert margin_problems([r], [e["speed"]], with_turns, entries=[e]) == []
    [msg] = margin_problems([r], [e["speed"]], with_turns * 1.01, entries=[e])
    assert "turns" in msg and f"{turn_allowance(with_turns * 1.01, t_start, t_goal):.4f}" in msg
    assert margin_problems([r], [e["speed"]], with_turns * 1.01) == []   # without the entries


# --- two robots ------------------------------------------------------------------------------
def passing_pair():
    """Two diff-drive robots on lanes 1 mm wider apart than their safety radii need, passing
    each other in opposite directions; each turns a quarter at its start and at its goal, the
    second drives in reverse."""
    lane = 2 * 0.1075 + 0.001
    a = robot("a", (-1.0, 0.0, math.pi / 2), (1.0, 0.0, -math.pi / 2))
    b = robot("b", (1.0, lane, -math.pi / 2), (-1.0, lane, math.pi / 2), reverse=True)
    return [a, b], [plan_entry(a), plan_entry(b, reverse=True)]


@pytest.mark.parametrize("mode", ["worst", "random"])
def test_two_turning_robots_at_the_worst_accepted_disturbance_never_touch(mode):
    robots, entries = passing_pair()
    du = safe_disturbance(robots, [e["speed"] for e in entries], entries=entries)
    assert du > 0
    ex, trackers, _ = run(robots, entries, du=du, mode=mode)
    assert ex.fault is None and all(tr.phase == "done" for tr in trackers)
    assert ex.collisions == [] and ex.min_separation >= 2 * 0.055
    # every robot in its (turn-widened) tube, its body within the bound the proof uses
    assert np.all(ex.max_deviation_ref() <= ex.tube_radius + 1e-3)
    assert np.all(ex.max_deviation_body() <= ex.tube_radius + 0.02 + 1e-3)
    assert ex.progress_spread() <= 0.09 + 1e-9
    for r, tr in zip(robots, trackers):
        assert angle_error(tr.model.pose[2], r.goal[2]) <= TURN_TOL


# --- ROS 2 ------------------------------------------------------------------------------------
def test_cmd_vel_carries_a_turn_s_zero_linear_and_a_reverse_s_negative_linear():
    """What the ROS 2 output publishes is the tracker's command as it is: nothing clamps v."""
    from agent_worker.ros2_output import Ros2Output
    from common.ros2 import messages

    class Topic:
        def __init__(self):
            self.payloads = []

        def put(self, payload):
            self.payloads.append(payload)

    class Topics:
        stamped, stride, plan_stride = False, 1, 10 ** 9
        cmd_vel, plan, plan_poses = Topic(), Topic(), []

    out = Ros2Output.__new__(Ros2Output)
    out.robots = {"b": Topics()}
    robots, entries = passing_pair()
    ex, trackers, models = run(robots[1:], entries[1:])
    sent = models[0].sent
    k_turn = next(k for k, (v, w) in enumerate(sent) if w != 0.0)
    k_back = next(k for k, (v, w) in enumerate(sent) if v < 0.0)
    for k in (k_turn, k_back):
        out.on_command("b", k + 1, *sent[k])
    turn, back = out.robots["b"].cmd_vel.payloads
    assert turn == messages.twist(0.0, sent[k_turn][1]) and sent[k_turn][1] != 0.0
    assert back == messages.twist(sent[k_back][0], sent[k_back][1]) and sent[k_back][0] < 0.0
