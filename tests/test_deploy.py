"""deploy/: compose files, zenoh configs, certificates and the Dockerfile hang together.

No Docker engine is needed: the compose files are resolved with `docker compose config`
(Compose v2) or Debian's `docker-compose config` (v1.29), whose `config` command only parses;
without either the compose checks skip (CI installs the `docker-compose` package). The zenoh
configs are parsed by the eclipse-zenoh package itself, which rejects unknown keys; the TLS ones
are also exercised with certificates from deploy/gen-certs.sh when openssl exists.
"""
from __future__ import annotations

import atexit
import json
import os
import re
import shlex
import shutil
import subprocess
import sys
import tempfile
import time
import tomllib
from concurrent.futures import ThreadPoolExecutor
from functools import lru_cache
from importlib.metadata import version
from pathlib import Path

import pytest
import zenoh

ROOT = Path(__file__).resolve().parents[1]
DEPLOY = ROOT / "deploy"
ZENOH_DIR = DEPLOY / "zenoh"
OUR_SERVICES = ("coordinator", "agent", "tracker")
ROLE_COMMAND = {"coordinator": "mapp-coordinator", "agent": "mapp-agent", "tracker": "mapp-tracker"}
COMPOSE_SETS = {
    "compose": ["docker-compose.yml"],
    "compose+tls": ["docker-compose.yml", "docker-compose.tls.yml"],
    "stack": ["docker-stack.yml"],
    "stack+tls": ["docker-stack.yml", "docker-compose.tls.yml"],
}
TLS_SETS = ("compose+tls", "stack+tls")


def pyproject() -> dict:
    return tomllib.loads((ROOT / "pyproject.toml").read_text())


def console_scripts() -> set[str]:
    return set(pyproject()["project"]["scripts"])


def zenoh_version() -> str:
    return version("eclipse-zenoh")


# --- resolving compose files -------------------------------------------------------------------
def _run(cmd: list[str], **kw) -> subprocess.CompletedProcess:
    return subprocess.run(cmd, capture_output=True, text=True, timeout=60, **kw)


@lru_cache(maxsize=None)
def compose_command() -> tuple[str, ...] | None:
    if shutil.which("docker"):
        try:
            if _run(["docker", "compose", "version"]).returncode == 0:
                return ("docker", "compose")
        except (OSError, subprocess.TimeoutExpired):
            pass
    if shutil.which("docker-compose"):
        return ("docker-compose",)
    return None


def compose_env() -> dict[str, str]:
    """The caller's environment without anything that would change the files' defaults."""
    env = {k: v for k, v in os.environ.items()
           if not k.startswith(("MAPP_", "ZENOH_", "COMPOSE_")) and k not in ("SCENARIO", "RUST_LOG")}
    env["MAPP_IMAGE"] = "registry.example.org/mapp:test"   # required by docker-stack.yml
    return env


def yaml_to_data(text: str, compose: tuple[str, ...]):
    try:
        import yaml  # type: ignore[import-not-found]
        return yaml.safe_load(text)
    except ImportError:
        pass
    # Debian's docker-compose is a Python program that depends on PyYAML: use its interpreter
    exe = shutil.which(compose[0])
    first = Path(exe).read_bytes()[:200].split(b"\n")[0].decode(errors="replace") if exe else ""
    if first.startswith("#!") and "python" in first:
        interp = shlex.split(first[2:])
        proc = _run(interp + ["-c", "import json,sys,yaml; json.dump(yaml.safe_load(sys.stdin), "
                                    "sys.stdout)"], input=text)
        if proc.returncode == 0:
            return json.loads(proc.stdout)
    pytest.skip("cannot read the YAML printed by docker-compose config: install PyYAML")


@lru_cache(maxsize=None)
def empty_env_file() -> str:
    """Stands in for a developer's deploy/.env, so that the files' own defaults are checked."""
    fd, path = tempfile.mkstemp(prefix="mapp-empty-", suffix=".env")
    os.close(fd)
    atexit.register(os.unlink, path)
    return path


def _resolve(compose: tuple[str, ...], name: str, env_file: str | None = None):
    """(config, None) or (None, error) for one set of compose files."""
    files = ["--env-file", env_file or empty_env_file(),
             *[a for f in COMPOSE_SETS[name] for a in ("-f", str(DEPLOY / f))]]
    env = compose_env()
    if compose == ("docker", "compose"):
        proc = _run([*compose, *files, "config", "--format", "json"], env=env, cwd=DEPLOY)
        if proc.returncode:
            return None, f"{name}: docker compose config failed:\n{proc.stderr}"
        return json.loads(proc.stdout), None
    proc = _run([*compose, *files, "config"], env=env, cwd=DEPLOY)
    if proc.returncode:
        return None, f"{name}: docker-compose config failed:\n{proc.stderr}"
    return proc.stdout, None


@lru_cache(maxsize=None)
def resolve_all() -> dict:
    compose = compose_command()
    if compose is None:
        return {}
    with ThreadPoolExecutor(len(COMPOSE_SETS)) as pool:   # each run starts an interpreter
        futures = {name: pool.submit(_resolve, compose, name) for name in COMPOSE_SETS}
        return {name: f.result() for name, f in futures.items()}


@lru_cache(maxsize=None)
def resolved(name: str) -> dict:
    """The merged, interpolated, validated configuration of one set of compose files."""
    compose = compose_command()
    if compose is None:
        pytest.skip("neither `docker compose` nor `docker-compose` is installed "
                    "(apt-get install docker-compose)")
    data, error = resolve_all()[name]
    assert error is None, error
    return yaml_to_data(data, compose) if isinstance(data, str) else data


def as_argv(command) -> list[str]:
    if command is None:
        return []
    return shlex.split(command) if isinstance(command, str) else [str(c) for c in command]


def mounts(service: dict, top: dict) -> dict[str, Path]:
    """Container path -> host path of the service's bind mounts and file configs."""
    out: dict[str, Path] = {}
    for vol in service.get("volumes") or []:
        if isinstance(vol, str):
            parts = vol.split(":")
            if len(parts) >= 2 and parts[0].startswith(("/", ".")):
                out[parts[1]] = Path(parts[0])
        elif vol.get("type", "bind") == "bind" and vol.get("source", "").startswith(("/", ".")):
            out[vol["target"]] = Path(vol["source"])
    for cfg in service.get("configs") or []:
        source = cfg if isinstance(cfg, str) else cfg["source"]
        target = f"/{source}" if isinstance(cfg, str) else cfg.get("target", f"/{source}")
        file = (top.get("configs") or {}).get(source, {}).get("file")
        if file:
            out[target] = Path(file)
    return out


def host_path(container_path: str, service: dict, top: dict) -> Path | None:
    for target, source in sorted(mounts(service, top).items(), key=lambda kv: -len(kv[0])):
        if container_path == target:
            return source
        if container_path.startswith(target.rstrip("/") + "/"):
            return source / container_path[len(target.rstrip("/")) + 1:]
    return None


def secret_targets(service: dict) -> dict[str, str]:
    """/run/secrets/TARGET -> secret name."""
    out = {}
    for sec in service.get("secrets") or []:
        source = sec if isinstance(sec, str) else sec["source"]
        target = source if isinstance(sec, str) else (sec.get("target") or source)
        out[target if target.startswith("/") else f"/run/secrets/{target}"] = source
    return out


def env_of(service: dict) -> dict[str, str]:
    env = service.get("environment") or {}
    if isinstance(env, list):
        env = dict(e.split("=", 1) for e in env)
    return {k: "" if v is None else str(v) for k, v in env.items()}


def tls_paths(config_file: Path) -> set[str]:
    tls = json.loads(zenoh.Config.from_file(str(config_file)).get_json("transport/link/tls"))
    return {v for v in tls.values() if isinstance(v, str) and v.startswith("/")}


# --- (a) compose files -------------------------------------------------------------------------
@pytest.mark.parametrize("name", list(COMPOSE_SETS))
def test_compose_services_images_and_commands(name):
    top = resolved(name)
    services = top["services"]
    assert {"router", *OUR_SERVICES} <= set(services), f"{name}: services {sorted(services)}"
    assert services["router"]["image"] == f"eclipse/zenoh:{zenoh_version()}", \
        "the router image must match the eclipse-zenoh Python package"
    scripts = console_scripts()
    for svc in OUR_SERVICES:
        conf = services[svc]
        argv = as_argv(conf.get("entrypoint")) + as_argv(conf.get("command"))
        assert argv, f"{name}/{svc}: no command"
        assert argv[0] in scripts, f"{name}/{svc}: {argv[0]!r} is not a [project.scripts] entry"
        assert argv[0] == ROLE_COMMAND[svc]
        env = env_of(conf)
        assert env.get("MAPP_RUN_ID") == "demo"
        assert env.get("MAPP_ZENOH_CONNECT", "").split("/")[0] in ("tcp", "tls")
        if "build" in conf:   # the image is built from the checkout with deploy/Dockerfile
            build = conf["build"]
            context = Path(build["context"] if isinstance(build, dict) else build)
            assert context.resolve() == ROOT
            assert (context / build.get("dockerfile", "Dockerfile")).resolve() == DEPLOY / "Dockerfile"
        else:
            assert name.startswith("stack") and conf["image"] == "registry.example.org/mapp:test"
    for svc in services:
        assert "container_name" not in services[svc], "scaled services cannot have fixed names"
    for svc in ("agent", "tracker"):
        for port in services[svc].get("ports") or []:
            raise AssertionError(f"{name}/{svc} publishes {port}: it could not be scaled")


@pytest.mark.parametrize("name", list(COMPOSE_SETS))
def test_compose_zenoh_configs_are_mounted_and_exist(name):
    top = resolved(name)
    services = top["services"]
    argv = as_argv(services["router"].get("command"))
    assert "-c" in argv, f"{name}: the router must be given a config file"
    router_cfg = argv[argv.index("-c") + 1]
    router_file = host_path(router_cfg, services["router"], top)
    assert router_file is not None and router_file.resolve().is_file(), \
        f"{name}: router config {router_cfg} is not a mounted file of deploy/zenoh"
    assert router_file.resolve().parent == ZENOH_DIR
    for svc in OUR_SERVICES:
        conf = services[svc]
        client_cfg = env_of(conf)["MAPP_ZENOH_CONFIG"]
        client_file = host_path(client_cfg, conf, top)
        assert client_file is not None and client_file.resolve().is_file(), \
            f"{name}/{svc}: MAPP_ZENOH_CONFIG={client_cfg} is not a mounted file"
        tls = name in TLS_SETS
        assert client_file.name == ("client-tls.json5" if tls else "client.json5")
        assert env_of(conf)["MAPP_ZENOH_CONNECT"].startswith("tls/" if tls else "tcp/")
    for volume in services["coordinator"].get("volumes") or []:
        target = volume.split(":")[1] if isinstance(volume, str) else volume["target"]
        if target == "/data/out":
            break
    else:
        raise AssertionError(f"{name}: the coordinator's /data/out is not a volume")


@pytest.mark.parametrize("name", TLS_SETS)
def test_compose_tls_secrets_match_the_zenoh_configs(name):
    top = resolved(name)
    services = top["services"]
    secrets = top.get("secrets") or {}
    for secret in secrets.values():
        assert Path(secret["file"]).name != "ca.key", "the CA private key must never be mounted"
        assert Path(secret["file"]).parent.name == "certs"
    argv = as_argv(services["router"]["command"])
    router_file = host_path(argv[argv.index("-c") + 1], services["router"], top)
    assert tls_paths(router_file) <= set(secret_targets(services["router"])), \
        "the router's TLS files must all be secrets of the router"
    for svc in OUR_SERVICES:
        conf = services[svc]
        client_file = host_path(env_of(conf)["MAPP_ZENOH_CONFIG"], conf, top)
        provided = secret_targets(conf)
        assert tls_paths(client_file) <= set(provided), f"{name}/{svc}: missing TLS secrets"
        assert provided["/run/secrets/client.key"] == f"{svc}.key", "one identity per role"
        assert all(not s.startswith("router") for s in provided.values())


def test_env_example_does_not_undo_the_tls_override():
    """`cp .env.example .env` (README.md) must leave docker-compose.tls.yml's defaults working:
    a router config set there would also replace router-tls.json5 and strand the TLS clients."""
    compose = compose_command()
    if compose is None:
        pytest.skip("neither `docker compose` nor `docker-compose` is installed")
    for name in ("compose", "compose+tls"):
        data, error = _resolve(compose, name, env_file=str(DEPLOY / ".env.example"))
        assert error is None, error
        top = yaml_to_data(data, compose) if isinstance(data, str) else data
        services = top["services"]
        argv = as_argv(services["router"]["command"])
        router_cfg = Path(argv[argv.index("-c") + 1]).name
        tls = name in TLS_SETS
        assert router_cfg.startswith("router-tls" if tls else "router."), \
            f"{name} with .env.example: the router runs {router_cfg}"
        for svc in OUR_SERVICES:
            env = env_of(services[svc])
            assert env["MAPP_ZENOH_CONNECT"].startswith("tls/" if tls else "tcp/")
            assert Path(env["MAPP_ZENOH_CONFIG"]).name == ("client-tls.json5" if tls else "client.json5")


def documented_commands() -> list[str]:
    """The shell lines of README.md's ```sh blocks and of the compose files' header comments."""
    lines = []
    for block in re.findall(r"```sh\n(.*?)```", (DEPLOY / "README.md").read_text(), re.S):
        lines += block.replace("\\\n", " ").splitlines()
    for name in ("docker-compose.yml", "docker-compose.tls.yml", "docker-stack.yml"):
        lines += [line.lstrip("#") for line in (DEPLOY / name).read_text().splitlines()
                  if line.startswith("#")]
    return [line.strip() for line in lines if "docker" in line]


def test_documented_coordinator_runs_in_an_up_of_its_own():
    """`--exit-code-from` implies `--abort-on-container-exit`: with the agents attached, their
    exit at the end of the run stops the coordinator before it has exited by itself."""
    checked = 0
    for line in documented_commands():
        words = shlex.split(line, comments=True)
        if "--exit-code-from" not in words or "up" not in words:
            continue
        services, i = [], words.index("up") + 1
        while i < len(words):
            if words[i] in ("--scale", "--exit-code-from", "-t", "--timeout"):
                i += 2
                continue
            if not words[i].startswith("-"):
                services.append(words[i])
            i += 1
        assert services == ["coordinator"], f"attach only the coordinator: {line}"
        checked += 1
    assert checked, "README.md shows no `up --exit-code-from coordinator coordinator`"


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
            assert all(re.fullmatch(r"mapp/[A-Za-z0-9_-]+/\*\*", k) for k in rule["key_exprs"])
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
    proc = _run(["sh", str(DEPLOY / "gen-certs.sh"), str(out)], env=env)
    assert proc.returncode == 0, proc.stderr
    for name in ("ca", "router", "coordinator", "agent", "intruder"):
        assert (out / f"{name}.crt").is_file()
        assert (out / f"{name}.key").stat().st_mode & 0o077 == 0, "keys must be private"
    again = _run(["sh", str(DEPLOY / "gen-certs.sh"), str(out)], env=env)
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
    from common.wire.session import free_port
    port = free_port()
    router = zenoh.open(local_config("router-tls-acl.json5", certs, "router",
                                     listen=[f"tls/127.0.0.1:{port}"]))
    sessions = [router]
    try:
        def client(identity: str) -> zenoh.Session:
            s = zenoh.open(local_config("client-tls.json5", certs, identity,
                                        connect=[f"tls/localhost:{port}"]))
            sessions.append(s)
            return s

        agent, coordinator, intruder = client("agent"), client("coordinator"), client("intruder")
        got: list[tuple[str, str, bytes]] = []   # (receiver, key, payload)
        for who, session in (("agent", agent), ("intruder", intruder)):
            for key in ("mapp/demo/x", "other/x"):
                session.declare_subscriber(key, lambda s, who=who: got.append(
                    (who, str(s.key_expr), s.payload.to_bytes())))
        deadline = time.monotonic() + 10
        while ("agent", "mapp/demo/x", b"run") not in got and time.monotonic() < deadline:
            coordinator.put("other/x", b"other")    # outside the run's key space: denied
            coordinator.put("mapp/demo/x", b"run")  # the run's key space: allowed
            time.sleep(0.05)
        intruder.put("mapp/demo/x", b"intruder")    # certificate not in the ACL: denied
        time.sleep(0.3)
        remote = [g for g in got if not (g[0] == "intruder" and g[2] == b"intruder")]  # not local
        assert ("agent", "mapp/demo/x", b"run") in remote, "a run certificate must reach mapp/demo/**"
        assert all(key == "mapp/demo/x" for _, key, _ in remote), f"ACL leaked: {remote}"
        assert all(who == "agent" for who, _, _ in remote), f"a CN outside the ACL got data: {remote}"
        assert all(p == b"run" for _, _, p in remote), f"a CN outside the ACL sent data: {remote}"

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


# --- (c) Dockerfile -------------------------------------------------------------------------------
def dockerfile() -> list[tuple[str, str]]:
    text = (DEPLOY / "Dockerfile").read_text().replace("\\\n", " ")
    out = []
    for line in text.splitlines():
        line = line.strip()
        if line and not line.startswith("#"):
            word, _, rest = line.partition(" ")
            out.append((word.upper(), rest.strip()))
    return out


def test_dockerfile_installs_the_checkout_as_a_non_root_user():
    instructions = dockerfile()
    assert instructions[0] == ("FROM", "python:3.11-slim")
    users = [arg for word, arg in instructions if word == "USER"]
    assert users and users[-1].split(":")[0] not in ("root", "0"), "must run as a non-root user"
    assert users[-1] == "mapp"
    copied: list[str] = []
    for word, arg in instructions:
        assert word != "ADD", "ADD may download at build time; use COPY"
        if word == "COPY":
            *sources, _dest = shlex.split(arg)
            assert not any(s.startswith("--from") for s in sources)
            copied += sources
        if word == "RUN":
            assert not re.search(r"\b(curl|wget|git clone|apt-get)\b", arg), \
                f"only pip may download at build time: {arg}"
    for source in copied:
        matches = list(ROOT.glob(source))
        assert matches or "*" in source, f"COPY {source}: not in the checkout"
    packages = {p.split(".")[0] for p in pyproject()["tool"]["setuptools"]["packages"]}
    assert packages <= set(copied), f"the image must contain every package: {packages}"
    assert "pyproject.toml" in copied
    pip = [arg for word, arg in instructions if word == "RUN" and "pip install" in arg]
    assert pip, "the project must be pip-installed"
    assert not re.search(r"pip install[^&]*\s-e\s", pip[0]), "install the checkout, not editable"
    assert '"eclipse-zenoh==${ZENOH_VERSION}"' in pip[0], "pin zenoh to the router's version"
    assert ("ARG", f"ZENOH_VERSION={zenoh_version()}") in instructions, \
        "the image's zenoh must be the version the router image is pinned to"
    cmd = [arg for word, arg in instructions if word == "CMD"][-1]
    assert json.loads(cmd) == ["mapp-agent"] and "mapp-agent" in console_scripts()


def test_dockerfile_compiles_the_evaluator_at_build_time_for_the_runtime_user():
    instructions = dockerfile()
    env = " ".join(arg for word, arg in instructions if word == "ENV")
    cache = re.search(r"NUMBA_CACHE_DIR=(\S+)", env)
    assert cache, "the image must name numba's cache folder (site-packages is root's)"
    words = [word for word, _ in instructions]
    warm = [i for i, (word, arg) in enumerate(instructions)
            if word == "RUN" and "common.planner.kernels --warm" in arg]
    assert warm, "the image must compile the evaluator at build time"
    last_user = max(i for i, word in enumerate(words) if word == "USER")
    assert last_user < warm[0], "compile as the user that runs the image (it owns the cache)"
    assert any(word == "RUN" and "chown mapp" in arg and "NUMBA_CACHE_DIR" in arg
               for word, arg in instructions[:last_user])


def test_gen_certs_script_is_posix_sh():
    script = DEPLOY / "gen-certs.sh"
    assert script.read_text().startswith("#!/bin/sh")
    assert os.access(script, os.X_OK)
    assert _run(["sh", "-n", str(script)]).returncode == 0


if __name__ == "__main__":
    sys.exit(pytest.main([__file__, "-v"]))
