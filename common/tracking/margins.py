"""Safety margins of the tracking tube: r_control and what a safety radius allows.

A point following the field (common.tracking.field) under a disturbance ``|du| <= Du < v``
stays in the tube ``D <= r_control = (1/k_f) tan((pi/2) Du / v)``; the planner's safety radius
must cover ``body radius + r_control`` (plus the look-ahead and the clock's lag: check_margin).
"""
from __future__ import annotations

import math

_TWO_OVER_PI = 2.0 / math.pi


def r_control(k_f: float, du: float, v: float) -> float:
    """Tube radius ``(1/k_f) tan((pi/2) du / v)``; ``inf`` if ``du >= v`` (no tube exists)."""
    if k_f <= 0 or v <= 0:
        raise ValueError(f"k_f and v must be positive (k_f={k_f}, v={v})")
    du = abs(du)
    if du >= v:
        return math.inf
    return math.tan(0.5 * math.pi * du / v) / k_f


def max_safe_disturbance(k_f: float, v: float, radius: float, safety_radius: float) -> float:
    """Largest ``Du`` with ``radius + r_control(k_f, Du, v) <= safety_radius`` (0 if none)."""
    if k_f <= 0 or v <= 0:
        raise ValueError(f"k_f and v must be positive (k_f={k_f}, v={v})")
    margin = safety_radius - radius
    if margin <= 0:
        return 0.0
    return _TWO_OVER_PI * v * math.atan(k_f * margin)


def gain_for_margin(du: float, v: float, radius: float, safety_radius: float) -> float:
    """Smallest gain ``k_f`` with ``radius + r_control(k_f, du, v) <= safety_radius``."""
    margin = safety_radius - radius
    if abs(du) >= v or margin <= 0:
        return math.inf
    return math.tan(0.5 * math.pi * abs(du) / v) / margin


def min_speed_for_margin(k_f: float, du: float, radius: float, safety_radius: float) -> float:
    """Slowest speed ``v`` with ``radius + r_control(k_f, du, v) <= safety_radius``."""
    margin = safety_radius - radius
    if margin <= 0:
        return math.inf
    return 0.5 * math.pi * abs(du) / math.atan(k_f * margin)


def ramp_allowance(du: float, v: float, a_max: float) -> float:
    """How much farther from its path than r_control the reference point may be pushed while
    its robot ramps (a_max): ``2 Du v / a_max``.

    At a speed scale u < v the tube is wider than r_control(v) (r_control(u) -> inf as u -> Du),
    but the distance D grows no faster than Du whatever u is (``D' <= -u G(D) + Du``). A ramp
    from v to rest or back lasts v / a_max, so one stop and one restart (the clock holding the
    robot once) add at most 2 Du v / a_max; from rest at the start the departure ramp adds at
    most half of it, the arrival ramp at most half of it. Repeated holds before the tube
    recovers could add more: that is measured (every run's body_within_bound), not assumed."""
    return 2.0 * abs(du) * v / a_max


def turn_allowance(du: float, start_turn_s: float = 0.0, goal_turn_s: float = 0.0) -> float:
    """What a diff-drive robot's turns on the spot add to its margin: ``Du (2 T_start + T_goal)``.

    While it turns (v = 0) its wheels move, so the disturbance acts and nothing steers the body
    back: it drifts by at most Du T from where it stood (|du| <= Du, and v = 0 adds nothing).
    The start turn's drift counts twice: the body leaves its start up to Du T_start off it
    (the tube then starts that much wider: D' <= -v G(D) + Du < 0 outside r_control, so D never
    exceeds max(D_0, r_control)), and its progress may be up to Du T_start ahead of the clock
    along the path when the drive begins. The goal turn's drift is from where the robot parked.
    docs/tracking.md gives the argument."""
    return abs(du) * (2.0 * start_turn_s + goal_turn_s)


def check_margin(k_f: float, du: float, v: float, radius: float, safety_radius: float,
                 robot: str = "robot", lookahead: float = 0.0, lag: float = 0.0,
                 ramp: float = 0.0, safe_du: float | None = None,
                 turn: float = 0.0) -> str | None:
    """None if ``radius + lookahead + lag + ramp + turn + r_control(k_f, du, v) <=
    safety_radius``, else a message.

    ``lookahead = 0`` is the paper's margin (the reference point is what the theory bounds);
    pass the look-ahead ``d`` to also cover the body centre being up to ``d`` from that point,
    and ``lag`` (m) for how far along its path a robot may be from the common plan time
    (common.tracking.clock), ``ramp`` (m) for the drift while ramping (ramp_allowance), and
    ``turn`` (m) for the drift while turning on the spot (turn_allowance);
    ``safe_du`` is the largest Du that fits when lag and ramp depend on Du (default: computed
    with them fixed).
    """
    body = radius + lookahead + lag + ramp + turn
    rc = r_control(k_f, du, v)
    needed = body + rc
    if needed <= safety_radius + 1e-12:
        return None
    if safe_du is None:
        safe_du = max_safe_disturbance(k_f, v, body, safety_radius)
    what = (f"radius {radius:g}" + (f" + look-ahead {lookahead:g}" if lookahead else "")
            + (f" + clock lag {lag:.4f}" if lag else "")
            + (f" + ramps {ramp:.4f}" if ramp else "")
            + (f" + turns {turn:.4f}" if turn else ""))
    rc_txt = "inf (Du >= v: no tube exists)" if math.isinf(rc) else f"{rc:.4f}"
    msg = (f"robot {robot!r}: safety radius {safety_radius:g} m is too small for the tracking "
           f"tube: needs {what} + r_control {rc_txt} = "
           f"{needed:.4f} m (k_f={k_f:g}/m, Du={du:g} m/s, v={v:g} m/s), available "
           f"{safety_radius:g} m")
    if safe_du > 0:
        # rounded towards safety: the printed Du fits, the printed gain suffices
        msg += f"; a disturbance up to Du={math.floor(safe_du * 1e5) / 1e5:.5f} m/s would be safe"
        k_need = gain_for_margin(du, v, body, safety_radius)
        if math.isfinite(k_need) and not ramp and not turn:
            # with ramps or turns the gain is not the only term
            msg += f", or a gain k_f >= {math.ceil(k_need * 100) / 100:g}/m"
    else:
        msg += "; no disturbance is safe (safety radius does not exceed the body)"
    return msg
