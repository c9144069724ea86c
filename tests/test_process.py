"""Reported peak memory is the process's own, not inherited from whoever started it."""
import subprocess
import sys

import numpy as np
import pytest

from common.process import peak_rss_mb


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="VmHWM is Linux's")
def test_peak_rss_of_a_child_is_not_its_parents():
    ballast = np.ones(30_000_000)  # this process now peaks above 230 MB
    assert peak_rss_mb() > 200
    code = "from common.process import peak_rss_mb; print(peak_rss_mb())"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, timeout=60)
    assert float(out.stdout) < 100, out.stdout  # an interpreter with numpy: tens of MB
    del ballast
