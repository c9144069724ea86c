"""Suite-wide set-up."""
import importlib
import os
import shutil
from pathlib import Path

import pytest

# The `test` extra of pyproject.toml, installed by the README's test command: under CI
# (MAPP_CI, set by .ci/run, or CI) a test may not skip for want of one of them.
TEST_EXTRAS = ("hypothesis", "pymoo", "rosbags")


def _under_ci() -> bool:
    return bool(os.environ.get("MAPP_CI") or os.environ.get("CI"))


def pytest_configure(config):
    if not _under_ci():
        return
    missing = []
    for name in TEST_EXTRAS:
        try:
            importlib.import_module(name)
        except ImportError as exc:
            missing.append(f"{name} ({exc})")
    if missing:
        raise pytest.UsageError("CI: test extras missing, install '.[test]': " + ", ".join(missing))
    # CI decides whether a submission lands: there the property tests draw the same examples
    # every run (a run on a developer's machine keeps drawing new ones, and keeps what fails
    # as an @example)
    from hypothesis import settings
    settings.register_profile("ci", derandomize=True)
    settings.load_profile("ci")
    real = pytest.importorskip

    def importorskip(modname, *args, **kwargs):
        # a part of an extra that does not import is a broken install, not a reason to skip
        if modname.split(".")[0] in TEST_EXTRAS:
            return importlib.import_module(modname)
        return real(modname, *args, **kwargs)

    pytest.importorskip = importorskip


def cold_warm_up_copy(tmp_path_factory) -> Path:
    """Where the session keeps a copy of numba's cache made right after its warm-up, when that
    warm-up found the cache cold (a fresh clone, CI): exactly what warm() compiles, before any
    test added to it. tests/test_compiled.py checks that an agent needs nothing more, without
    compiling it all again. Under pytest-xdist, in the folder its workers' basetemps share."""
    session = tmp_path_factory.getbasetemp()
    if os.environ.get("PYTEST_XDIST_WORKER"):
        session = session.parent
    return session / "cold-warm-up-cache"


@pytest.fixture(scope="session", autouse=True)
def compiled_evaluator(tmp_path_factory):
    """Compile the evaluator into numba's cache once, before any test starts agent processes:
    on a fresh clone, agents started by a test would otherwise each compile it at once. Under
    pytest-xdist one worker compiles while the others wait on a lock, then load."""
    import fcntl

    from common.planner.warmup import warm
    copy = cold_warm_up_copy(tmp_path_factory)
    with open(copy.with_name("warm-up.lock"), "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if warm():
            shutil.copytree(os.environ["NUMBA_CACHE_DIR"], copy)
