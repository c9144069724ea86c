"""The tracking margins: tube radius, safe disturbance, gain and speed for a margin, and the
refusal that says what is safe (common.tracking.margins, paper section III-C)."""
from __future__ import annotations

import math
import sys
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run without installing the package

from common.tracking.defaults import DEFAULT_KF  # noqa: E402
from common.tracking.margins import (  # noqa: E402
    check_margin, gain_for_margin, max_safe_disturbance, min_speed_for_margin, r_control)
from helpers import RADIUS, RHO, V  # noqa: E402


def test_r_control_formula_and_paper_numbers():
    assert r_control(5.0, 0.05, 0.1) == pytest.approx(0.2 * math.tan(math.pi / 4))
    assert math.isinf(r_control(10.0, 0.1, 0.1)) and math.isinf(r_control(10.0, 0.2, 0.1))
    assert r_control(10.0, 0.0, 0.1) == 0.0
    du = max_safe_disturbance(DEFAULT_KF, V, RADIUS, RHO)
    assert du == pytest.approx(0.0308, abs=1e-4)          # 31 % of v with k_f = 10/m
    assert RADIUS + r_control(DEFAULT_KF, du, V) == pytest.approx(RHO)
    assert max_safe_disturbance(5.0, V, RADIUS, RHO) == pytest.approx(0.01634, abs=1e-4)
    assert max_safe_disturbance(10.0, V, 0.2, 0.1) == 0.0


@given(k=st.floats(0.5, 50), v=st.floats(0.02, 0.5), radius=st.floats(0.01, 0.2),
       margin=st.floats(1e-3, 0.3))
def test_margin_helpers_are_consistent(k, v, radius, margin):
    rho = radius + margin
    du = max_safe_disturbance(k, v, radius, rho)
    assert 0 < du < v
    assert radius + r_control(k, du, v) == pytest.approx(rho, rel=1e-9)
    assert check_margin(k, du * (1 - 1e-9), v, radius, rho) is None
    assert check_margin(k, min(du * 1.01, v), v, radius, rho) is not None
    assert r_control(gain_for_margin(du, v, radius, rho), du, v) == pytest.approx(margin, rel=1e-9)
    assert min_speed_for_margin(k, du, radius, rho) == pytest.approx(v, rel=1e-9)


def test_check_margin_refuses_and_says_what_is_safe():
    assert check_margin(10.0, 0.02, V, RADIUS, RHO, robot="blue") is None
    msg = check_margin(10.0, 0.05, V, RADIUS, 0.08, robot="blue")
    assert msg is not None
    safe = max_safe_disturbance(10.0, V, RADIUS, 0.08)
    need = RADIUS + r_control(10.0, 0.05, V)
    for part in ("'blue'", "0.08", f"{need:.4f}", "0.05"):
        assert part in msg, (part, msg)
    said = float(msg.split("up to Du=")[1].split()[0])     # the Du the message calls safe
    assert said == pytest.approx(safe, abs=1e-5) and said <= safe
    assert check_margin(10.0, said, V, RADIUS, 0.08) is None
    k_said = float(msg.split("k_f >= ")[1].split("/m")[0])
    assert check_margin(k_said, 0.05, V, RADIUS, 0.08) is None
    # Du >= v: no tube at all
    assert "no tube" in check_margin(10.0, 0.1, V, RADIUS, RHO)
    # conservative variant covering the body-centre offset d
    assert check_margin(10.0, 0.030, V, RADIUS, RHO) is None
    assert check_margin(10.0, 0.030, V, RADIUS, RHO, lookahead=0.02) is not None
    # body larger than the safety radius: nothing is safe
    assert "no disturbance is safe" in check_margin(10.0, 0.01, V, 0.12, RHO)
