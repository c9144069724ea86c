"""The distributed service through real processes and zenoh on loopback."""
from __future__ import annotations

import signal

import pytest

from helpers import (SMALL, mapp, pid_alive, processes_with, read_json, reference_plan,
                     start_mapp, wait_for)

pytestmark = pytest.mark.timeout(240)


@pytest.mark.parametrize("schedule, seed", [("ring", 1), ("ring", 2), ("parallel", 1),
                                            ("parallel", 3)])
def test_zenoh_run_equals_in_process_reference(tmp_path, schedule, seed):
    out = tmp_path / "out"
    proc = mapp("run", "scenario1-4", "--seed", str(seed), "--schedule", schedule, "--no-track",
                "--no-figures", "--out", str(out), *SMALL)
    assert proc.returncode in (0, 3), proc.stdout + proc.stderr
    plan = read_json(out / "plan.json")
    ref = reference_plan("scenario1-4", seed, schedule)
    assert plan["robots"] == ref["robots"]
    assert plan["cost"] == ref["cost"] and plan["violation"] == ref["violation"]
    report = read_json(out / "report.json")
    assert report["schedule"] == schedule and report["transport"] == "zenoh"
    pids = [a["pid"] for a in report["agents"]]
    assert len(report["agents"]) == 4 and len(set(pids)) == 4
    assert all(a["evaluations"] > 0 and a["cpu_s"] > 0 for a in report["agents"])
    assert sum(a["evaluations"] for a in report["agents"]) == report["evaluations"]
    assert [h["epoch"] for h in report["history"]] == [0, 1, 2, 3]
    assert all(sorted(h["order"]) == ["r1", "r2", "r3", "r4"] for h in report["history"][1:])
    # Nothing left behind.
    assert not [p for p in pids if pid_alive(p)]


def test_progress_lines_and_outputs(tmp_path):
    out = tmp_path / "o"
    proc = mapp("run", "scenario1-2", "--no-track", "--out", str(out), *SMALL)
    assert proc.returncode == 0, proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.startswith("epoch")]
    assert len(lines) == 4 and "conflict-free" in lines[-1] and "violation" in lines[-1]
    for name in ("plan.json", "report.json", "paths.png", "convergence.png"):
        assert (out / name).stat().st_size > 0
    check = mapp("validate", str(out / "plan.json"))
    assert check.returncode == 0 and "feasible" in check.stdout


def test_ctrl_c_stops_everything(tmp_path):
    out = tmp_path / "o"
    # Ctrl-C as a terminal sends it. A job started in the background by a non-interactive
    # shell inherits SIGINT ignored, and Python then installs no handler: run from such a job,
    # this test hung 60 s (the run rightly ignored the signal). The run gets the default.
    proc = start_mapp("run", "scenario1-4", "--no-track", "--no-figures", "--out", str(out),
                      "--epochs", "1000",
                      preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    run_tag = f"-{proc.pid}-"
    agents = wait_for(lambda: len(processes_with(run_tag)) >= 4 and processes_with(run_tag), 60)
    assert agents, "agents did not start"
    # interrupt a run that is planning (its first checkpoint written), however loaded the host
    assert wait_for(lambda: (out / "checkpoint.json").exists(), 120), "planning did not start"
    proc.send_signal(signal.SIGINT)
    output, _ = proc.communicate(timeout=60)
    assert proc.returncode == 1
    assert "interrupted" in output
    assert wait_for(lambda: not [p for p in agents if pid_alive(p)], 15), "agents left behind"


@pytest.mark.parametrize("schedule", ["ring", "parallel"])
def test_killed_agent_is_restarted_and_plan_unchanged(tmp_path, schedule):
    """Under parallel the other agent's result usually arrives while the dead one's robot is
    being reassigned: it must be kept, not dropped (the run then waited 600 s for it)."""
    out = tmp_path / "o"
    args = ["run", "scenario1-2", "--seed", "3", "--no-track", "--no-figures", "--out", str(out),
            "--epochs", "40", "--evaluations", "1000", "--schedule", schedule]
    proc = start_mapp(*args)
    run_tag = f"-{proc.pid}-"
    agents = wait_for(lambda: len(processes_with(run_tag)) >= 2 and processes_with(run_tag), 60)
    assert agents
    checkpoint = out / "checkpoint.json"
    assert wait_for(lambda: checkpoint.exists() and read_json(checkpoint)["epoch"] >= 2, 120)
    victim = sorted(agents)[0]
    import os
    os.kill(victim, signal.SIGKILL)
    output, _ = proc.communicate(timeout=180)
    assert proc.returncode == 0, output
    assert "restarting" in output
    assert read_json(out / "report.json")["dropped_messages"] == {}
    ref = reference_plan("scenario1-2", 3, schedule, epochs=40, evaluations=1000)
    assert read_json(out / "plan.json")["robots"] == ref["robots"]


def test_bad_scenario_is_refused_with_exit_2(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('[workspace]\nxmin = 0\nymin = 0\nxmax = -1\nymax = 1\n')
    proc = mapp("run", str(bad), "--no-track")
    assert proc.returncode == 2
    assert "bad.toml" in proc.stderr and "workspace" in proc.stderr
    assert mapp("run", "no-such-scenario").returncode == 2
    assert mapp("run", "scenario1-2", "--epochs", "0").returncode == 2


def test_the_report_splits_the_time_into_start_up_epochs_extra_epochs_and_check():
    from types import SimpleNamespace as NS

    from coordinator.pipeline import time_spent, time_words
    history = [NS(epoch=e, wall_s=w) for e, w in ((0, 0.1), (1, 0.4), (2, 0.7), (3, 1.5))]
    coevo = NS(history=history, scenario=NS(planner=NS(epochs=2)))
    result = NS(coevo=coevo, seconds={"planning": 3.0, "check": 0.2, "tracking": 5.0})
    spent = time_spent(result)
    assert spent == pytest.approx({"planning_s": 3.0, "start_s": 1.3, "epochs_s": 1.5,
                                   "extra_epochs_s": 0.8, "check_s": 0.2, "tracking_s": 5.0})
    assert time_words(spent) == ("start-up 1.30 s, epochs 1.50 s, of them extra 0.80 s, "
                                 "dense check and fallback 0.20 s, tracking 5.00 s")
    untracked = time_spent(NS(coevo=coevo, seconds={"planning": 3.0, "check": 0.2}))
    assert untracked["tracking_s"] is None and "tracking" not in time_words(untracked)
