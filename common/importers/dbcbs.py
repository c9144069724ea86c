"""db-CBS instances (IMRCLab/db-CBS, example/*.yaml) as scenarios.

An instance is ``environment: {min: [x, y], max: [x, y], obstacles: [{type: box, center,
size}]}`` and ``robots: [{type, start: [x, y, theta], goal: [x, y, theta]}]``. Only the
first-order unicycles map onto this planner's robots; every other type is refused, naming the
robot and its type. db-CBS's first-order unicycles (|v| <= 0.5 m/s, |omega| <= 0.5 rad/s) may
stop, turn on the spot and drive backwards, so they become `model = "diff-drive"` robots with
`reverse = true` and their own limits (v_max = v_reverse_max = 0.5 m/s, omega_max = 0.5 rad/s;
common.world.motion): the planner may turn them on the spot at their start and goal and
drive a path backwards, with a disk body.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from common.importers import ImportFormatError
from common.importers.yaml_in import _kind, items, numbers, read_yaml, require
from common.world.document import shown


@dataclass(frozen=True)
class RobotType:
    """How a db-CBS robot type becomes robot parameters here, and why."""

    radius: float
    v_max: float
    omega_max: float
    body: str   # what db-CBS says the body is, for the output's comments


# dynobench's models/<type>.yaml: |v| <= 0.5 m/s, |omega| <= 0.5 rad/s for both.
TYPES = {
    # A 0.5 x 0.25 m box that turns on the spot: the disk that contains it at every heading
    # is the circumscribed one, half the diagonal.
    "unicycle_first_order_0": RobotType(radius=0.5 * math.hypot(0.5, 0.25), v_max=0.5,
                                        omega_max=0.5, body="box 0.5 x 0.25 m"),
    "unicycle_first_order_0_sphere": RobotType(radius=0.4, v_max=0.5, omega_max=0.5,
                                               body="disk of radius 0.4 m"),
}

# Metres kept beyond the body in the planner's checks: the tracker needs 0.02 m of look-ahead,
# v x 0.09 s of shared-clock lag (0.045 m at 0.5 m/s) and room for its disturbance tube.
DEFAULT_MARGIN = 0.1
# Where an instance's poses leave less room than that (db-CBS places robots a few centimetres
# from boxes and from each other), the default margin shrinks to what they leave, 1 mm kept,
# but never below the tracker's look-ahead: below that the instance is refused, naming the pose.
MIN_MARGIN = 0.02
_ROOM_SLACK = 0.001
# The planner drives each robot's path at one constant speed in [v_min, v_max] (backwards at
# most v_reverse_max), turning on the spot only at its start and goal; db-CBS's unicycles may
# also stop and change speed anywhere (v in [-0.5, 0.5]). A tenth of v_max keeps the curvature
# bound omega_max / v usable at the slowest speed the planner may choose.
V_MIN_FRACTION = 0.1
# db-CBS's first-order unicycles turn on the spot and reverse (v in [-v_max, v_max]): the
# diff-drive model with reverse, at the same limit backwards (v_reverse_max = v_max).
MODEL = "diff-drive"


def import_dbcbs(path: str | Path, *, margin: float | None = None):
    """The scenario document of a db-CBS instance and the assumptions made (comment lines).
    `margin` None: DEFAULT_MARGIN, or less where the instance's poses leave less room."""
    path = Path(path)
    file = str(path)
    data = read_yaml(path)
    env = require(file, "", data, "environment")
    low = numbers(file, "environment.min", require(file, "environment", env, "min"), (2,))
    high = numbers(file, "environment.max", require(file, "environment", env, "max"), (2,))
    for k, axis in enumerate("xy"):
        if not low[k] < high[k]:
            raise ImportFormatError(file, f"environment.min[{k}]",
                                    f"must be < environment.max[{k}] ({low[k]!r} >= {high[k]!r})")
    obstacles = [_box(file, f"environment.obstacles[{i}]", ob)
                 for i, ob in enumerate(items(file, "environment.obstacles", env.get("obstacles")))]

    robots, used = _robots(file, data)
    radius_of = {k: TYPES[kind].radius for kind, ks in used.items() for k in ks}
    reduced = None
    if margin is None:
        margin = DEFAULT_MARGIN
        room, why = _room(robots, radius_of, obstacles, low, high)
        fitted = math.floor((room - _ROOM_SLACK) * 1000.0 + 1e-6) / 1000.0   # whole mm
        if MIN_MARGIN <= fitted < DEFAULT_MARGIN:
            margin, reduced = fitted, why

    def params(t: RobotType) -> dict:
        radius = math.ceil(t.radius * 1e6) / 1e6   # rounded up: the disk still contains the box
        return {"radius": radius, "safety_radius": round(radius + margin, 6),
                "omega_max": t.omega_max, "v_pref": t.v_max,
                "v_min": V_MIN_FRACTION * t.v_max, "v_max": t.v_max,
                "model": MODEL, "reverse": True, "v_reverse_max": t.v_max}

    kinds = list(used)
    defaults = params(TYPES[kinds[0]])
    for kind in kinds[1:]:   # a mixed team: the other types' parameters on their robots
        own = {k: v for k, v in params(TYPES[kind]).items() if defaults.get(k) != v}
        for k in used[kind]:
            robots[k].update(own)
    doc = {
        "name": path.stem,
        "workspace": {"xmin": low[0], "ymin": low[1], "xmax": high[0], "ymax": high[1]},
        "robot_defaults": defaults,
        "obstacles": obstacles,
        "robots": robots,
    }
    header = [f"Imported from the db-CBS instance {path.name} by `mapp import dbcbs`.",
              "Robots r0, r1, ... are the instance's robots in order."]
    for kind in kinds:
        t = TYPES[kind]
        header.append(
            f"{kind} ({', '.join(f'r{k}' for k in used[kind])}): {t.body}, |v| <= {t.v_max:g} m/s, "
            f"|omega| <= {t.omega_max:g} rad/s. Assumed here: body radius {t.radius:.6g} m"
            + (" (the circumscribed disk of the box)" if "box" in t.body else "")
            + f", safety radius = body + {margin:g} m, model = {MODEL} with reverse (it turns "
            f"on the spot at its start and goal and may drive its path backwards at up to "
            f"v_reverse_max = {t.v_max:g} m/s), v_min = {V_MIN_FRACTION * t.v_max:g} m/s "
            f"(this planner drives each path at a constant speed; db-CBS may also stop and "
            f"change speed on the way), v_pref = v_max (db-CBS minimises time).")
    if reduced is not None:
        header.append(f"The safety margin is {margin:g} m, not the default {DEFAULT_MARGIN:g} m: "
                      f"{reduced} (--margin sets it; the trackers' tube is narrower with it).")
    return doc, header


def _room(robots: list[dict], radius_of: dict[int, float], obstacles: list[dict], low, high
          ) -> tuple[float, str]:
    """The largest margin the instance's poses allow (each pose's distance to the boxes and the
    walls less its body, half of each pair of starts' or goals' distance less their bodies),
    and what sets it."""
    best, why = math.inf, ""
    for k, r in enumerate(robots):
        for end in ("start", "goal"):
            x, y = r[end][:2]
            gaps = [(x - low[0], "the wall xmin"), (high[0] - x, "the wall xmax"),
                    (y - low[1], "the wall ymin"), (high[1] - y, "the wall ymax")]
            for j, ob in enumerate(obstacles):
                (x0, y0), _, (x1, y1), _ = ob["polygon"]
                dx, dy = max(x0 - x, 0.0, x - x1), max(y0 - y, 0.0, y - y1)
                gaps.append((math.hypot(dx, dy), f"obstacles[{j}]"))
            gap, what = min(gaps)
            if gap - radius_of[k] < best:
                best = gap - radius_of[k]
                why = f"r{k}'s {end} lies {best:.3f} m beyond its body from {what}"
            for m in range(k + 1, len(robots)):
                d = math.hypot(robots[m][end][0] - x, robots[m][end][1] - y)
                room = 0.5 * (d - radius_of[k] - radius_of[m])
                if room < best:
                    best = room
                    why = (f"the {end}s of r{k} and r{m} leave {room:.3f} m each beyond their "
                           "bodies")
    return best, why



def _robots(file: str, data) -> tuple[list[dict], dict[str, list[int]]]:
    """The instance's robots (id, start, goal) and which robots each robot type has."""
    robots, used = [], {}
    entries = items(file, "robots", require(file, "", data, "robots"))
    if not entries:
        raise ImportFormatError(file, "robots", "lists no robot")
    for i, entry in enumerate(entries):
        where = f"robots[{i}]"
        kind = require(file, where, entry, "type")
        if not isinstance(kind, str):
            raise ImportFormatError(file, f"{where}.type", f"must be a robot type's name, got "
                                                           f"{_kind(kind)}")
        if kind not in TYPES:
            raise ImportFormatError(
                file, f"{where}.type",
                f"robot type {kind!r} cannot be planned here: only first-order unicycles map onto "
                f"this planner's robots (known: {', '.join(TYPES)})")
        start = numbers(file, f"{where}.start", require(file, where, entry, "start"), (3,))
        goal = numbers(file, f"{where}.goal", require(file, where, entry, "goal"), (3,))
        robots.append({"id": f"r{i}", "start": start, "goal": goal})
        used.setdefault(kind, []).append(len(robots) - 1)
    return robots, used


def _box(file: str, field: str, ob) -> dict:
    kind = require(file, field, ob, "type")
    if kind != "box":
        raise ImportFormatError(file, f"{field}.type", f"obstacle type {shown(kind)} is not "
                                                       "supported (only 'box')")
    cx, cy = numbers(file, f"{field}.center", require(file, field, ob, "center"), (2,))
    w, h = numbers(file, f"{field}.size", require(file, field, ob, "size"), (2,))
    if not (w > 0 and h > 0):
        raise ImportFormatError(file, f"{field}.size", f"must be positive, got {[w, h]!r}")
    x0, x1, y0, y1 = cx - w / 2, cx + w / 2, cy - h / 2, cy + h / 2
    return {"polygon": [[x0, y0], [x1, y0], [x1, y1], [x0, y1]]}
