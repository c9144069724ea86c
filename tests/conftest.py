"""Suite-wide set-up."""
import pytest


@pytest.fixture(scope="session", autouse=True)
def compiled_evaluator():
    """Compile the evaluator into numba's cache once, before any test starts agent processes:
    on a fresh clone, agents started by a test would otherwise each compile it at once."""
    from common.planner.warmup import warm
    warm()
