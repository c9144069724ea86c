"""deploy/'s compose files hang together: services, images, commands, mounted zenoh configs,
TLS secrets, and the commands the docs show.

No Docker engine is needed: the compose files are resolved with `docker compose config`
(Compose v2) or Debian's `docker-compose config` (v1.29), whose `config` command only parses;
without either the compose checks skip (CI installs the `docker-compose` package).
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
from concurrent.futures import ThreadPoolExecutor
from functools import lru_cache
from pathlib import Path

import pytest
import zenoh

from helpers import DEPLOY, ROOT, ZENOH_DIR, console_scripts, run_command, zenoh_version

OUR_SERVICES = ("coordinator", "agent", "tracker", "service")
ROLE_COMMAND = {"coordinator": "mapp-coordinator", "agent": "mapp-agent", "tracker": "mapp-tracker",
                "service": "mapp"}
COMPOSE_SETS = {
    "compose": ["docker-compose.yml"],
    "compose+tls": ["docker-compose.yml", "docker-compose.tls.yml"],
    "compose+ports": ["docker-compose.yml", "docker-compose.ports.yml"],
    "compose+host": ["docker-compose.yml", "docker-compose.host.yml"],
    "compose+host+tls": ["docker-compose.yml", "docker-compose.host.yml", "docker-compose.tls.yml"],
    "stack": ["docker-stack.yml"],
    "stack+tls": ["docker-stack.yml", "docker-compose.tls.yml"],
}
TLS_SETS = ("compose+tls", "compose+host+tls", "stack+tls")


# --- resolving compose files -------------------------------------------------------------------
@lru_cache(maxsize=None)
def compose_command() -> tuple[str, ...] | None:
    if shutil.which("docker"):
        try:
            if run_command(["docker", "compose", "version"]).returncode == 0:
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
        proc = run_command(interp + ["-c", "import json,sys,yaml; "
                                           "json.dump(yaml.safe_load(sys.stdin), sys.stdout)"],
                           input=text)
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
        proc = run_command([*compose, *files, "config", "--format", "json"], env=env, cwd=DEPLOY)
        if proc.returncode:
            return None, f"{name}: docker compose config failed:\n{proc.stderr}"
        return json.loads(proc.stdout), None
    proc = run_command([*compose, *files, "config"], env=env, cwd=DEPLOY)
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
        if svc == "service":
            assert argv[1] == "serve" and "--state" in argv
        env = env_of(conf)
        assert env.get("MAPP_RUN_ID") == "demo"
        assert env.get("MAPP_SERVICE") == ""      # one run, unless MAPP_SERVICE is set
        assert env.get("MAPP_ZENOH_CONNECT", "").split("/")[0] in ("tcp", "tls")
        if name.startswith("stack"):
            assert "build" not in conf and conf["image"] == "registry.example.org/mapp:test"
    if name.startswith("compose"):   # the image is built once, from the checkout
        builders = [svc for svc in OUR_SERVICES if "build" in services[svc]]
        assert builders == ["agent"], f"{name}: the image is built by {builders}"
        build = services["agent"]["build"]
        context = Path(build["context"] if isinstance(build, dict) else build)
        assert context.resolve() == ROOT
        assert (context / build.get("dockerfile", "Dockerfile")).resolve() == DEPLOY / "Dockerfile"
        assert len({services[svc]["image"] for svc in OUR_SERVICES}) == 1
    for svc in services:
        assert "container_name" not in services[svc], "scaled services cannot have fixed names"
    for svc in ("agent", "tracker"):
        for port in services[svc].get("ports") or []:
            raise AssertionError(f"{name}/{svc} publishes {port}: it could not be scaled")
    published = services["router"].get("ports") or []
    assert bool(published) == (name == "compose+ports"), \
        f"{name}: only docker-compose.ports.yml publishes ports (host networking has none)"
    host = "host" in name
    assert all((services[svc].get("network_mode") == "host") == host for svc in services)
    if host:
        assert all(env_of(services[svc])["MAPP_ZENOH_CONNECT"] in
                   ("tcp/127.0.0.1:7447", "tls/router:7443") for svc in OUR_SERVICES)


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


if __name__ == "__main__":
    sys.exit(pytest.main([__file__, "-v"]))
