"""A small probe of user-style instances (not the benchmark family): run in-process, judge densely.

    PYTHONPATH=$PWD python -m benchmarks.generality_probe FAMILY [--seeds 1-3] [--set k=v ...]

Families: swap2 swap3 swap4 (5 x 5 m room, large robots, head-on), corridor (6.5 m x 1.5 m with
an alcove, two robots in a row), boxes2 boxes4 boxes8 (10 x 10 m, ~10 % random boxes, large
robots), arena3 .. arena6 (the paper's arena and robots, random convex obstacles, random poses).
Instance k of a family is drawn from the fixed seed k; the planner seed is 1 unless --plan-seed.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time

import numpy as np
from shapely.geometry import Point, Polygon, box

from common.planner.coevolution import Coevolution, InProcessPool, run_coevolution
from common.plans.plan import make_plan
from common.planner.problem import evaluate_solution
from common.world.scenario import scenario_from_dict
from common.plans.validate import validate_plan

LARGE = dict(radius=0.3, safety_radius=0.4, omega_max=0.5, v_pref=0.3, v_min=0.1, v_max=0.5)
PAPER = dict(radius=0.055, safety_radius=0.1075, omega_max=0.8, v_pref=0.1, v_min=0.05, v_max=0.1)


def _doc(name, ws, obstacles, robots, model):
    return {"name": name, "workspace": dict(zip(("xmin", "ymin", "xmax", "ymax"), ws)),
            "robot_defaults": model, "obstacles": [{"polygon": [list(p) for p in o]}
                                                   for o in obstacles],
            "robots": [{"id": f"r{i + 1}", "start": list(s), "goal": list(g)}
                       for i, (s, g) in enumerate(robots)]}


def swap(n: int, k: int) -> dict:
    rng = np.random.default_rng([14, n, k])
    r = 1.6
    off = rng.uniform(0, 2 * np.pi)
    robots = []
    for i in range(n):
        a = off + 2 * np.pi * i / n
        p = (r * math.cos(a), r * math.sin(a))
        robots.append(((p[0], p[1], a + np.pi), (-p[0], -p[1], a + np.pi)))
    return _doc(f"swap{n}-{k}", (-2.5, -2.5, 2.5, 2.5), [], robots, LARGE)


def corridor(k: int) -> dict:
    # corridor y in [0, 1.5], x in [0, 6.5]; an alcove 1.6 x 1.2 m below it in the middle
    rng = np.random.default_rng([14, 99, k])
    ax = rng.uniform(2.0, 3.0)
    obstacles = [((0, -1.2), (ax, -1.2), (ax, 0), (0, 0)),
                 ((ax + 1.6, -1.2), (6.5, -1.2), (6.5, 0), (ax + 1.6, 0))]
    y = rng.uniform(0.6, 0.9)
    # in a row, the same way: the front robot (r1) has the far goal
    robots = [((1.7, y, 0.0), (5.9, 1.5 - y, 0.0)), ((0.6, 1.5 - y, 0.0), (4.6, y, 0.0))]
    model = dict(LARGE, safety_radius=0.35, radius=0.25)
    return _doc(f"corridor-{k}", (0, -1.2, 6.5, 1.5), obstacles, robots, model)


def _free_pose(rng, ws, polys, clearance, taken, sep, heading_room):
    x0, y0, x1, y1 = ws
    for _ in range(2000):
        p = (rng.uniform(x0, x1), rng.uniform(y0, y1))
        pt = Point(p)
        d = min([p[0] - x0, x1 - p[0], p[1] - y0, y1 - p[1]] + [poly.distance(pt) for poly in polys])
        if d < clearance:
            continue
        if any(math.hypot(p[0] - q[0], p[1] - q[1]) < sep for q in taken):
            continue
        h = rng.uniform(-np.pi, np.pi)
        # room to move off along the heading
        q = (p[0] + heading_room * math.cos(h), p[1] + heading_room * math.sin(h))
        qt = Point(q)
        dq = min([q[0] - x0, x1 - q[0], q[1] - y0, y1 - q[1]] + [poly.distance(qt) for poly in polys])
        if dq < clearance:
            continue
        return (p[0], p[1], h)
    raise RuntimeError("no free pose")


def _connected(ws, polys, rho, pairs) -> bool:
    free = box(*ws).buffer(-rho)
    for poly in polys:
        free = free.difference(poly.buffer(rho))
    parts = list(getattr(free, "geoms", [free]))
    for s, g in pairs:
        if not any(p.covers(Point(s[:2])) and p.covers(Point(g[:2])) for p in parts):
            return False
    return True


def boxes(n: int, k: int) -> dict:
    rng = np.random.default_rng([14, 100 + n, k])
    ws = (0.0, 0.0, 10.0, 10.0)
    model = LARGE
    rho = model["safety_radius"]
    while True:
        polys, area = [], 0.0
        while area < 10.0:
            w, h = rng.uniform(0.4, 1.5, 2)
            x, y = rng.uniform(0, 10 - w), rng.uniform(0, 10 - h)
            b = box(x, y, x + w, y + h)
            polys.append(b)
            area += b.area
        try:
            taken_s, taken_g, robots = [], [], []
            for _ in range(n):
                s = _free_pose(rng, ws, polys, rho + 0.15, taken_s, 2 * rho + 0.3, 0.6)
                g = _free_pose(rng, ws, polys, rho + 0.15, taken_g, 2 * rho + 0.3, 0.6)
                taken_s.append(s), taken_g.append(g), robots.append((s, g))
        except RuntimeError:
            continue
        if _connected(ws, polys, rho + 0.02, robots):
            break
    obstacles = [tuple(p.exterior.coords)[:-1] for p in polys]
    return _doc(f"boxes{n}-{k}", ws, obstacles, robots, model)


def arena(n: int, k: int) -> dict:
    rng = np.random.default_rng([14, 200 + n, k])
    ws = (-1.6, -1.0, 1.6, 1.0)
    model = PAPER
    rho = model["safety_radius"]
    while True:
        polys = []
        for _ in range(rng.integers(3, 9)):
            c = rng.uniform([-1.3, -0.7], [1.3, 0.7])
            m = int(rng.integers(3, 7))
            ang = np.sort(rng.uniform(0, 2 * np.pi, m))
            rad = rng.uniform(0.08, 0.22, m)
            pts = [(c[0] + r * math.cos(a), c[1] + r * math.sin(a)) for r, a in zip(rad, ang)]
            poly = Polygon(pts).convex_hull
            if poly.area > 0.005 and all(poly.distance(q) > 2 * rho + 0.03 for q in polys):
                polys.append(poly)
        try:
            taken_s, taken_g, robots = [], [], []
            for _ in range(n):
                s = _free_pose(rng, ws, polys, rho + 0.02, taken_s, 2 * rho + 0.05, 0.15)
                g = _free_pose(rng, ws, polys, rho + 0.02, taken_g, 2 * rho + 0.05, 0.15)
                taken_s.append(s), taken_g.append(g), robots.append((s, g))
        except RuntimeError:
            continue
        if _connected(ws, polys, rho + 0.01, robots):
            break
    obstacles = [tuple(p.exterior.coords)[:-1] for p in polys]
    return _doc(f"arena{n}-{k}", ws, obstacles, robots, model)


FAMILIES = {
    **{f"swap{n}": (lambda n: lambda k: swap(n, k))(n) for n in (2, 3, 4)},
    "corridor": corridor,
    **{f"boxes{n}": (lambda n: lambda k: boxes(n, k))(n) for n in (2, 4, 8)},
    **{f"arena{n}": (lambda n: lambda k: arena(n, k))(n) for n in (3, 4, 5, 6)},
}


def run_one(doc, seed: int, overrides: dict) -> dict:
    if isinstance(doc, str):   # a built-in scenario
        from common.world.scenario import load_scenario
        sc = load_scenario(doc).with_planner(seed=seed, **overrides)
    else:
        sc = scenario_from_dict(doc, doc["name"]).with_planner(seed=seed, **overrides)
    t0 = time.process_time()
    epoch0 = {}
    co = Coevolution(sc)
    co = run_coevolution(co, InProcessPool(sc),
                         on_epoch=lambda r: epoch0.setdefault("cpu", time.process_time() - t0))
    cpu = time.process_time() - t0
    curves = [s.curve for s in co.shared]
    lengths = [float(e.length[0]) for e in evaluate_solution(co.geometry, curves)]
    plan = make_plan(sc, curves, lengths, seed=seed, feasible=co.feasible, cost=co.cost,
                     violation=co.violation)
    rep = validate_plan(plan, sc)
    kinds = sorted({v.kind for v in rep.violations})
    return {"name": sc.name, "seed": seed, "feasible": co.feasible, "valid": rep.feasible,
            "violation": co.violation, "cost": co.cost, "epochs_to_feasible": co.epochs_to_feasible,
            "cpu_s": round(cpu, 1), "epoch0_cpu_s": round(epoch0.get("cpu", 0.0), 2),
            "length_m": round(sum(lengths), 3), "kinds": kinds,
            "first": [v.message for v in rep.violations[:3]],
            "trace": [round(h.violation, 4) for h in co.history]}


def _value(text: str):
    for conv in (int, float):
        try:
            return conv(text)
        except ValueError:
            pass
    return {"true": True, "false": False}.get(text, text)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("family", nargs="+")
    ap.add_argument("--instances", default="1-3")
    ap.add_argument("--plan-seed", type=int, default=1)
    ap.add_argument("--seeds", help="planner seeds, e.g. 1-5 (instead of --plan-seed)")
    ap.add_argument("--set", nargs="*", default=[])
    ap.add_argument("--dump", help="write the instance documents here (json) and stop")
    a = ap.parse_args(argv)
    lo, _, hi = a.instances.partition("-")
    ks = range(int(lo), int(hi or lo) + 1)
    overrides = {k: _value(v) for k, v in (s.split("=", 1) for s in a.set)}
    docs = []
    for f in a.family:
        if f.endswith(".toml"):   # an instance file (e.g. from benchmarks.generality)
            import tomllib
            from pathlib import Path
            with open(f, "rb") as fh:
                docs.append({"name": Path(f).stem, **tomllib.load(fh)})
        elif f.startswith("scenario"):
            docs.append(f)
        else:
            docs += [FAMILIES[f](k) for k in ks]
    if a.dump:
        with open(a.dump, "w") as fh:
            json.dump(docs, fh)
        return 0
    ok = 0
    seeds = [a.plan_seed]
    if a.seeds:
        lo, _, hi = a.seeds.partition("-")
        seeds = range(int(lo), int(hi or lo) + 1)
    runs = [(d, s) for d in docs for s in seeds]
    for doc, seed in runs:
        row = run_one(doc, seed, overrides)
        ok += row["valid"]
        print(json.dumps(row), flush=True)
    print(f"# valid {ok} of {len(runs)}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
