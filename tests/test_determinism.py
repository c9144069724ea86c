"""Plans do not depend on how many BLAS threads a process started with, or on import order.

On some processors (an AMD EPYC here) OpenBLAS gives a matrix product a different last bit
with 2 threads than with 1, and the evolutionary run turns that into another plan: scenario1-2,
seed 4, 10 epochs x 1000 evaluations, is one such case there. The planner therefore sets BLAS to
one thread where it computes (common/blas.py); these tests start processes with 1 and with 2
threads and compare their plans bit for bit.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from helpers import mapp, read_json

pytestmark = pytest.mark.timeout(240)

ROOT = Path(__file__).resolve().parent.parent
CASE = ("scenario1-2", 4, 10, 1000)   # scenario, seed, epochs, evaluations

# numpy is imported before anything of the project's, as a user script or a test module may.
_REFERENCE = """
import json, sys
import numpy
from threadpoolctl import threadpool_info
started = sorted({i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"})
from common.planner.coevolution import Coevolution, InProcessPool, run_coevolution
from common.world.scenario import load_scenario
from coordinator.outputs import build_plan
name, seed, epochs, evaluations = sys.argv[1], *map(int, sys.argv[2:5])
scenario = load_scenario(name).with_planner(seed=seed, schedule="ring", epochs=epochs,
                                            evaluations=evaluations)
plan = build_plan(run_coevolution(Coevolution(scenario), InProcessPool(scenario)))
during = sorted({i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"})
print(json.dumps({"started": started, "during": during, "robots": plan["robots"]}))
"""


def _env(threads: int) -> dict:
    env = dict(os.environ, OPENBLAS_NUM_THREADS=str(threads), OMP_NUM_THREADS=str(threads),
               MKL_NUM_THREADS=str(threads))
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")])
    return env


def reference_in_process_with(threads: int) -> dict:
    name, seed, epochs, evaluations = CASE
    out = subprocess.run([sys.executable, "-c", _REFERENCE, name, str(seed), str(epochs),
                          str(evaluations)], capture_output=True, text=True, timeout=200,
                         env=_env(threads), cwd=ROOT)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.splitlines()[-1])


def test_blas_runs_one_thread_while_planning_whatever_the_process_started_with():
    ref = reference_in_process_with(2)
    if ref["started"] != [2]:
        pytest.skip(f"BLAS did not start with 2 threads here ({ref['started']})")
    assert ref["during"] == [1]


@pytest.mark.parametrize("ref_threads, agent_threads", [(2, 1), (1, 2)])
def test_reference_and_agents_agree_across_blas_thread_counts(tmp_path, ref_threads,
                                                               agent_threads):
    name, seed, epochs, evaluations = CASE
    ref = reference_in_process_with(ref_threads)
    out = tmp_path / "out"
    proc = mapp("run", name, "--seed", str(seed), "--epochs", str(epochs), "--evaluations",
                str(evaluations), "--no-track", "--no-figures", "--out", str(out),
                env=_env(agent_threads), cwd=ROOT)
    assert proc.returncode in (0, 3), proc.stdout + proc.stderr
    assert read_json(out / "plan.json")["robots"] == ref["robots"]
