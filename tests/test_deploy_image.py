"""deploy/Dockerfile: the checkout pip-installed as a non-root user, zenoh pinned to the
router image's version, the evaluator compiled at build time for the runtime user."""
from __future__ import annotations

import json
import re
import shlex
import sys

import pytest

from helpers import DEPLOY, ROOT, console_scripts, pyproject, zenoh_version


def test_pyproject_lists_every_package():
    """An installed (not editable) copy, as in the image, has only the packages listed."""
    found = {str(init.parent.relative_to(ROOT)).replace("/", ".")
             for top in ("common", "coordinator", "agent_worker")
             for init in (ROOT / top).rglob("__init__.py")}
    assert set(pyproject()["tool"]["setuptools"]["packages"]) == found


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
            # besides pip, apt for libgomp1 alone, and only where the base image lacks it
            # (numba's OpenMP layer: an agent's threads; deploy/offline-base.sh brings it)
            guarded = arg.startswith("ldconfig -p | grep -q 'libgomp\\.so\\.1' || {")
            assert not re.search(r"\b(curl|wget|git clone)\b", arg), \
                f"only pip may download at build time: {arg}"
            assert guarded or "apt-get" not in arg, f"only pip may download at build time: {arg}"
            if guarded:
                assert re.findall(r"apt-get install -y --no-install-recommends (\S+)", arg) == \
                    ["libgomp1"], arg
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
            if word == "RUN" and "common.planner.warmup" in arg]
    assert warm, "the image must compile the evaluator at build time"
    last_user = max(i for i, word in enumerate(words) if word == "USER")
    assert last_user < warm[0], "compile as the user that runs the image (it owns the cache)"
    assert any(word == "RUN" and "chown mapp" in arg and "NUMBA_CACHE_DIR" in arg
               for word, arg in instructions[:last_user])


if __name__ == "__main__":
    sys.exit(pytest.main([__file__, "-v"]))


def test_the_image_has_numbas_openmp_layer_for_an_agents_threads():
    """An agent under the ring evaluates its population on threads only with a thread-safe
    numba layer (common/planner/threads.py): the build fails without one, and the offline base
    image brings the library it loads."""
    runs = [arg for word, arg in dockerfile() if word == "RUN"]
    assert any("threads.layer() is None" in arg and "SystemExit" in arg for arg in runs)
    include = re.search(r"--include=(\S+)", (DEPLOY / "offline-base.sh").read_text())
    assert include and "libgomp1" in include.group(1).split(",")
