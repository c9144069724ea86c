"""deploy/zenoh's configuration files: parsed by the eclipse-zenoh package itself (which
rejects unknown keys), read as the processes read them, and the TLS ones exercised for real
(mutual TLS, access control) with certificates from deploy/gen-certs.sh when openssl exists.
"""
from __future__ import annotations

import json
import os
import re
import shutil
import sys
import time
from pathlib import Path

import pytest
import zenoh

from helpers import DEPLOY, ZENOH_DIR, run_command


# --- (b) zenoh configuration files -------------------------------------------------------------
def zenoh_files() -> list[Path]:
    return sorted(ZENOH_DIR.glob("*.json5"))


def get(config: zenoh.Config, key: str):
    return json.loads(config.get_json(key))


def test_zenoh_config_files_exist():
    names = {p.name for p in zenoh_files()}
    assert {"router.json5", "client.json5", "router-tls.json5", "client-tls.json5",
            "router-acl.json5", "router-tls-acl.json5"} <= names


@pytest.mark.parametrize("path", zenoh_files(), ids=lambda p: p.name)
def test_zenoh_config_parses_and_is_consistent(path):
    config = zenoh.Config.from_file(str(path))   # rejects unknown keys and bad values
    mode = get(config, "mode")
    assert mode == ("router" if path.name.startswith("router") else "client")
    assert get(config, "scouting/multicast/enabled") is False
    endpoints = get(config, "listen/endpoints" if mode == "router" else "connect/endpoints")
    tls = "tls" in path.stem
    if mode == "router":
        assert endpoints == ["tls/0.0.0.0:7443" if tls else "tcp/0.0.0.0:7447"]
    else:
        assert endpoints == ["tls/router:7443" if tls else "tcp/router:7447"]
    link = get(config, "transport/link/tls")
    if tls:
        assert get(config, "transport/link/protocols") == ["tls"]
        assert link["root_ca_certificate"] == "/run/secrets/ca.crt"
        assert link["enable_mtls"] is True
        assert link["verify_name_on_connect"] is True
        if mode == "router":
            assert link["listen_private_key"] == "/run/secrets/router.key"
            assert link["listen_certificate"] == "/run/secrets/router.crt"
        assert link["connect_private_key"] == f"/run/secrets/{'router' if mode == 'router' else 'client'}.key"
        assert link["connect_certificate"] == f"/run/secrets/{'router' if mode == 'router' else 'client'}.crt"
    else:
        assert all(v in (None, False) for k, v in link.items() if not k.startswith("so_"))
    acl = get(config, "access_control")
    if "acl" in path.stem:
        assert acl["enabled"] is True and acl["default_permission"] == "deny"
        for rule in acl["rules"]:
            assert rule["permission"] == "allow"
            # the key space of one run or service, or keys within it
            assert all(re.fullmatch(r"mapp/[A-Za-z0-9_-]+/(\*\*|[A-Za-z0-9_/*-]+)", k)
                       for k in rule["key_exprs"])
    else:
        assert acl["enabled"] is False


def test_processes_accept_the_client_configs(monkeypatch):
    """common.wire.session reads them like mapp-agent does (MAPP_ZENOH_CONFIG + MAPP_ZENOH_CONNECT)."""
    from common.wire.session import config_from_env_and_args
    for name, endpoint in (("client.json5", "tcp/router:7447"), ("client-tls.json5", "tls/router:7443")):
        monkeypatch.setenv("MAPP_ZENOH_CONFIG", str(ZENOH_DIR / name))
        monkeypatch.setenv("MAPP_ZENOH_CONNECT", endpoint)
        config = config_from_env_and_args(None, None, None)
        assert get(config, "mode") == "client"
        assert get(config, "connect/endpoints") == [endpoint]


# --- TLS, mutual TLS and access control, for real, with gen-certs.sh ---------------------------
@pytest.fixture(scope="module")
def certs(tmp_path_factory):
    if not shutil.which("openssl"):
        pytest.skip("openssl is not installed")
    out = tmp_path_factory.mktemp("certs")
    env = {k: v for k, v in os.environ.items() if not k.startswith("MAPP_")}
    env["MAPP_CLIENT_NAMES"] = "coordinator agent intruder"
    proc = run_command(["sh", str(DEPLOY / "gen-certs.sh"), str(out)], env=env)
    assert proc.returncode == 0, proc.stderr
    for name in ("ca", "router", "coordinator", "agent", "intruder"):
        assert (out / f"{name}.crt").is_file()
        assert (out / f"{name}.key").stat().st_mode & 0o077 == 0, "keys must be private"
    again = run_command(["sh", str(DEPLOY / "gen-certs.sh"), str(out)], env=env)
    assert again.returncode == 0 and "keeping" in again.stdout
    return out


def local_config(file: str, certs: Path, identity: str, **endpoints) -> zenoh.Config:
    """A deploy/zenoh file with its /run/secrets paths pointed at `certs` (identity.key/crt)."""
    config = zenoh.Config.from_file(str(ZENOH_DIR / file))
    for key, value in get(config, "transport/link/tls").items():
        if isinstance(value, str) and value.startswith("/run/secrets/"):
            name = Path(value).name.replace("client.", f"{identity}.")
            config.insert_json5(f"transport/link/tls/{key}", json.dumps(str(certs / name)))
    for key, value in endpoints.items():
        config.insert_json5(f"{key}/endpoints", json.dumps(value))
    config.insert_json5("connect/timeout_ms", "3000")
    return config


def test_mutual_tls_and_access_control(certs):
    """Only the run's certificates reach the run's key space. Each negative check (a message
    that must not arrive) is judged only once a positive control sent the same way has
    arrived: a denied put first on the same session as an allowed one, or a session that puts
    and closes, followed by a control message once the router has dropped its link."""
    import threading

    from common.wire.session import listening_session
    router, endpoint = listening_session(
        lambda ep: local_config("router-tls-acl.json5", certs, "router", listen=[ep]),
        scheme="tls")
    port = endpoint.rsplit(":", 1)[1]
    sessions = [router]
    try:
        def client(identity: str) -> zenoh.Session:
            s = zenoh.open(local_config("client-tls.json5", certs, identity,
                                        connect=[f"tls/localhost:{port}"]))
            sessions.append(s)
            return s

        agent, coordinator = client("agent"), client("coordinator")
        got: list[tuple[str, str, bytes]] = []   # (receiver, key, payload)
        arrived = threading.Condition()

        def receive(who: str):
            def on_sample(s) -> None:
                with arrived:
                    got.append((who, str(s.key_expr), s.payload.to_bytes()))
                    arrived.notify_all()
            return on_sample

        def wait_until_got(item, resend=None) -> None:
            deadline = time.monotonic() + 10
            with arrived:
                while item not in got and time.monotonic() < deadline:
                    if resend:
                        resend()
                    arrived.wait(0.05)
            assert item in got, f"the positive control {item} never arrived"

        for key in ("mapp/demo/x", "other/x"):
            agent.declare_subscriber(key, receive("agent"))
        # the coordinator's denied put goes first on the same session as the allowed one
        wait_until_got(("agent", "mapp/demo/x", b"run"), resend=lambda: (
            coordinator.put("other/x", b"other"), coordinator.put("mapp/demo/x", b"run")))

        def put_and_leave(identity: str, payload: bytes, control: bytes) -> None:
            """`identity` puts `payload` and closes; once the router has dropped its link it
            has routed the put, ahead of the control message it forwards after it."""
            s = client(identity)
            zid = str(s.info.zid())
            s.put("mapp/demo/x", payload)
            sessions.remove(s)
            s.close()
            gone = time.monotonic() + 10
            while zid in {str(t.zid) for t in router.info.transports()}:
                assert time.monotonic() < gone, f"the router kept {identity}'s link"
                time.sleep(0.01)
            coordinator.put("mapp/demo/x", control)
            wait_until_got(("agent", "mapp/demo/x", control))

        put_and_leave("agent", b"agent", b"control-1")         # a run certificate: arrives
        assert ("agent", "mapp/demo/x", b"agent") in got, got
        put_and_leave("intruder", b"intruder", b"control-2")   # not in the ACL: denied
        remote = list(got)
        assert all(key == "mapp/demo/x" for _, key, _ in remote), f"ACL leaked: {remote}"
        assert all(who == "agent" for who, _, _ in remote), f"a CN outside the ACL got data: {remote}"
        assert b"intruder" not in {p for _, _, p in remote}, f"a CN outside the ACL sent data: {remote}"

        anonymous = local_config("client-tls.json5", certs, "agent",
                                 connect=[f"tls/localhost:{port}"])
        for key in ("enable_mtls", "connect_private_key", "connect_certificate"):
            anonymous.insert_json5(f"transport/link/tls/{key}", "null")
        anonymous.insert_json5("connect/timeout_ms", "500")
        with pytest.raises(zenoh.ZError):
            sessions.append(zenoh.open(anonymous))   # mutual TLS: no certificate, no session
    finally:
        for s in reversed(sessions):
            s.close()


def test_gen_certs_script_is_posix_sh():
    script = DEPLOY / "gen-certs.sh"
    assert script.read_text().startswith("#!/bin/sh")
    assert os.access(script, os.X_OK)
    assert run_command(["sh", "-n", str(script)]).returncode == 0


if __name__ == "__main__":
    sys.exit(pytest.main([__file__, "-v"]))
