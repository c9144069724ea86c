"""The map benchmark's instances: nav2-style maps (benchmarks/map_drawing.py, written to
benchmarks/maps/ as PNG + map_server YAML) with teams of 2-16 TurtleBot3-like robots between
random poses in known free space.

    python -m benchmarks.map_family --write-maps      # (re)draw benchmarks/maps/
    python -m benchmarks.map_family --out DIR         # the instances as scenario files

Every instance is drawn from fixed seeds and kept only if `mapp run` would not refuse it and
the solvability certificate accepts it (so a plan exists); a draw that fails is drawn again.
"""
from __future__ import annotations

import argparse
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

MAPS_DIR = Path(__file__).resolve().parent / "maps"
# TurtleBot3 burger: 0.105 m body radius, 0.22 m/s, 2.84 rad/s (limited to 1.5 here, as nav2's
# default controllers do); the safety radius covers the body and the tracking tube
TURTLEBOT = {"radius": 0.105, "safety_radius": 0.18, "omega_max": 1.5,
             "v_pref": 0.22, "v_min": 0.05, "v_max": 0.22}
TEAMS = (2, 4, 8, 16)
DRAWS = 3               # instances per map and team size
MIN_TRAVEL = 3.0        # m between a robot's start and goal
POSE_ROOM = 0.05        # m of clearance beyond rho at every pose
MAX_ATTEMPTS = 40


def write_maps(folder: Path = MAPS_DIR) -> list[Path]:
    """Every map of map_drawing.MAPS as NAME.png (map_saver's shades) and NAME.yaml."""
    from PIL import Image

    from .map_drawing import MAPS, shades

    folder.mkdir(parents=True, exist_ok=True)
    written = []
    for spec in MAPS:
        canvas = spec.draw()
        Image.fromarray(shades(canvas.cells), mode="L").save(folder / f"{spec.name}.png",
                                                             optimize=True)
        (folder / f"{spec.name}.yaml").write_text(
            f"# {spec.description}; drawn by benchmarks/map_drawing.py (not a map of nav2's)\n"
            f"image: {spec.name}.png\nmode: trinary\nresolution: {canvas.res}\n"
            "origin: [0.0, 0.0, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.25\n")
        written.append(folder / f"{spec.name}.yaml")
    return written


@dataclass(frozen=True)
class Instance:
    map: str
    robots: int
    draw: int

    @property
    def name(self) -> str:
        return f"{self.map}-{self.robots:02d}-{self.draw}"

    def seed(self, attempt: int) -> list[int]:
        return [29, sum(map(ord, self.map)), self.robots, self.draw, attempt]


def instances(quick: bool = False) -> list[Instance]:
    from .map_drawing import MAPS

    if quick:
        return [Instance(m.name, 2, 0) for m in MAPS]
    return [Instance(m.name, n, k) for m in MAPS for n in TEAMS for k in range(DRAWS)]


def _free_poses(scenario, rho: float) -> np.ndarray:
    """Cell centres in known free space with clearance rho + POSE_ROOM (exact)."""
    from common.world.obstacle_field import ObstacleField

    field = ObstacleField.of(scenario)
    xs, ys, values = field.corner_clearance()
    centres = 0.25 * (values[:-1, :-1] + values[1:, :-1] + values[:-1, 1:] + values[1:, 1:])
    i, j = np.nonzero(centres >= rho + POSE_ROOM + field.occupancy.resolution)
    pts = np.stack([xs[i] + 0.5 * field.occupancy.resolution,
                    ys[j] + 0.5 * field.occupancy.resolution], -1)
    return pts[field.clearance(pts) >= rho + POSE_ROOM]


def draw(inst: Instance, folder: Path) -> tuple[dict, dict]:
    """The scenario document of an instance (naming its map relative to `folder`) and its
    record (attempts, certificate)."""
    from common.planner.fallback.certificate import certify
    from common.world.feasibility import Unplannable, check_plannable
    from common.world.scenario import ScenarioError, scenario_from_dict

    map_yaml = MAPS_DIR / f"{inst.map}.yaml"
    rel = Path(os.path.relpath(map_yaml, folder)).as_posix()
    base = {"name": inst.name, "robot_defaults": dict(TURTLEBOT),
            "obstacles": [{"map": rel}]}
    free = None
    reasons: dict[str, int] = {}
    for attempt in range(MAX_ATTEMPTS):
        rng = np.random.default_rng(inst.seed(attempt))
        if free is None:
            free = _free_poses(_map_only(base, folder), TURTLEBOT["safety_radius"])
        robots = _team(rng, free, inst.robots)
        if robots is None:
            reasons["poses could not be placed"] = reasons.get("poses could not be placed", 0) + 1
            continue
        doc = {**base, "robots": robots}
        try:
            scenario = scenario_from_dict(doc, file=inst.name, base=folder)
            check_plannable(scenario)
        except (ScenarioError, Unplannable) as exc:
            key = str(exc).split(": ")[-1][:60]
            reasons[key] = reasons.get(key, 0) + 1
            continue
        cert = certify(scenario)
        if not cert.ok:
            key = cert.reason.split(": ", 1)[-1][:60]
            reasons[key] = reasons.get(key, 0) + 1
            continue
        return doc, {"attempts": attempt + 1, "refused": reasons, "certificate": cert.summary()}
    raise RuntimeError(f"{inst.name}: no certified draw in {MAX_ATTEMPTS} attempts: {reasons}")


def _map_only(base: dict, folder: Path):
    """The map as a scenario of one robot standing still somewhere free (for its field)."""
    from common.world.grid_obstacle import read_grid_entry
    from common.world.model import Robot, Scenario, Workspace

    grid = read_grid_entry("<map>", "obstacles[0]", base["obstacles"][0], folder)
    return Scenario("map", Workspace(*grid.extent), (), (Robot("probe", (0, 0, 0), (0, 0, 0)),),
                    grid=grid)


def _team(rng, free: np.ndarray, n: int) -> list[dict] | None:
    rho = TURTLEBOT["safety_radius"]
    spacing = 2 * rho + 0.1
    starts, goals = [], []
    for _ in range(n):
        for _ in range(400):
            s = free[rng.integers(len(free))]
            g = free[rng.integers(len(free))]
            if math.hypot(*(g - s)) < MIN_TRAVEL:
                continue
            if all(math.hypot(*(s - o)) >= spacing for o in starts) and \
                    all(math.hypot(*(g - o)) >= spacing for o in goals):
                starts.append(s)
                goals.append(g)
                break
        else:
            return None
    return [{"id": f"r{i + 1}",
             "start": [round(float(s[0]), 4), round(float(s[1]), 4),
                       round(float(rng.uniform(-math.pi, math.pi)), 4)],
             "goal": [round(float(g[0]), 4), round(float(g[1]), 4),
                      round(float(rng.uniform(-math.pi, math.pi)), 4)]}
            for i, (s, g) in enumerate(zip(starts, goals))]


def write_instances(folder: Path, quick: bool = False, log=None) -> list[dict]:
    """Every instance as FOLDER/NAME.toml; their records (map, robots, file, draw record)."""
    from common.importers.toml_out import toml_text

    folder.mkdir(parents=True, exist_ok=True)
    records = []
    for inst in instances(quick):
        doc, record = draw(inst, folder)
        path = folder / f"{inst.name}.toml"
        path.write_text(toml_text(doc, [f"Map benchmark instance {inst.name} "
                                        "(benchmarks/map_family.py)."]))
        records.append({"name": inst.name, "map": inst.map, "robots": inst.robots,
                        "file": str(path), **record})
        if log:
            log(f"{inst.name}: {record['attempts']} draws, {record['certificate']}")
    return records


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.map_family")
    p.add_argument("--write-maps", action="store_true", help="redraw benchmarks/maps/")
    p.add_argument("--out", type=Path, help="write the instances into this folder")
    p.add_argument("--quick", action="store_true", help="one small team per map")
    args = p.parse_args(argv)
    if args.write_maps:
        for path in write_maps():
            print(f"wrote {path}")
    if args.out:
        write_instances(args.out, args.quick, log=print)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
