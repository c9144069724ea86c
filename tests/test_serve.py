"""`mapp serve` and its clients through real processes on the loopback: the same plan as
`mapp run`, warm agents reused, refusals, a killed and restarted service, a killed agent,
cancelling, several clients at once."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor

import pytest

from common.plans.plan import json_text
from helpers import SMALL, mapp, pid_alive, read_json, reference_plan, wait_for
from service_helpers import ServiceProcess, client_of, job_state, wait_for_pool

pytestmark = pytest.mark.timeout(420)


@pytest.fixture(scope="module")
def warm_service(tmp_path_factory):
    """One service for the tests that leave it as they found it (its start is most of a
    test's time): jobs, refusals, a replaced agent, a cancel, clients at once."""
    svc = ServiceProcess(tmp_path_factory.mktemp("serve") / "state", agents=4, trackers=4).start()
    try:
        wait_for_pool(svc.endpoint, 4, 4)
        yield svc
    finally:
        svc.stop()


@pytest.fixture
def service(warm_service):
    """The shared service, its pool whole again (a test before may have lost an agent)."""
    wait_for_pool(warm_service.endpoint, 4, 4)
    return warm_service


def test_a_job_gives_mapp_runs_plan_bytes_lines_and_files_on_warm_agents(service, tmp_path):
    out = tmp_path / "o1"
    proc = service.mapp("submit", "scenario1-4", "--seed", "2", *SMALL, "--wait", "-o", str(out))
    assert proc.returncode == 0, proc.stderr
    job = proc.stdout.strip()
    assert job.isdigit()
    plan = (out / "plan.json").read_text()
    ref = reference_plan("scenario1-4", 2, "ring")
    assert plan == json_text(ref)                       # the bytes `mapp run` writes
    assert {p.name for p in out.iterdir()} >= {"plan.json", "report.json", "paths.png",
                                               "convergence.png", "execution.png"}
    lines = proc.stderr.splitlines()
    assert lines[0].startswith("mapp submit scenario1-4: 4 robots, seed 2, schedule ring")
    assert [ln.split()[1] for ln in lines if ln.startswith("epoch")] == \
        ["0/3", "1/3", "2/3", "3/3"]
    assert any(ln.startswith("feasible: cost") and f"wrote {out}/plan.json" in ln
               for ln in lines)
    assert any(ln.startswith("tracked with Du") for ln in lines)
    report = read_json(out / "report.json")
    assert report["execution"]["collisions"] == 0
    first = {a["pid"] for a in report["agents"]}
    # a second job runs on the same warm processes and still gives the reference's plan
    out2 = tmp_path / "o2"
    proc = service.mapp("submit", "scenario1-4", "--seed", "3", "--schedule", "parallel",
                        *SMALL, "--no-track", "--wait", "-o", str(out2))
    assert proc.returncode == 0, proc.stderr
    assert (out2 / "plan.json").read_text() == json_text(reference_plan("scenario1-4", 3,
                                                                        "parallel"))
    second = {a["pid"] for a in read_json(out2 / "report.json")["agents"]}
    assert second <= set(service.worker_pids()) and first <= set(service.worker_pids())
    # what `mapp jobs` and `mapp result` show of them
    listing = service.mapp("jobs")
    assert listing.returncode == 0
    ours = (job, str(int(job) + 1))   # the service is shared with the module's other tests
    rows = [ln.split() for ln in listing.stdout.splitlines()[1:]]
    assert [r[:3] for r in rows if r[0] in ours] == [[job, "done", "scenario1-4"],
                                     [str(int(job) + 1), "done", "scenario1-4"]]
    again = tmp_path / "again"
    proc = service.mapp("result", job, "-o", str(again))
    assert proc.returncode == 0, proc.stderr
    assert (again / "plan.json").read_bytes() == (out / "plan.json").read_bytes()


def test_bad_input_is_refused_as_mapp_run_refuses_it(service, tmp_path):
    for bad in (["scenario1-4", "--seed", "-1"], ["no-such-scenario"],
                ["scenario1-4", "--disturbance", "-0.1"]):
        run = mapp("run", *bad, "--out", str(tmp_path / "r"))
        submit = service.mapp("submit", *bad)
        assert (run.returncode, submit.returncode) == (2, 2)
        assert submit.stderr.replace("mapp submit:", "mapp run:") == run.stderr
        assert submit.stdout == ""
    # the service checks a submission again: one that skipped the client's checks
    with client_of(service.endpoint) as client:
        assert client.wait_service(10)
        from coordinator.service.client import ServiceError
        with pytest.raises(ServiceError) as refused:
            client.ask("submit", scenario={"robots": []}, options={"figures": True})
        assert refused.value.code == 2 and "<submitted scenario>" in str(refused.value)
    assert "job" not in service.mapp("jobs").stdout.splitlines()[1:]
    assert service.mapp("result", "99").returncode == 2
    assert service.mapp("cancel", "99").returncode == 2


def test_a_killed_service_resumes_every_job_with_the_uninterrupted_plan(tmp_path):
    state = tmp_path / "state"
    svc = ServiceProcess(state, agents=2, trackers=0).start()
    long_job = ["scenario1-2", "--seed", "4", "--epochs", "30", "--evaluations", "1000",
                "--no-track", "--no-figures"]
    try:
        wait_for_pool(svc.endpoint, 2)
        first = svc.mapp("submit", *long_job).stdout.strip()
        queued = svc.mapp("submit", "scenario1-2", "--seed", "7", *SMALL, "--no-track",
                          "--no-figures").stdout.strip()
        assert wait_for(lambda: job_state(svc.endpoint, first)["epoch"] >= 3, 120)
        workers = svc.kill()
        assert wait_for(lambda: not [p for p in workers if pid_alive(p)], 30), \
            "workers of a killed service must end by themselves"
        svc = ServiceProcess(state, agents=2, trackers=0, port=svc.port).start()
        wait_for_pool(svc.endpoint, 2)
        out1, out2 = tmp_path / "first", tmp_path / "queued"
        got1 = svc.mapp("result", first, "--wait", "-o", str(out1))
        got2 = svc.mapp("result", queued, "--wait", "-o", str(out2))
        assert (got1.returncode, got2.returncode) == (0, 0), got1.stderr + got2.stderr
        lines = []
        with client_of(svc.endpoint) as client:
            assert client.wait_service(10)
            client.follow(first, lambda msg: lines.append(msg["text"]), timeout=30)
        assert sum("resumes after epoch" in ln for ln in lines) == 1, lines
    finally:
        svc.stop()
    ref = reference_plan("scenario1-2", 4, "ring", epochs=30, evaluations=1000)
    assert (out1 / "plan.json").read_text() == json_text(ref)
    assert (out2 / "plan.json").read_text() == json_text(reference_plan("scenario1-2", 7, "ring"))
    history = read_json(out1 / "report.json")["history"]
    assert [h["epoch"] for h in history] == list(range(31))


def test_an_agent_killed_mid_job_is_replaced_and_the_plan_is_unchanged(service, tmp_path):
    # four robots on the four agents: whichever is killed was planning one of them
    job = service.mapp("submit", "scenario1-4", "--seed", "6", "--epochs", "16",
                       "--evaluations", "800", "--no-track", "--no-figures").stdout.strip()
    assert wait_for(lambda: job_state(service.endpoint, job)["epoch"] >= 2, 120)
    busy = [a for a in service.worker_pids() if _is_agent(a)]
    victim = busy[0]
    os.kill(victim, signal.SIGKILL)
    out = tmp_path / "out"
    got = service.mapp("result", job, "--wait", "-o", str(out))
    assert got.returncode == 0, got.stderr
    ref = reference_plan("scenario1-4", 6, "ring", epochs=16, evaluations=800)
    assert (out / "plan.json").read_text() == json_text(ref)
    report = read_json(out / "report.json")
    assert any("lost" in e for e in report["events"]), report["events"]
    assert len(report["agents"]) == 5 and victim in {a["pid"] for a in report["agents"]}
    assert wait_for_pool(service.endpoint, 4, 4)          # the pool is whole again


def _is_agent(pid: int) -> bool:
    try:
        return b"agent_service" in open(f"/proc/{pid}/cmdline", "rb").read()
    except OSError:
        return False


def test_cancel_stops_a_running_job_and_frees_its_agents(service, tmp_path):
    job = service.mapp("submit", "scenario1-4", "--epochs", "200", "--evaluations", "1000",
                       "--no-track", "--no-figures").stdout.strip()
    assert wait_for(lambda: job_state(service.endpoint, job)["epoch"] >= 1, 120)
    cancel = service.mapp("cancel", job)
    assert cancel.returncode == 0, cancel.stderr
    assert wait_for(lambda: job_state(service.endpoint, job)["state"] == "cancelled", 60)
    got = service.mapp("result", job, "-o", str(tmp_path / "c"))
    assert got.returncode == 1 and "cancelled" in got.stderr
    assert service.mapp("cancel", job).returncode == 1    # finished already
    wait_for_pool(service.endpoint, 4, 4, timeout=60)


def test_clients_at_once_lose_and_duplicate_nothing(service, tmp_path):
    def client(k: int) -> list[str]:
        jobs = []
        for j in range(3):
            proc = service.mapp("submit", "scenario1-2", "--seed", str(10 * k + j),
                                "--epochs", "2", "--evaluations", "100", "--no-track",
                                "--no-figures")
            assert proc.returncode == 0, proc.stderr
            jobs.append(proc.stdout.strip())
        return jobs

    with ThreadPoolExecutor(4) as pool:
        submitted = [j for jobs in pool.map(client, range(4)) for j in jobs]
    assert len(submitted) == len(set(submitted)) == 12
    assert wait_for(lambda: all(job_state(service.endpoint, j)["state"] == "done"
                                for j in submitted), 300, step=2.0)
    with client_of(service.endpoint) as c:
        assert c.wait_service(10)
        listing, _ = c.ask("list")
    listed = [j["id"] for j in listing["jobs"]]      # with the module's other tests' jobs
    assert len(listed) == len(set(listed)) and set(submitted) <= set(listed)
    seeds = {}
    for j in submitted:
        with client_of(service.endpoint) as c:
            assert c.wait_service(10)
            outcome, files = c.result(j)
        seeds[j] = read_json_bytes(files["report.json"])["seed"]
    assert sorted(seeds.values()) == sorted(10 * k + j for k in range(4) for j in range(3))


def test_ring_jobs_at_once_share_the_cores_and_keep_their_plans(service, tmp_path):
    """Under the ring one agent of a job computes at a time, on every core it may use; two ring
    jobs at once each take half (with threads on every core both took 4x as long on two
    cores). The thread count changes no plan."""
    from common.planner import threads
    # a job that plans for minutes (it is cancelled once the other is done)
    long = service.mapp("submit", "scenario1-2", "--seed", "4", "--epochs", "5000",
                        "--evaluations", "300", "--no-track", "--no-figures")
    assert long.returncode == 0, long.stderr
    first = long.stdout.strip()
    assert wait_for(lambda: job_state(service.endpoint, first)["epoch"] >= 1, 120, step=0.2)
    out = tmp_path / "short"
    short = service.mapp("submit", "scenario1-2", "--seed", "5", *SMALL, "--no-track",
                         "--no-figures", "--wait", "-o", str(out))
    assert short.returncode == 0, short.stderr
    assert job_state(service.endpoint, first)["state"] == "running"   # they overlapped
    assert service.mapp("cancel", first).returncode == 0
    report = read_json(out / "report.json")
    assert [a["threads"] for a in report["agents"]] == [max(1, threads.available() // 2)] * 2
    assert (out / "plan.json").read_text() == json_text(reference_plan("scenario1-2", 5, "ring"))
    assert wait_for(lambda: job_state(service.endpoint, first)["state"] == "cancelled", 60)
    wait_for_pool(service.endpoint, 4, 4, timeout=60)


def read_json_bytes(data: bytes) -> dict:
    import json
    return json.loads(data)


def test_submit_without_a_service_says_so():
    from common.wire.session import free_port
    proc = subprocess.run([sys.executable, "-m", "coordinator.cli", "submit", "scenario1-2",
                           "--connect", f"tcp/127.0.0.1:{free_port()}"], capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode == 1
    assert "mapp serve" in proc.stderr and proc.stdout == ""


def test_the_service_benchmark_checks_what_it_measures(tmp_path):
    """`python -m benchmarks --only service --quick`: its correctness parts hold (the numbers
    themselves are for docs/benchmarks.md, not for a test)."""
    from benchmarks.__main__ import main as bench_main
    out = tmp_path / "results.json"
    code = bench_main(["--quick", "--only", "service", "--out", str(out), "--docs",
                       str(tmp_path / "benchmarks.md"), "--workdir", str(tmp_path / "work")])
    assert code == 0
    s = read_json(out)["service"]
    assert s["clients"]["done"] == s["clients"]["unique_ids"] == s["clients"]["jobs"]
    assert s["clients"]["seeds_match"]
    assert s["restart"]["states"] == ["done", "done"]
    assert s["restart"]["interrupted_plan_equals_uninterrupted"]
    assert s["restart"]["queued_plan_equals"]
    assert s["agent_loss"]["state"] == "done" and s["agent_loss"]["plan_equals_uninterrupted"]
    assert s["scaling"]["same_plan_twice"] and s["scaling"]["feasible"] is not None
    assert "## 10. The planning service" in (tmp_path / "benchmarks.md").read_text()
