"""No false deaths: a coordinator that is only slow (its set-up takes several zenoh leases)
stays alive to its agents, and none of them gives up on it or is restarted."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from helpers import read_json

TESTS = Path(__file__).resolve().parent


def test_a_set_up_slower_than_the_lease_loses_no_agent(tmp_path):
    out = tmp_path / "run"
    env = {**os.environ, "MAPP_ZENOH_LEASE_MS": "1000", "SLOW_SETUP_S": "5",
           "PYTHONPATH": os.pathsep.join([str(TESTS.parent), str(TESTS)])}
    done = subprocess.run([sys.executable, str(TESTS / "slow_setup_run.py"), "run", "scenario1-2",
                           "--epochs", "1", "--evaluations", "200", "--no-track", "--no-figures",
                           "--out", str(out)], capture_output=True, text=True, env=env,
                          timeout=240)
    assert done.returncode == 0, done.stderr
    report = read_json(out / "report.json")
    assert report["timing"]["seed_plan_s"] >= 5.0          # the premise: the set-up was slow
    logs = "".join(p.read_text() for p in (out / "logs").glob("*.log"))
    assert "coordinator gone" not in logs
    assert "restarting" not in done.stderr and not report["events"]
    assert len(report["agents"]) == 2 and all(a["robots"] for a in report["agents"])
