"""The service behind deploy/zenoh/router-tls-acl.json5, for real: the service (certificate
`service`) answers a `client` certificate, while a session without a certificate cannot even
connect and a certificate of another name can neither submit nor read results; a client
certificate cannot listen to the jobs' runs."""
from __future__ import annotations

import os
import shutil
import threading
import time

import pytest
import zenoh

from common.wire.session import free_port
from common.wire.zenoh_bus import ZenohBus
from coordinator.service.client import Client, ServiceError
from coordinator.service.server import Service
from coordinator.service.store import Store
from helpers import DEPLOY, run_command
from test_deploy_zenoh import local_config


@pytest.fixture(scope="module")
def certs(tmp_path_factory):
    if not shutil.which("openssl"):
        pytest.skip("openssl is not installed")
    out = tmp_path_factory.mktemp("certs")
    env = {k: v for k, v in os.environ.items() if not k.startswith("MAPP_")}
    env["MAPP_CLIENT_NAMES"] = "service client intruder"
    proc = run_command(["sh", str(DEPLOY / "gen-certs.sh"), str(out)], env=env)
    assert proc.returncode == 0, proc.stderr
    return out


def test_only_a_client_certificate_reaches_the_service(certs, tmp_path):
    port = free_port()
    state = tmp_path / "state"
    store = Store(state)   # a finished job with its files, to be read
    job, _ = store.submit("r1", {}, {"figures": False, "track": None}, name="s", robots=2,
                          tracked=False, epochs=3)
    store.start(job)
    store.finish(job, "done", exit_code=0, files={"plan.json": b'{"secret": 1}'})
    store.close()
    sessions = [zenoh.open(local_config("router-tls-acl.json5", certs, "router",
                                        listen=[f"tls/127.0.0.1:{port}"]))]

    def session(identity: str) -> zenoh.Session:
        s = zenoh.open(local_config("client-tls.json5", certs, identity,
                                    connect=[f"tls/localhost:{port}"]))
        sessions.append(s)
        return s

    service = Service(ZenohBus(session("service")), "service", state)
    thread = threading.Thread(target=service.serve, daemon=True)
    thread.start()
    try:
        snooped = []
        snoop = session("client")
        snoop.declare_subscriber("mapp/service/job/**", lambda s: snooped.append(s))
        with Client(ZenohBus(session("client")), "service") as client:
            assert client.wait_service(20)
            outcome, files = client.result(job, timeout=20)
            assert outcome["state"] == "done" and files == {"plan.json": b'{"secret": 1}'}
            answer, _ = client.ask("list", timeout=20)
            assert [j["id"] for j in answer["jobs"]] == [job]
        with Client(ZenohBus(session("intruder")), "service") as intruder:
            assert not intruder.wait_service(2.0)     # it cannot even see the service
            intruder.service_up = True                # and what it sends goes nowhere
            with pytest.raises(ServiceError, match="no answer"):
                intruder.ask("fetch_result", job=job, timeout=4)
            with pytest.raises(ServiceError, match="no answer"):
                intruder.ask("submit", scenario={}, options={}, timeout=4)
        anonymous = local_config("client-tls.json5", certs, "client",
                                 connect=[f"tls/localhost:{port}"])
        for key in ("enable_mtls", "connect_private_key", "connect_certificate"):
            anonymous.insert_json5(f"transport/link/tls/{key}", "null")
        anonymous.insert_json5("connect/timeout_ms", "500")
        with pytest.raises(zenoh.ZError):
            sessions.append(zenoh.open(anonymous))   # no certificate, no session
        service.bus.publish("mapp/service/job/1/1/progress", b"x")
        time.sleep(0.5)
        assert snooped == [], "a client certificate must not read the jobs' runs"
        assert len(Store(state).jobs()) == 1, "nothing was submitted by the intruder"
    finally:
        service.stopping = True
        thread.join(timeout=15)
        for s in reversed(sessions):
            s.close()


def test_the_router_of_the_mapp_image_reads_the_deploy_configs(tmp_path):
    """python -m common.wire.router (docker-compose.pyrouter.yml): router.json5 with its listen
    endpoint replaced; a put from one client reaches another; SIGTERM ends it with 0."""
    import signal
    import subprocess
    import sys

    from common.wire.session import make_config, open_session
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    router = subprocess.Popen([sys.executable, "-m", "common.wire.router", "-c",
                               str(DEPLOY / "zenoh" / "router.json5"), "-l", endpoint],
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        got = []
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            try:
                with open_session(make_config("client", connect=[endpoint])) as a, \
                        open_session(make_config("client", connect=[endpoint])) as b:
                    b.declare_subscriber("mapp/x/**", lambda s: got.append(s.payload.to_bytes()))
                    while not got and time.monotonic() < deadline:
                        a.put("mapp/x/y", b"hello")
                        time.sleep(0.1)
                break
            except zenoh.ZError:
                time.sleep(0.3)
        assert got and got[0] == b"hello"
    finally:
        router.send_signal(signal.SIGTERM)
        output, _ = router.communicate(timeout=20)
    assert router.returncode == 0, output
    assert endpoint in output
