"""The diff-drive family: robots that turn on the spot (`model = "diff-drive"`, some with
`reverse`) in tight spots, each instance certified solvable under its model.

    python -m benchmarks.diff_drive_family [--quick] [--out DIR]    # the TOML files + manifest
    python -m benchmarks --only diff_drive                          # plan and judge them

Layouts (instance k of layout L is drawn from numpy's default_rng([LAYOUT_SEED[L], k, attempt])):

* facing-walls: a room with a few boxes; every start (teams of 6-8: half of them) faces the
  nearest wall or box 2-5 cm beyond the safety radius, its goal lying along that wall, and
  every goal faces one a turning disk and 0.5-3 cm away;
* alcoves: a corridor with dead-end niches on both sides, each a turning disk and 1-3 cm
  wide; every robot starts parked in a niche facing its back wall (a turning disk and 0.5-3 cm
  from it: 4-11 cm beyond rho) and ends parked, facing inwards, in another;
* corridor-swap: a corridor one turning disk (and a little) wide with one passing bay; the
  robots start at both ends facing their own end (the first of each a turning disk and 0.5-3
  cm from its end wall), and swap ends, arriving facing the far end;
* window: a room split by a wall with one gap a little wider than a turning disk (db-CBS's
  "window" instances); the robots cross it, half of the poses facing a wall closely.

Robots: TurtleBot3-like (radius 0.105 m, rho 0.17 m, v 0.1-0.22 m/s, omega_max 2.84 rad/s,
backwards at most 0.15 m/s) or the paper's robot (rho 0.1075 m, v 0.05-0.1 m/s, omega_max
0.8 rad/s), both `model = "diff-drive"`, each with `reverse = true` or not at random.

An instance is kept when it loads (`scenario_from_dict`), `mapp run` would not refuse it
(`check_plannable`) and `certify` accepts its planning scenario
(`ProblemDefinition.of(scenario).planning`: the forward unicycles the search plans on the
curves' headings, each turning on the spot at its start first); a draw that fails is drawn
again from the next attempt number, and the record counts the rejections by reason.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from shapely.geometry import Point, box
from shapely.ops import nearest_points, unary_union

from common.planner.fallback.certificate import CLEARANCE_MARGIN, TURN_FACTOR

ROBOTS = {
    "turtlebot": {"radius": 0.105, "safety_radius": 0.17, "omega_max": 2.84,
                  "v_pref": 0.22, "v_min": 0.1, "v_max": 0.22, "model": "diff-drive"},
    "paper": {"radius": 0.055, "safety_radius": 0.1075, "omega_max": 0.8,
              "v_pref": 0.1, "v_min": 0.05, "v_max": 0.1, "model": "diff-drive"},
}
# a TurtleBot backs off slower than it drives (nav2's default limits); the paper's robot: v_max
REVERSE_MAX = {"turtlebot": 0.15, "paper": None}
LAYOUTS = ("facing-walls", "alcoves", "corridor-swap", "window")
LAYOUT_SEED = {name: 3000 + 100 * k for k, name in enumerate(LAYOUTS)}
MAX_ATTEMPTS = 200
# How far beyond what the certificate needs a pose facing a wall has it (m). A start: its
# planning robot turns on the spot to run along the wall, and the certificate's turning circle
# there needs 0.05 R + 1 cm beyond rho; a forward unicycle would need about R (3.5-6.3 cm) to
# curve away. A goal: the planning robot arrives on the goal's own heading (the way out,
# backwards in time, has room), so its turning circle needs the whole disk D in front.
FACING_GAP = (0.005, 0.03)
SPACING = 0.05 + 1e-3       # m beyond rho_i + rho_j between starts (goals): the certificate's


def _disk(kind: str) -> float:
    """The certificate's turning disk of a robot kind (about v_min / omega_max + rho)."""
    m = ROBOTS[kind]
    return TURN_FACTOR * m["v_min"] / m["omega_max"] + m["safety_radius"] + CLEARANCE_MARGIN


def _turn(kind: str) -> float:
    m = ROBOTS[kind]
    return TURN_FACTOR * m["v_min"] / m["omega_max"]


def _kinds(rng, team: str, n: int) -> list[str]:
    if team == "mixed":
        return [("turtlebot", "paper")[int(b)] for b in rng.integers(0, 2, n)]
    return [team] * n


def _pose(x, y, h) -> list[float]:
    h = (h + math.pi) % (2 * math.pi) - math.pi
    return [round(float(x), 4), round(float(y), 4), round(float(h), 5)]


def _rect(x0, y0, x1, y1) -> dict:
    return {"polygon": [[round(x0, 4), round(y0, 4)], [round(x1, 4), round(y0, 4)],
                        [round(x1, 4), round(y1, 4)], [round(x0, 4), round(y1, 4)]]}


def _room(x0, y0, x1, y1) -> dict:
    return {"xmin": round(x0, 4), "ymin": round(y0, 4), "xmax": round(x1, 4),
            "ymax": round(y1, 4)}


def _team(rng, kinds, starts, goals) -> list[dict]:
    robots = []
    for i, (kind, s, g) in enumerate(zip(kinds, starts, goals)):
        r = {"id": f"r{i + 1}", "start": _pose(*s), "goal": _pose(*g), **ROBOTS[kind]}
        if rng.random() < 0.5:
            r["reverse"] = True
            if REVERSE_MAX[kind] is not None:
                r["v_reverse_max"] = REVERSE_MAX[kind]
        robots.append(r)
    return robots


class _Walls:
    """Clearance to the walls and obstacles of a drawing, and the nearest such point."""

    def __init__(self, ws: dict, obstacles: list[dict]):
        from common.world.model import Workspace
        from common.world.obstacle_field import ObstacleField
        from shapely.geometry import Polygon
        self.field = ObstacleField(Workspace(**ws), tuple(tuple(map(tuple, o["polygon"]))
                                                           for o in obstacles))
        room = box(ws["xmin"], ws["ymin"], ws["xmax"], ws["ymax"])
        self.blocked = unary_union([room.exterior] + [Polygon(o["polygon"]) for o in obstacles])

    def clearance(self, p) -> float:
        return float(self.field.clearance(np.asarray(p, float)[None])[0])

    def facing(self, p) -> float:
        """The heading from p to the nearest wall or obstacle point."""
        q = nearest_points(Point(*p), self.blocked)[1]
        return math.atan2(q.y - p[1], q.x - p[0])


def _spaced(p, rho, placed) -> bool:
    return all(math.hypot(p[0] - q[0], p[1] - q[1]) >= rho + r + SPACING for q, r in placed)


def _gap(kind: str, end: str) -> tuple[float, float]:
    """How far beyond rho a pose of `kind` at `end` ("start", "goal") facing a wall has it."""
    rho = ROBOTS[kind]["safety_radius"]
    need = (TURN_FACTOR - 1.0) * _turn(kind) / TURN_FACTOR + CLEARANCE_MARGIN + 0.01 \
        if end == "start" else _disk(kind) - rho
    return need + FACING_GAP[0], need + FACING_GAP[1]


# A start facing a wall closely is certified only if its planning robot turns to run along the
# wall, which it does when its goal lies that way: such a start keeps its goal's bearing within
# this angle of the wall's direction.
ALONG_WALL = math.radians(35.0)


def _free_pose(rng, walls, region, kind, end, placed, *, facing: bool, along=None,
               tries: int = 4000):
    """A pose in `region` (x0, y0, x1, y1) spaced from `placed`: facing the nearest wall
    _gap(kind, end) beyond rho (a start with its goal `along` the wall), or (facing False)
    with a random heading and 5 cm beyond rho."""
    rho = ROBOTS[kind]["safety_radius"]
    lo, hi = _gap(kind, end)
    for _ in range(tries):
        p = rng.uniform(region[:2], region[2:])
        c = walls.clearance(p)
        if facing and not rho + lo <= c <= rho + hi:
            continue
        if not facing and c < rho + 0.05:
            continue
        if not _spaced(p, rho, placed):
            continue
        if facing and along is not None:
            bearing = math.atan2(along[1] - p[1], along[0] - p[0])
            off = abs(math.remainder(bearing - walls.facing(p), math.pi))  # 0: along the normal
            if off < math.pi / 2 - ALONG_WALL:
                continue
        h = walls.facing(p) + rng.uniform(-0.15, 0.15) if facing else rng.uniform(-math.pi,
                                                                                    math.pi)
        return (float(p[0]), float(p[1]), float(h))
    return None


# --------------------------------------------------------------------------- layouts
def facing_walls(rng, n: int, team: str, width: float, height: float, count: int,
                 facing: float = 1.0) -> dict:
    """A room with `count` boxes; every goal and (each with probability `facing`) start faces
    the nearest wall or box (_gap)."""
    kinds = _kinds(rng, team, n)
    ws = _room(-width / 2, -height / 2, width / 2, height / 2)
    placed_boxes = []
    for _ in range(500):
        if len(placed_boxes) >= count:
            break
        a, b = rng.uniform(0.2, 0.6, 2)
        cx = rng.uniform(ws["xmin"] + a, ws["xmax"] - a)
        cy = rng.uniform(ws["ymin"] + b, ws["ymax"] - b)
        shape = box(cx - a / 2, cy - b / 2, cx + a / 2, cy + b / 2)
        if any(shape.distance(o) < 0.6 for o in placed_boxes):
            continue
        placed_boxes.append(shape)
    obstacles = [_rect(*o.bounds) for o in placed_boxes]
    walls = _Walls(ws, obstacles)
    region = (ws["xmin"], ws["ymin"], ws["xmax"], ws["ymax"])
    starts, goals, s_placed, g_placed = [], [], [], []
    for kind in kinds:
        rho = ROBOTS[kind]["safety_radius"]
        for _ in range(50):
            g = _free_pose(rng, walls, region, kind, "goal", g_placed, facing=True)
            s = g and _free_pose(rng, walls, region, kind, "start", s_placed,
                                 facing=bool(rng.random() < facing), along=g)
            if s and g and math.hypot(s[0] - g[0], s[1] - g[1]) >= 0.4 * min(width, height):
                break
        else:
            return {}
        starts.append(s)
        goals.append(g)
        s_placed.append((s, rho))
        g_placed.append((g, rho))
    return {"workspace": ws, "obstacles": obstacles, "robots": _team(rng, kinds, starts, goals)}


def alcoves(rng, n: int, team: str) -> dict:
    """A corridor along x with n + 1 niches, alternating sides; robot i starts in niche i
    facing its back wall, and ends in another niche (a random arrangement), facing inwards."""
    kinds = _kinds(rng, team, n)
    d = max(_disk(k) for k in kinds)
    r = max(_turn(k) for k in kinds)
    rho = max(ROBOTS[k]["safety_radius"] for k in kinds)
    corridor = 2 * d + float(rng.uniform(0.1, 0.3))
    niche_w = 2 * (d + r) + float(rng.uniform(0.02, 0.06))   # a turning circle either side
    # a parked robot's distance from its back wall: a turning disk and a little (its way out
    # is out of the niche, across that wall: the certificate needs its turning circle there,
    # whichever way the robot faces)
    back = d + float(rng.uniform(*FACING_GAP))
    depth = back + float(rng.uniform(0.1, 0.25))
    niches = n + 1
    pitch = niche_w + float(rng.uniform(0.3, 0.6))
    length = niches * pitch / 2 + 2 * d + float(rng.uniform(0.6, 1.2))
    x0, x1 = -length / 2, length / 2
    y_lo, y_hi = -corridor / 2, corridor / 2
    ws = _room(x0, y_lo - depth, x1, y_hi + depth)
    centres = []                     # (x, side) of each niche, side +1 above the corridor
    for k in range(niches):
        side = 1 if k % 2 == 0 else -1
        centres.append((x0 + d + 0.3 + (k // 2) * pitch + (pitch / 2 if side < 0 else 0.0),
                        side))
    obstacles = []
    for side in (1, -1):
        openings = sorted((x - niche_w / 2, x + niche_w / 2) for x, s in centres if s == side)
        edges = [x0] + [v for o in openings for v in o] + [x1]
        for a, b in zip(edges[::2], edges[1::2]):
            if b - a > 1e-3:
                obstacles.append(_rect(a, y_hi, b, y_hi + depth) if side == 1
                                 else _rect(a, y_lo - depth, b, y_lo))

    def parked(k, jitter=0.01):
        x, side = centres[k]
        y = side * (corridor / 2 + depth - back)
        return (x + rng.uniform(-jitter, jitter), y, side * math.pi / 2 + rng.uniform(-0.1, 0.1))

    order = rng.permutation(niches)
    while any(order[i] == i for i in range(n)):
        order = rng.permutation(niches)
    starts = [parked(i) for i in range(n)]
    goals = [parked(int(order[i])) for i in range(n)]
    return {"workspace": ws, "obstacles": obstacles, "robots": _team(rng, kinds, starts, goals)}


def corridor_swap(rng, n: int, team: str) -> dict:
    """A corridor too narrow to pass in, one passing bay; the robots at both ends face their
    own end wall (the first of each end a few cm from it) and swap ends, order kept."""
    kinds = _kinds(rng, team, n)
    d = max(_disk(k) for k in kinds)
    r = max(_turn(k) for k in kinds)
    rho = max(ROBOTS[k]["safety_radius"] for k in kinds)
    corridor = 2 * (d + r) + float(rng.uniform(0.02, 0.1))   # a turning circle either side
    bay_w = 2 * (d + r) + float(rng.uniform(0.2, 0.4))
    bay_d = 2 * d + float(rng.uniform(0.05, 0.2))
    step = 2 * d + 0.05        # a queue of turning disks
    length = 2 * (n * step + 0.3) + bay_w + float(rng.uniform(0.5, 1.5))
    x0, x1 = -length / 2, length / 2
    y_lo, y_hi = -corridor / 2, corridor / 2
    c = float(rng.uniform(-0.2, 0.2))
    ws = _room(x0, y_lo, x1, y_hi + bay_d)
    obstacles = [_rect(x0, y_hi, c - bay_w / 2, y_hi + bay_d),
                 _rect(c + bay_w / 2, y_hi, x1, y_hi + bay_d)]
    # the first robot of each end faces its end wall a turning disk and a little away (its
    # way out is along the corridor, away from that wall: the certificate needs its turning
    # circle there); so does the last to arrive at each end
    left = [x0 + d + float(rng.uniform(*FACING_GAP)) + k * step for k in range(n)]
    right = [x1 - d - float(rng.uniform(*FACING_GAP)) - k * step for k in range(n)]
    left_goal = [x0 + d + float(rng.uniform(*FACING_GAP)) + k * step for k in range(n)]
    right_goal = [x1 - d - float(rng.uniform(*FACING_GAP)) - k * step for k in range(n)]
    m_left, m_right = (n + 1) // 2, n // 2
    starts, goals = [], []
    for i in range(n):
        y = float(rng.uniform(-0.02, 0.02))
        if i % 2 == 0:     # starts on the left facing the left end, ends on the right facing right
            starts.append((left[i // 2], y, math.pi + rng.uniform(-0.1, 0.1)))
            goals.append((right_goal[m_left - 1 - i // 2], y, rng.uniform(-0.1, 0.1)))
        else:
            starts.append((right[i // 2], y, rng.uniform(-0.1, 0.1)))
            goals.append((left_goal[m_right - 1 - i // 2], y, math.pi + rng.uniform(-0.1, 0.1)))
    return {"workspace": ws, "obstacles": obstacles, "robots": _team(rng, kinds, starts, goals)}


def window(rng, n: int, team: str) -> dict:
    """A room split at x = 0 by a wall with one gap; robots cross it (alternately from either
    side), half of their poses facing the nearest wall closely."""
    kinds = _kinds(rng, team, n)
    d = max(_disk(k) for k in kinds)
    width, height = float(rng.uniform(3.0, 4.0)), float(rng.uniform(2.2, 3.0))
    ws = _room(-width / 2, -height / 2, width / 2, height / 2)
    thick = float(rng.uniform(0.1, 0.2))
    gap = 2 * d + float(rng.uniform(0.05, 0.25))
    gy = float(rng.uniform(-height / 2 + gap / 2 + 0.3, height / 2 - gap / 2 - 0.3))
    obstacles = [_rect(-thick / 2, -height / 2, thick / 2, gy - gap / 2),
                 _rect(-thick / 2, gy + gap / 2, thick / 2, height / 2)]
    walls = _Walls(ws, obstacles)
    left = (ws["xmin"], ws["ymin"], -thick / 2, ws["ymax"])
    right = (thick / 2, ws["ymin"], ws["xmax"], ws["ymax"])
    starts, goals, s_placed, g_placed = [], [], [], []
    for i, kind in enumerate(kinds):
        rho = ROBOTS[kind]["safety_radius"]
        here, there = (left, right) if i % 2 == 0 else (right, left)
        g = _free_pose(rng, walls, there, kind, "goal", g_placed,
                       facing=bool(rng.random() < 0.5))
        s = g and _free_pose(rng, walls, here, kind, "start", s_placed,
                             facing=bool(rng.random() < 0.5), along=g)
        if s is None or g is None:
            return {}
        starts.append(s)
        goals.append(g)
        s_placed.append((s, rho))
        g_placed.append((g, rho))
    return {"workspace": ws, "obstacles": obstacles, "robots": _team(rng, kinds, starts, goals)}


DRAW = {"facing-walls": facing_walls, "alcoves": alcoves, "corridor-swap": corridor_swap,
        "window": window}


# --------------------------------------------------------------------------- instances
@dataclass(frozen=True)
class Instance:
    layout: str
    index: int
    params: dict

    @property
    def name(self) -> str:
        return f"dd-{self.layout}-{self.index:02d}"

    def seed(self, attempt: int) -> list[int]:
        return [LAYOUT_SEED[self.layout], self.index, attempt]


def instances(quick: bool = False) -> list[Instance]:
    """Eight instances per layout, 2 to 8 robots (quick: the first of each)."""
    rows = {
        # teams of 6-8: half of the starts face a wall (all of them: no certified draw in 200)
        "facing-walls": [{"n": n, "team": t, "width": w, "height": h, "count": c,
                          **({"facing": 0.5} if n >= 6 else {})}
                         for n, t, w, h, c in ((2, "turtlebot", 3.0, 2.0, 2),
                                               (2, "paper", 3.2, 2.0, 3),
                                               (3, "mixed", 3.0, 2.5, 3),
                                               (4, "turtlebot", 4.0, 3.0, 3),
                                               (4, "mixed", 3.5, 3.0, 4),
                                               (6, "paper", 4.0, 3.0, 3),
                                               (6, "turtlebot", 5.0, 4.0, 4),
                                               (8, "mixed", 5.0, 4.0, 4))],
        "alcoves": [{"n": n, "team": t} for n, t in ((2, "turtlebot"), (2, "paper"),
                                                     (2, "mixed"), (3, "turtlebot"),
                                                     (3, "mixed"), (3, "paper"),
                                                     (4, "turtlebot"), (4, "mixed"))],
        # at most 3: one passing bay holds one robot (4: no certified draw in 200)
        "corridor-swap": [{"n": n, "team": t} for n, t in ((2, "turtlebot"), (2, "paper"),
                                                           (2, "mixed"), (3, "turtlebot"),
                                                           (3, "mixed"), (3, "paper"),
                                                           (2, "turtlebot"), (3, "mixed"))],
        "window": [{"n": n, "team": t} for n, t in ((2, "turtlebot"), (2, "paper"),
                                                    (3, "mixed"), (4, "turtlebot"),
                                                    (4, "mixed"), (5, "paper"),
                                                    (6, "turtlebot"), (6, "mixed"))],
    }
    out = [Instance(layout, k, p) for layout in LAYOUTS for k, p in enumerate(rows[layout])]
    return [i for i in out if i.index == 0] if quick else out


class NoCertifiedDraw(RuntimeError):
    """No attempt of an instance's recipe drew a scenario the certificate accepts."""


def motions_of(scenario) -> dict:
    """How many robots the problem definition turns on the spot (at the start, at the goal)
    and drives in reverse: what makes the instance a diff-drive one."""
    from common.planner.definition import ProblemDefinition
    ms = ProblemDefinition.of(scenario).motions
    return {"start_turns": sum(m.start_turn != 0.0 for m in ms),
            "goal_turns": sum(m.goal_turn != 0.0 for m in ms),
            "reverse_drives": sum(m.direction == "reverse" for m in ms),
            "reverse_allowed": sum(m.robot.reverse for m in ms)}


def draw(inst: Instance) -> tuple[dict, dict]:
    """The scenario document of an instance and its record (attempts, rejections,
    certificate of its planning scenario)."""
    from common.planner.definition import ProblemDefinition
    from common.planner.fallback.certificate import certify
    from common.world.feasibility import Unplannable, check_plannable
    from common.world.scenario import ScenarioError, scenario_from_dict

    reasons: dict[str, int] = {}

    def reject(key: str) -> None:
        reasons[key[:60]] = reasons.get(key[:60], 0) + 1

    for attempt in range(MAX_ATTEMPTS):
        rng = np.random.default_rng(inst.seed(attempt))
        doc = DRAW[inst.layout](rng, **inst.params)
        if not doc:
            reject("poses could not be placed")
            continue
        doc = {"name": inst.name, **doc}
        try:
            scenario = scenario_from_dict(doc, file=f"<{inst.name}>")
            check_plannable(scenario)
        except (ScenarioError, Unplannable) as exc:
            reject(str(exc).split(": ")[-1])
            continue
        cert = certify(ProblemDefinition.of(scenario).planning)
        if not cert.ok:
            reject(cert.reason.split(": ", 1)[-1])
            continue
        ws = scenario.workspace
        record = {"name": inst.name, "family": inst.layout, "index": inst.index,
                  "params": inst.params, "seed": inst.seed(attempt), "attempts": attempt + 1,
                  "rejected": reasons, "robots": len(scenario.robots),
                  "obstacles": len(scenario.obstacles), "arena_m": [ws.width, ws.height],
                  "motions": motions_of(scenario), "certificate": cert.summary(),
                  "witness": cert.moves, "scenario": doc}
        return doc, record
    top = sorted(reasons.items(), key=lambda kv: -kv[1])[:3]
    raise NoCertifiedDraw(f"{inst.name}: no certified draw in {MAX_ATTEMPTS} attempts "
                          f"(most rejections: {dict(top)})")


def write_instances(folder: Path, quick: bool = False, log=None) -> list[dict]:
    """Draw every instance, write FOLDER/NAME.toml and FOLDER/manifest.json; the records."""
    from common.plans.plan import atomic_write_text

    from .generality_families import to_toml

    folder.mkdir(parents=True, exist_ok=True)
    records = []
    for inst in instances(quick):
        doc, record = draw(inst)
        header = (f"Generated by benchmarks.diff_drive_family ({inst.layout}, instance "
                  f"{inst.index}, seed {record['seed']}).\n{record['certificate']} "
                  "(of its planning scenario).")
        path = folder / f"{inst.name}.toml"
        atomic_write_text(path, to_toml(doc, header))
        record["file"] = str(path)
        records.append(record)
        if log:
            m = record["motions"]
            log(f"{inst.name}: {record['robots']} robots, attempt {record['attempts']}, "
                f"{m['start_turns']} start turns, {m['goal_turns']} goal turns, "
                f"{m['reverse_drives']} reverse drives; {record['certificate']}")
    atomic_write_text(folder / "manifest.json", json.dumps(records, indent=1) + "\n")
    return records


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.diff_drive_family",
                                description="write the diff-drive instances as TOML files")
    p.add_argument("--quick", action="store_true", help="the first instance of each layout")
    p.add_argument("--out", type=Path, default=Path("out/diff_drive/scenarios"),
                   help="folder of the files (default out/diff_drive/scenarios)")
    args = p.parse_args(argv)
    write_instances(args.out, args.quick, log=lambda s: print(s, file=sys.stderr))
    print(f"wrote {args.out}/*.toml and {args.out}/manifest.json")
    return 0


if __name__ == "__main__":
    sys.exit(main())
