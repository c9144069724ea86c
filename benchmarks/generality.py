"""The generality families: scenarios unlike the paper's five, each certified solvable.

    python -m benchmarks.generality [--quick] [--out DIR]    # write the TOML files + manifest

Families (instance k of family F is drawn from numpy's default_rng([FAMILY_SEED[F], k, attempt]);
a held-out set K >= 1, `--set K`, draws from default_rng([FAMILY_SEED[F], k, attempt, K]) with the
same recipes, so its instances are new ones of the same families; `--run` plans and judges them):

* swap-line: 2-8 robots on a line, each driving to the mirrored place of the line (odd teams: a
  cyclic shift), headings towards the goal +-0.3 rad, in an empty room;
* swap-circle: 2-8 robots on a circle, each to the antipode, facing the centre +-0.2 rad;
* corridor: a 5-8 m corridor a little wider than a turning disk, with alcoves or a passing bay,
  2-4 robots at its ends, swapping ends or driving in a row;
* boxes: axis-aligned boxes covering 5-15 % of arenas from 3 x 2 m to 20 x 20 m, 2-16 robots,
  random poses and headings;
* convex: up to 8 random convex polygons in the paper's 3.2 x 2 m arena, the paper's robots, 2-6
  robots, random poses and headings;
* near-walls: every start and goal within a few centimetres to a few decimetres of a wall or an
  obstacle, random headings.

Robot models run from the paper's (rho 0.1075 m, omega_max 0.8 rad/s, v 0.05-0.1 m/s) to large,
slow-turning ones (rho 0.4 m, omega_max 0.5 rad/s, v 0.1-0.5 m/s); some teams mix models.

Every instance passes `common.world.scenario.scenario_from_dict` and `benchmarks.certificate.certify`
(a constructive proof that it is solvable under the planner's model); a draw that fails either
is thrown away and drawn again from the next attempt number, so the files are a fixed function
of the seeds.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Callable

import numpy as np
from shapely.geometry import MultiPoint, Polygon, box
from shapely.ops import unary_union

from common.world.scenario import ScenarioError, scenario_from_dict

from .certificate import (CLEARANCE_MARGIN, TURN_FACTOR, certify, circle_centres,
                          turning_radius)

MODELS = {
    "paper": {"radius": 0.055, "safety_radius": 0.1075, "omega_max": 0.8,
              "v_pref": 0.1, "v_min": 0.05, "v_max": 0.1},
    "medium": {"radius": 0.15, "safety_radius": 0.25, "omega_max": 0.6,
               "v_pref": 0.2, "v_min": 0.08, "v_max": 0.3},
    "large": {"radius": 0.3, "safety_radius": 0.4, "omega_max": 0.5,
              "v_pref": 0.3, "v_min": 0.1, "v_max": 0.5},
}
MAX_ATTEMPTS = 200
FAMILIES = ("swap-line", "swap-circle", "corridor", "boxes", "convex", "near-walls")
FAMILY_SEED = {name: 1000 + 100 * k for k, name in enumerate(FAMILIES)}


def turning_radius_of(model: str) -> float:
    return MODELS[model]["v_min"] / MODELS[model]["omega_max"]


def _disk(model: str) -> float:
    """The radius of a model's turning disk as the certificate sees it (about
    v_min / omega_max + rho)."""
    m = MODELS[model]
    return TURN_FACTOR * m["v_min"] / m["omega_max"] + m["safety_radius"] + CLEARANCE_MARGIN


@dataclass(frozen=True)
class Instance:
    """One instance's recipe: the family's draw function and its fixed parameters."""
    family: str
    index: int
    params: dict
    draw_set: int = 0      # 0: the repository's instances; K >= 1: held-out set K

    @property
    def name(self) -> str:
        suffix = f"-set{self.draw_set}" if self.draw_set else ""
        return f"{self.family}-{self.index:02d}{suffix}"

    def seed(self, attempt: int) -> list[int]:
        base = [FAMILY_SEED[self.family], self.index, attempt]
        return base + [self.draw_set] if self.draw_set else base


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


def _p(family: str, rows: list[dict]) -> list[Instance]:
    return [Instance(family, k, params) for k, params in enumerate(rows)]


def instances(quick: bool = False) -> list[Instance]:
    """Every instance of every family (quick: the first two of each, the smaller ones)."""
    full = [
        *_p("swap-line", [{"n": 2, "model": "large"}, {"n": 3, "model": "paper"},
                          {"n": 4, "model": "paper"}, {"n": 4, "model": "large"},
                          {"n": 6, "model": "medium"}, {"n": 8, "model": "paper"}]),
        *_p("swap-circle", [{"n": 2, "model": "paper"}, {"n": 4, "model": "large"},
                            {"n": 3, "model": "medium"}, {"n": 6, "model": "paper"},
                            {"n": 8, "model": "paper"}, {"n": 8, "model": "large"}]),
        *_p("corridor", [{"n": 2, "model": "paper", "layout": "alcoves", "traffic": "swap"},
                         {"n": 2, "model": "large", "layout": "alcoves", "traffic": "row"},
                         {"n": 2, "model": "large", "layout": "alcoves", "traffic": "swap"},
                         {"n": 2, "model": "medium", "layout": "bay", "traffic": "swap"},
                         {"n": 3, "model": "paper", "layout": "bay", "traffic": "row"},
                         {"n": 3, "model": "paper", "layout": "alcoves", "traffic": "swap"}]),
        *_p("boxes", [{"n": 2, "model": "paper", "width": 3.0, "height": 2.0, "density": 0.05},
                      {"n": 4, "model": "large", "width": 10.0, "height": 10.0,
                       "density": 0.10},
                      {"n": 4, "model": "paper", "width": 5.0, "height": 4.0, "density": 0.15},
                      {"n": 8, "model": "large", "width": 10.0, "height": 10.0,
                       "density": 0.10},
                      {"n": 8, "model": "mixed", "width": 8.0, "height": 6.0, "density": 0.08},
                      {"n": 16, "model": "medium", "width": 20.0, "height": 20.0,
                       "density": 0.12},
                      {"n": 16, "model": "paper", "width": 6.4, "height": 4.0,
                       "density": 0.05}]),
        *_p("convex", [{"n": 3, "count": 4}, {"n": 4, "count": 8}, {"n": 2, "count": 6},
                       {"n": 5, "count": 6}, {"n": 6, "count": 8}, {"n": 6, "count": 3}]),
        *_p("near-walls", [{"n": 2, "model": "paper", "width": 3.2, "height": 2.0, "count": 2},
                           {"n": 3, "model": "large", "width": 8.0, "height": 6.0,
                            "count": 3},
                           {"n": 4, "model": "mixed", "width": 5.0, "height": 4.0,
                            "count": 4},
                           {"n": 6, "model": "paper", "width": 4.0, "height": 3.0,
                            "count": 3},
                           {"n": 4, "model": "medium", "width": 6.0, "height": 6.0,
                            "count": 5}]),
    ]
    if not quick:
        return full
    return [i for i in full if i.index < 2]


class NoCertifiedDraw(RuntimeError):
    """No attempt of an instance's recipe drew a scenario the certificate accepts."""


def draw(inst: Instance) -> tuple[dict, dict]:
    """The scenario document of an instance and its record (attempts, certificate)."""
    reasons: dict[str, int] = {}
    for attempt in range(MAX_ATTEMPTS):
        rng = np.random.default_rng(inst.seed(attempt))
        doc = DRAW[inst.family](rng, **inst.params)
        if not doc:
            reasons["poses could not be placed"] = reasons.get("poses could not be placed", 0) + 1
            continue
        doc = {"name": inst.name, **doc}
        try:
            scenario = scenario_from_dict(doc, file=f"<{inst.name}>")
        except ScenarioError as exc:
            reasons[exc.reason[:60]] = reasons.get(exc.reason[:60], 0) + 1
            continue
        cert = certify(scenario)
        if not cert.ok:
            key = cert.reason.split(": ", 1)[-1][:60]
            reasons[key] = reasons.get(key, 0) + 1
            continue
        record = {"name": inst.name, "family": inst.family, "index": inst.index,
                  "params": inst.params, "seed": inst.seed(attempt), "set": inst.draw_set,
                  "attempts": attempt + 1, "rejected": reasons,
                  "robots": len(scenario.robots), "obstacles": len(scenario.obstacles),
                  "arena_m": [scenario.workspace.width, scenario.workspace.height],
                  "turning_radius_m": max(turning_radius(r) for r in scenario.robots),
                  "certificate": cert.summary(), "witness": cert.moves, "scenario": doc}
        return doc, record
    top = sorted(reasons.items(), key=lambda kv: -kv[1])[:3]
    raise NoCertifiedDraw(f"{inst.name}: no certified draw in {MAX_ATTEMPTS} attempts "
                          f"(most rejections: {dict(top)})")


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


def write_instances(folder: Path, quick: bool = False, log=None, draw_set: int = 0) -> list[dict]:
    """Draw every instance, write FOLDER/NAME.toml and FOLDER/manifest.json; the records."""
    folder.mkdir(parents=True, exist_ok=True)
    records = []
    for inst in instances(quick):
        inst = replace(inst, draw_set=draw_set)
        try:
            doc, record = draw(inst)
        except NoCertifiedDraw as exc:
            if draw_set == 0:      # the repository's instances are all drawn, always
                raise
            # a held-out set may hold a recipe no attempt certifies (eight large robots whose
            # turning circles keep overlapping): left out and said, not the whole set lost
            if log:
                log(f"{inst.name}: left out: {exc}")
            continue
        header = (f"Generated by benchmarks.generality ({inst.family}, instance {inst.index}, "
                  f"seed {record['seed']}).\n{record['certificate']}.")
        path = folder / f"{inst.name}.toml"
        path.write_text(to_toml(doc, header))
        record["file"] = str(path)
        records.append(record)
        if log:
            log(f"{inst.name}: {record['robots']} robots, {record['obstacles']} obstacles, "
                f"{record['arena_m'][0]:g} x {record['arena_m'][1]:g} m, attempt "
                f"{record['attempts']}, {record['certificate']}")
    (folder / "manifest.json").write_text(json.dumps(records, indent=1) + "\n")
    return records


def gallery(records: list[dict], path: Path, solved: dict[str, bool] | None = None) -> Path:
    """One panel per instance: walls, obstacles, starts (circles) and goals (squares) with
    their headings and safety radii; titled with the verdict of a run when `solved` has one."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from coordinator.figures import draw_pose, draw_workspace, robot_colours

    cols = 6
    rows = max(1, math.ceil(len(records) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(3.3 * cols, 2.7 * rows), squeeze=False)
    for ax, rec in zip(axes.flat, records):
        sc = scenario_from_dict(rec["scenario"], file=rec["name"])
        draw_workspace(ax, sc, max(r.safety_radius for r in sc.robots))
        for r, colour in zip(sc.robots, robot_colours(len(sc.robots))):
            for pose, marker in ((r.start, "o"), (r.goal, "s")):
                draw_pose(ax, pose, colour, marker)
                ax.add_patch(plt.Circle(pose[:2], r.safety_radius, fill=False, color=colour,
                                        lw=0.8))
        verdict = "" if not solved or rec["name"] not in solved else (
            ": solved" if solved[rec["name"]] else ": not solved")
        ax.set_title(f"{rec['name']}{verdict}", fontsize=8,
                     color="black" if not verdict or solved[rec["name"]] else "red")
        ax.tick_params(labelsize=6)
        ax.set_xlabel("")
        ax.set_ylabel("")
    for ax in axes.flat[len(records):]:
        ax.axis("off")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.generality",
                                description="write the generality instances as TOML files")
    p.add_argument("--quick", action="store_true", help="the first two instances of each family")
    p.add_argument("--set", type=int, default=0, dest="draw_set",
                   help="0: the repository's instances; K >= 1: held-out set K (new draws)")
    p.add_argument("--out", type=Path, default=None,
                   help="folder of the files (default out/generality/scenarios[-setK])")
    p.add_argument("--run", action="store_true",
                   help="also plan every instance at the default settings and judge it with "
                        "`mapp validate`, two at a time; prints the per-family success")
    args = p.parse_args(argv)
    if args.draw_set < 0:
        p.error("--set must be >= 0")
    out = args.out or Path("out/generality/scenarios" +
                           (f"-set{args.draw_set}" if args.draw_set else ""))
    records = write_instances(out, args.quick, log=lambda s: print(s, file=sys.stderr),
                              draw_set=args.draw_set)
    print(f"wrote {out}/*.toml and {out}/manifest.json")
    if args.run:
        from .suites import BenchConfig, generality_rows, generality_summary
        cfg = BenchConfig(workdir=out.parent / (out.name + "-runs"),
                          log=lambda s: print(s, file=sys.stderr, flush=True))
        rows = generality_rows(cfg, records)
        (out / "results.json").write_text(json.dumps(rows, indent=1) + "\n")
        for family, fam in generality_summary(rows).items():
            print(f"{family}: solved {fam['solved']}/{fam['instances']} "
                  f"({100 * fam['rate']:.0f} %), median CPU {fam['cpu_s']['median']:.1f} s")
        solved = sum(r["solved"] for r in rows)
        print(f"solved {solved} of {len(rows)}; rows in {out}/results.json")
    return 0


if __name__ == "__main__":
    sys.exit(main())
