"""Generated scaling scenarios: N robots with random start/goal poses in an arena grown with N.

The arena keeps the paper's aspect ratio (3.2 m x 2.0 m) and its density: the paper's 8-robot
scenario has 6.4 m^2, so the area is 0.8 m^2 per robot (N = 32: 6.4 m x 4.0 m). Poses are drawn
uniformly at least `wall_margin` from the walls; starts are pairwise at least `min_separation`
apart, and so are goals; every robot travels at least `min_travel` of the arena's width; the
heading points roughly at the goal (within +-0.4 rad), so the orientation control points do not
force a U-turn at the start. The draw is a fixed function of (seed, N), and the result is
validated by `common.world.scenario.scenario_from_dict` like any scenario file.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from common.world.model import Scenario
from common.world.scenario import scenario_from_dict

AREA_PER_ROBOT = 0.8   # m^2, as the paper's scenario1-8 (3.2 x 2.0 m, 8 robots)
ASPECT = 1.6           # width / height, as the Robotarium


def arena(n: int) -> tuple[float, float]:
    """Width and height of the arena for n robots."""
    area = AREA_PER_ROBOT * max(n, 2)
    height = math.sqrt(area / ASPECT)
    return ASPECT * height, height


def generated_scenario_dict(n: int, seed: int = 2024, *, planner: dict | None = None,
                            min_separation: float = 0.35, wall_margin: float = 0.25,
                            min_travel: float = 0.5, max_tries: int = 100000) -> dict:
    """The scenario document (as a parsed TOML/JSON file) of the n-robot scaling scenario."""
    if n < 1:
        raise ValueError("n must be >= 1")
    width, height = arena(n)
    rng = np.random.default_rng([seed, n])
    lo = np.array([-width / 2 + wall_margin, -height / 2 + wall_margin])
    hi = -lo
    starts: list[np.ndarray] = []
    goals: list[np.ndarray] = []
    tries = 0
    while len(starts) < n:
        tries += 1
        if tries > max_tries:
            raise RuntimeError(f"could not place {n} robots in {width:.2f} x {height:.2f} m")
        s, g = rng.uniform(lo, hi), rng.uniform(lo, hi)
        if np.hypot(*(g - s)) < min_travel * width:
            continue
        if any(np.hypot(*(s - o)) < min_separation for o in starts):
            continue
        if any(np.hypot(*(g - o)) < min_separation for o in goals):
            continue
        starts.append(s)
        goals.append(g)
    robots = []
    for i, (s, g) in enumerate(zip(starts, goals)):
        heading = math.atan2(g[1] - s[1], g[0] - s[0])
        hs = heading + float(rng.uniform(-0.4, 0.4))
        hg = heading + float(rng.uniform(-0.4, 0.4))
        robots.append({"id": f"r{i + 1}",
                       "start": [round(float(s[0]), 4), round(float(s[1]), 4), round(hs, 6)],
                       "goal": [round(float(g[0]), 4), round(float(g[1]), 4), round(hg, 6)]})
    doc = {
        "name": f"scaling-n{n}",
        "workspace": {"xmin": -width / 2, "ymin": -height / 2,
                      "xmax": width / 2, "ymax": height / 2},
        "robot_defaults": {"radius": 0.055, "safety_radius": 0.1075, "omega_max": 0.8,
                           "v_pref": 0.1, "v_min": 0.05, "v_max": 0.1},
        "obstacles": [],
        "robots": robots,
    }
    if planner:
        doc["planner"] = dict(planner)
    return doc


def generated_scenario(n: int, seed: int = 2024, **kw) -> Scenario:
    doc = generated_scenario_dict(n, seed, **kw)
    return scenario_from_dict(doc, file=f"<generated n={n}>")


def write_generated(n: int, folder: Path, seed: int = 2024, **kw) -> Path:
    """Write the scenario as JSON (validated first) and return its path, for `mapp run FILE`."""
    doc = generated_scenario_dict(n, seed, **kw)
    scenario_from_dict(doc, file=f"<generated n={n}>")
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"scaling-n{n}.json"
    path.write_text(json.dumps(doc, indent=2) + "\n")
    return path
