"""How each generality family draws a scenario document from a random generator: the robot
models, room and pose helpers, one draw function per family (the families: benchmarks.generality)."""
from __future__ import annotations

import json
import math
from typing import Callable

import numpy as np
from shapely.geometry import MultiPoint, Polygon, box

from common.planner.fallback.certificate import CLEARANCE_MARGIN, TURN_FACTOR, circle_centres

MODELS = {
    "paper": {"radius": 0.055, "safety_radius": 0.1075, "omega_max": 0.8,
              "v_pref": 0.1, "v_min": 0.05, "v_max": 0.1},
    "medium": {"radius": 0.15, "safety_radius": 0.25, "omega_max": 0.6,
               "v_pref": 0.2, "v_min": 0.08, "v_max": 0.3},
    "large": {"radius": 0.3, "safety_radius": 0.4, "omega_max": 0.5,
              "v_pref": 0.3, "v_min": 0.1, "v_max": 0.5},
}


def turning_radius_of(model: str) -> float:
    return MODELS[model]["v_min"] / MODELS[model]["omega_max"]


def _disk(model: str) -> float:
    """The radius of a model's turning disk as the certificate sees it (about
    v_min / omega_max + rho)."""
    m = MODELS[model]
    return TURN_FACTOR * m["v_min"] / m["omega_max"] + m["safety_radius"] + CLEARANCE_MARGIN


# --------------------------------------------------------------------------- drawing helpers
def _room(width: float, height: float) -> dict:
    return {"xmin": round(-width / 2, 4), "ymin": round(-height / 2, 4),
            "xmax": round(width / 2, 4), "ymax": round(height / 2, 4)}


def _rect(x0, y0, x1, y1) -> dict:
    return {"polygon": [[round(x0, 4), round(y0, 4)], [round(x1, 4), round(y0, 4)],
                        [round(x1, 4), round(y1, 4)], [round(x0, 4), round(y1, 4)]]}


def _pose(x, y, h) -> list[float]:
    h = (h + math.pi) % (2 * math.pi) - math.pi
    return [round(float(x), 4), round(float(y), 4), round(float(h), 5)]


def _team(models: list[str], starts, goals) -> list[dict]:
    robots = []
    for i, (model, s, g) in enumerate(zip(models, starts, goals)):
        robots.append({"id": f"r{i + 1}", "start": _pose(*s), "goal": _pose(*g),
                       **MODELS[model]})
    return robots


def _models(rng, spec, n: int) -> list[str]:
    """One model for everyone, or (spec "mixed") the paper's and the medium one mixed."""
    if spec == "mixed":
        return [("paper", "medium")[int(b)] for b in rng.integers(0, 2, n)]
    return [spec] * n


def _random_poses(rng, n, models, ws, obstacles, *, near: float | None = None,
                  min_travel: float = 0.0, tries: int = 4000):
    """n (start, goal) pairs with random headings: clear of walls and obstacles by rho (near:
    by at most rho + near), starts (and goals) rho_i + rho_j + 0.05 m apart, and a turning
    circle free at each (headings that have none are drawn again, as the certificate would
    refuse them)."""
    from common.world.obstacle_field import ObstacleField
    from common.world.model import Workspace
    field_ = ObstacleField(Workspace(**ws), tuple(tuple(map(tuple, o["polygon"]))
                                                   for o in obstacles))
    placed = {"start": [], "goal": []}
    for i in range(n):
        rho = MODELS[models[i]]["safety_radius"]
        for _ in range(tries):
            pair = []
            for kind in ("start", "goal"):
                for _ in range(tries):
                    p = rng.uniform([ws["xmin"], ws["ymin"]], [ws["xmax"], ws["ymax"]])
                    c = float(field_.clearance(p[None])[0])
                    if c < rho + 0.01 or (near is not None and c > rho + near):
                        continue
                    if not all(math.hypot(*(p - q)) >= rho + MODELS[models[k]]["safety_radius"]
                               + 0.05 for k, q in enumerate(placed[kind])):
                        continue
                    heading = float(rng.uniform(-math.pi, math.pi))
                    radius = TURN_FACTOR * turning_radius_of(models[i])
                    centres = np.array(list(circle_centres((p[0], p[1], heading),
                                                           radius).values()))
                    if field_.clearance(centres).max() >= _disk(models[i]) + 1e-6:
                        pair.append((p[0], p[1], heading))
                        break
                else:
                    return None
            (s, g) = pair
            if math.hypot(s[0] - g[0], s[1] - g[1]) >= min_travel:
                placed["start"].append(np.array(s[:2]))
                placed["goal"].append(np.array(g[:2]))
                placed.setdefault("poses", []).append((s, g))
                break
        else:
            return None
    starts = [s for s, _ in placed["poses"]]
    goals = [g for _, g in placed["poses"]]
    return starts, goals


# --------------------------------------------------------------------------- families
def swap_line(rng, n: int, model: str) -> dict:
    models = _models(rng, model, n)
    d = max(_disk(m) for m in models)
    spacing = 2 * d + float(rng.uniform(0.1, 0.4))
    xs = (np.arange(n) - (n - 1) / 2) * spacing
    width = (n - 1) * spacing + 2 * d + float(rng.uniform(0.4, 1.0))
    height = 6 * d + float(rng.uniform(0.5, 1.5))
    target = list(range(n))[::-1] if n % 2 == 0 else [(i + n // 2 + 1) % n for i in range(n)]
    starts, goals = [], []
    for i in range(n):
        gx = xs[target[i]]
        heading = 0.0 if gx > xs[i] else math.pi
        starts.append((xs[i], 0.0, heading + rng.uniform(-0.3, 0.3)))
        goals.append((gx, 0.0, heading + rng.uniform(-0.3, 0.3)))
    return {"workspace": _room(width, height), "obstacles": [],
            "robots": _team(models, starts, goals)}


def swap_circle(rng, n: int, model: str) -> dict:
    models = _models(rng, model, n)
    d = max(_disk(m) for m in models)
    radius = max((2 * d + 0.15) / (2 * math.sin(math.pi / n)), 2 * d + 0.3) \
        + float(rng.uniform(0.0, 0.5))
    side = 2 * radius + 6 * d + float(rng.uniform(0.2, 0.8))
    offset = float(rng.uniform(0, 2 * math.pi))
    starts, goals = [], []
    for i in range(n):
        a = offset + 2 * math.pi * i / n
        x, y = radius * math.cos(a), radius * math.sin(a)
        inward = a + math.pi
        starts.append((x, y, inward + rng.uniform(-0.2, 0.2)))
        goals.append((-x, -y, inward + rng.uniform(-0.2, 0.2)))
    return {"workspace": _room(side, side), "obstacles": [],
            "robots": _team(models, starts, goals)}


def corridor(rng, n: int, model: str, layout: str, traffic: str) -> dict:
    """A horizontal corridor of width w with `layout` "alcoves" (pockets on either side) or
    "bay" (one long widening on one side); robots at the ends, `traffic` "swap" or "row"."""
    models = _models(rng, model, n)
    d = max(_disk(m) for m in models)
    length = float(rng.uniform(5.0, 8.0)) * max(1.0, d / 0.6)
    w = 2 * d + float(rng.uniform(0.15, 0.45))
    pocket = 2 * d + float(rng.uniform(0.15, 0.4))        # alcove depth and width
    height = w + 2 * pocket
    x0, x1 = -length / 2, length / 2
    y_lo, y_hi = -w / 2, w / 2
    obstacles = []
    if layout == "alcoves":
        count = int(rng.integers(1, 3)) if n <= 2 else int(rng.integers(2, 4))
        centres = sorted(rng.uniform(x0 + 1.5 * pocket, x1 - 1.5 * pocket, count))
        for side in (1, -1):
            openings = [(c - pocket / 2, c + pocket / 2) for k, c in enumerate(centres)
                        if (k % 2 == 0) == (side == 1)]
            edges = [x0] + [v for o in openings for v in o] + [x1]
            for a, b in zip(edges[::2], edges[1::2]):
                if b - a > 1e-3:
                    obstacles.append(_rect(a, y_hi, b, height / 2) if side == 1
                                     else _rect(a, -height / 2, b, y_lo))
    else:
        bay = float(rng.uniform(2.5, 3.5)) * d + pocket
        bay = min(bay, length / 2)
        c = float(rng.uniform(-length / 6, length / 6))
        obstacles += [_rect(x0, y_hi, c - bay / 2, height / 2),
                      _rect(c + bay / 2, y_hi, x1, height / 2),
                      _rect(x0, -height / 2, x1, y_lo)]
    ws = {"xmin": round(x0, 4), "ymin": round(-height / 2, 4), "xmax": round(x1, 4),
          "ymax": round(height / 2, 4)}
    step = 2 * d + 0.1
    left = [x0 + d + 0.05 + k * step for k in range(n)]
    right = [x1 - d - 0.05 - k * step for k in range(n)]

    def pose(x, heading):
        # off the axis by the turning radius, to one side, so that a turning circle fits
        r = MODELS[models[i]]["v_min"] / MODELS[models[i]]["omega_max"]
        side = 1 if rng.random() < 0.5 else -1
        return (x, side * r, heading + rng.uniform(-0.2, 0.2))

    starts, goals = [], []
    for i in range(n):
        # swap: even robots start on the left, odd ones on the right; each group keeps its
        # order (the one nearest the middle ends farthest), so only the groups must pass
        if traffic == "swap" and i % 2 == 1:
            m = n // 2
            starts.append(pose(right[i // 2], math.pi))
            goals.append(pose(left[m - 1 - i // 2], math.pi))
        elif traffic == "swap":
            m = (n + 1) // 2
            starts.append(pose(left[i // 2], 0.0))
            goals.append(pose(right[m - 1 - i // 2], 0.0))
        else:                                      # a row: all to the right, order kept
            starts.append(pose(left[n - 1 - i], 0.0))
            goals.append(pose(right[i], 0.0))
    return {"workspace": ws, "obstacles": obstacles, "robots": _team(models, starts, goals)}


def boxes(rng, n: int, model: str, width: float, height: float, density: float) -> dict:
    models = _models(rng, model, n)
    ws = _room(width, height)
    scale = math.sqrt(width * height)
    placed: list[Polygon] = []
    area, tries = 0.0, 0
    while area < density * width * height and tries < 2000:
        tries += 1
        a, b = rng.uniform(0.04, 0.12, 2) * scale
        cx = rng.uniform(ws["xmin"] + a / 2, ws["xmax"] - a / 2)
        cy = rng.uniform(ws["ymin"] + b / 2, ws["ymax"] - b / 2)
        shape = box(cx - a / 2, cy - b / 2, cx + a / 2, cy + b / 2)
        if any(shape.distance(p) < 0.05 for p in placed):
            continue
        placed.append(shape)
        area += shape.area
    obstacles = [_rect(*p.bounds) for p in placed]
    poses = _random_poses(rng, n, models, ws, obstacles, min_travel=0.3 * min(width, height))
    if poses is None:
        return {}
    return {"workspace": ws, "obstacles": obstacles, "robots": _team(models, *poses)}


def convex(rng, n: int, count: int) -> dict:
    models = ["paper"] * n
    ws = _room(3.2, 2.0)
    polys: list[Polygon] = []
    for _ in range(200):
        if len(polys) >= count:
            break
        centre = rng.uniform([-1.4, -0.8], [1.4, 0.8])
        r = float(rng.uniform(0.08, 0.3))
        k = int(rng.integers(3, 8))
        ang = np.sort(rng.uniform(0, 2 * math.pi, k))
        rad = r * rng.uniform(0.6, 1.0, k)
        hull = MultiPoint([tuple(centre + rr * np.array([math.cos(t), math.sin(t)]))
                           for t, rr in zip(ang, rad)]).convex_hull
        if not isinstance(hull, Polygon) or hull.area < 1e-3:
            continue
        if not box(-1.6, -1.0, 1.6, 1.0).contains(hull):
            continue
        if any(hull.distance(p) < 0.05 for p in polys):
            continue
        polys.append(hull)
    obstacles = [{"polygon": [[round(x, 4), round(y, 4)]
                              for x, y in list(p.exterior.coords)[:-1]]} for p in polys]
    poses = _random_poses(rng, n, models, ws, obstacles, min_travel=1.0)
    if poses is None:
        return {}
    return {"workspace": ws, "obstacles": obstacles, "robots": _team(models, *poses)}


def near_walls(rng, n: int, model: str, width: float, height: float, count: int) -> dict:
    models = _models(rng, model, n)
    ws = _room(width, height)
    scale = math.sqrt(width * height)
    placed: list[Polygon] = []
    for _ in range(500):
        if len(placed) >= count:
            break
        a, b = rng.uniform(0.05, 0.15, 2) * scale
        cx = rng.uniform(ws["xmin"] + a, ws["xmax"] - a)
        cy = rng.uniform(ws["ymin"] + b, ws["ymax"] - b)
        shape = box(cx - a / 2, cy - b / 2, cx + a / 2, cy + b / 2)
        if any(shape.distance(p) < 0.3 for p in placed):
            continue
        placed.append(shape)
    obstacles = [_rect(*p.bounds) for p in placed]
    near = 0.5 * max(MODELS[m]["v_min"] / MODELS[m]["omega_max"] for m in models) + 0.05
    poses = _random_poses(rng, n, models, ws, obstacles, near=near,
                          min_travel=0.3 * min(width, height))
    if poses is None:
        return {}
    return {"workspace": ws, "obstacles": obstacles, "robots": _team(models, *poses)}


DRAW: dict[str, Callable] = {"swap-line": swap_line, "swap-circle": swap_circle,
                             "corridor": corridor, "boxes": boxes, "convex": convex,
                             "near-walls": near_walls}


# --------------------------------------------------------------------------- TOML
def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(float(v)) if isinstance(v, float) else str(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {type(v).__name__} as TOML")


def to_toml(doc: dict, header: str = "") -> str:
    lines = [f"# {line}" for line in header.splitlines()]
    lines.append(f"name = {_toml_value(doc['name'])}")
    lines += ["", "[workspace]"] + [f"{k} = {_toml_value(v)}" for k, v in doc["workspace"].items()]
    for ob in doc.get("obstacles", []):
        lines += ["", "[[obstacles]]", f"polygon = {_toml_value(ob['polygon'])}"]
    for r in doc["robots"]:
        lines += ["", "[[robots]]"] + [f"{k} = {_toml_value(v)}" for k, v in r.items()]
    return "\n".join(lines) + "\n"
