"""Suite-wide set-up."""
import importlib
import os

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
    real = pytest.importorskip

    def importorskip(modname, *args, **kwargs):
        # a part of an extra that does not import is a broken install, not a reason to skip
        if modname.split(".")[0] in TEST_EXTRAS:
            return importlib.import_module(modname)
        return real(modname, *args, **kwargs)

    pytest.importorskip = importorskip


@pytest.fixture(scope="session", autouse=True)
def compiled_evaluator():
    """Compile the evaluator into numba's cache once, before any test starts agent processes:
    on a fresh clone, agents started by a test would otherwise each compile it at once."""
    from common.planner.warmup import warm
    warm()
