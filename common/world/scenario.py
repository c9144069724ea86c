"""Loading and validating scenario files (the format: docs/formats.md).

A scenario is a TOML or JSON document (same structure) or the name of a built-in scenario.
Everything that would make the scenario impossible to plan as written is refused here, before
anything starts, with a single `ScenarioError` naming the file, the field (a dotted path such
as ``robots[2].start``) and the reason. The rest of the project takes the returned `Scenario`
as valid.
"""
from __future__ import annotations

import json
import math
import os
import re
import tomllib
from dataclasses import fields
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from shapely.geometry import LinearRing, Point, Polygon

from common.ros2.names import RosNameError, check_namespace
from common.world import document as doc
from common.world import limits
from common.world.document import ScenarioError
from common.world.grid_obstacle import is_grid_entry, read_grid_entry
from common.world.occupancy import BlockedCells, OccupancyGrid
from common.world.model import (
    PLANNER_FIELDS,
    ROBOT_DEFAULT_FIELDS,
    ROBOT_OPTIONAL_FIELDS,
    ROBOT_MODEL_FIELDS,
    MOTION_MODELS,
    PlannerConfig,
    Robot,
    Scenario,
    Workspace,
)

__all__ = [
    "ScenarioError",
    "load_scenario",
    "scenario_from_dict",
    "builtin_names",
    "builtin_path",
]

_BUILTINS = ("scenario1-2", "scenario1-4", "scenario1-8", "scenario2", "scenario3")
_ID_RE = re.compile(r"[A-Za-z0-9_-]+")
_TOP_KEYS = ("name", "workspace", "robot_defaults", "obstacles", "robots", "planner")
_WORKSPACE_KEYS = ("xmin", "ymin", "xmax", "ymax")
_ROBOT_KEYS = ("id", "start", "goal", *ROBOT_DEFAULT_FIELDS, *ROBOT_OPTIONAL_FIELDS,
               *ROBOT_MODEL_FIELDS, "ros_namespace")
_OBSTACLE_KEYS = ("polygon",)   # or those of an occupancy grid (common.world.grid_obstacle)
_SCHEDULES = ("ring", "parallel")
# Clearances are compared with this slack (metres) so that a pose placed exactly rho away
# from a wall is not refused because of floating-point rounding.
_CLEARANCE_EPS = 1e-9


# --------------------------------------------------------------------------- built-ins


def builtin_names() -> list[str]:
    """Names of the built-in scenarios (the paper's; docs/method.md says where they come from)."""
    return list(_BUILTINS)


def builtin_path(name: str) -> Path:
    """Path of the TOML file of a built-in scenario."""
    if name not in _BUILTINS:
        raise KeyError(f"no built-in scenario {name!r}; built-ins: {', '.join(_BUILTINS)}")
    return Path(str(resources.files("common.world.scenarios").joinpath(f"{name}.toml")))


# --------------------------------------------------------------------------- loading


def load_scenario(source: str | os.PathLike) -> Scenario:
    """Load and validate a scenario from a .toml/.json file or a built-in scenario name."""
    path = Path(source)
    if not path.is_file() and str(source) in _BUILTINS:
        path = builtin_path(str(source))
    file = str(path)
    data = _read_document(path, file)
    return scenario_from_dict(data, file=file, default_name=path.stem, base=path.parent)


def _read_document(path: Path, file: str) -> dict[str, Any]:
    suffix = path.suffix.lower()
    if suffix not in (".toml", ".json"):
        if not path.exists():
            raise ScenarioError(
                file, "<file>",
                f"no such file, and not a built-in scenario ({', '.join(_BUILTINS)})",
            )
        raise ScenarioError(file, "<file>", "unknown file type (expected .toml or .json)")
    try:
        raw = limits.read_file(path, "scenario_file_bytes")
    except limits.LimitError as exc:
        raise ScenarioError(file, exc.field, exc.reason) from None
    except OSError as exc:
        raise ScenarioError(file, "<file>", f"cannot read file: {exc.strerror or exc}") from None
    try:
        text = raw.decode("utf-8-sig")   # a byte-order mark, as some editors write, is fine
    except UnicodeDecodeError as exc:
        raise ScenarioError(file, "<file>", f"not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    try:
        data = json.loads(text) if suffix == ".json" else tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(file, "<file>", f"invalid TOML: {exc}") from None
    except json.JSONDecodeError as exc:
        raise ScenarioError(file, "<file>", f"invalid JSON: {exc}") from None
    except RecursionError:
        raise ScenarioError(file, "<file>", "document nested too deeply") from None
    except ValueError as exc:   # an integer of more digits than Python converts
        raise ScenarioError(file, "<file>", f"invalid {suffix[1:].upper()}: {exc}") from None
    if not isinstance(data, dict):
        raise ScenarioError(file, "<root>", f"must be a table/object, got {doc.type_name(data)}")
    return data


# --------------------------------------------------------------------------- primitives
# Every helper takes the file name and the dotted field path so it can raise a complete error.


# Every robot field that may come from [robot_defaults]; all are strictly positive.
_ROBOT_SPECS: dict[str, doc.Spec] = {name: doc.POSITIVE
                                     for name in (*ROBOT_DEFAULT_FIELDS, *ROBOT_OPTIONAL_FIELDS)}

_PLANNER_SPECS: dict[str, doc.Spec] = {
    # Degree 1 is a polyline: its corners have no curvature to bound. The upper bounds keep a
    # typo from ending in an out-of-memory kill instead of a refusal.
    "degree": doc.between(2, 10, " (2: the lowest with a curvature)"),
    "free_points": doc.between(1, 64),
    "free_points_max": doc.between(1, 64),
    "samples": doc.between(10, 20000),
    "time_step": doc.POSITIVE,
    "epochs": doc.between(1, 100000),
    "evaluations": doc.between(1, 10**8),
    "population_factor": doc.between(1, 1000),
    "seed": doc.at_least(0),
    "alpha1": doc.NON_NEGATIVE,
    "alpha2": doc.NON_NEGATIVE,
    "schedule": doc.Spec(doc.string, lambda v: v in _SCHEDULES, f"must be one of {', '.join(_SCHEDULES)}"),
    "displacement_bound": doc.POSITIVE,
    "weight_min": doc.POSITIVE,
    "weight_max": doc.POSITIVE,
    "curvature_margin": doc.Spec(doc.number, lambda v: 0 <= v < 1, "must be in [0, 1)"),
    "separation_margin": doc.NON_NEGATIVE,
    "reinit_sigma": doc.POSITIVE,
    "reinit_uniform": doc.Spec(doc.number, lambda v: 0 <= v <= 1, "must be in [0, 1]"),
    "initial_spread": doc.POSITIVE,
    "reinit_restart": doc.Spec(doc.number, lambda v: 0 <= v <= 1, "must be in [0, 1]"),
    "restart_spread": doc.POSITIVE,
    "clearance_weight": doc.Spec(doc.number, lambda v: v >= 1, "must be >= 1"),
    "epsilon_level": doc.Spec(doc.number, lambda v: 0 <= v < 1, "must be in [0, 1)"),
    "epsilon_epochs": doc.at_least(0),
    "epsilon_cost_cap": doc.POSITIVE,
    "extra_epochs": doc.between(0, 100000),
    "extra_budget": doc.Spec(doc.number, lambda v: 1 <= v <= 1000, "must be in [1, 1000]"),
    "extra_restart": doc.Spec(doc.number, lambda v: 0 <= v <= 1, "must be in [0, 1]"),
}


def _planner_spec(name: str) -> doc.Spec:
    """The spec of a planner field; fields added to PlannerConfig later get a type-only spec."""
    if name in _PLANNER_SPECS:
        return _PLANNER_SPECS[name]
    default = next(f.default for f in fields(PlannerConfig) if f.name == name)
    if isinstance(default, bool):
        return doc.Spec(doc.boolean)
    if isinstance(default, int):
        return doc.Spec(doc.integer)
    if isinstance(default, float):
        return doc.Spec(doc.number)
    return doc.Spec(doc.string)


# --------------------------------------------------------------------------- sections


def scenario_from_dict(
    data: dict, file: str = "<dict>", default_name: str | None = None,
    base: Path | None = None,
) -> Scenario:
    """Validate a parsed scenario document and build the `Scenario`.

    `default_name` is used when the document has no ``name`` (load_scenario passes the stem);
    `base` is the folder a map an obstacle refers to is read from (the file's).
    """
    try:   # depth, list lengths, integer sizes: before anything reads the document
        limits.check_document(data)
    except limits.LimitError as exc:
        raise ScenarioError(file, exc.field, exc.reason) from None
    top = doc.table(file, "", data, _TOP_KEYS)
    limits.check_scenario_sizes(file, top)
    if "name" in top:
        name = doc.string(file, "name", top["name"])
        if not name.strip():
            raise ScenarioError(file, "name", "must not be empty")
    else:
        name = default_name if default_name is not None else _name_from_file(file)

    obstacles, grid = _obstacles(file, top.get("obstacles", []), base)
    if "workspace" in top or grid is None:
        workspace = _workspace(file, doc.require(file, "", top, "workspace"))
    else:
        workspace = Workspace(*grid.extent)   # a map's extent, unless a workspace is given
    limits.check_workspace(file, workspace)
    defaults = _robot_defaults(file, top.get("robot_defaults", {}))
    limits.check_obstacle_extent(file, obstacles, workspace)
    robots = _robots(file, doc.require(file, "", top, "robots"), defaults)
    limits.check_robots(file, robots, workspace)
    planner = _planner(file, top.get("planner", {}))
    for rid, _ in planner.free_points_of:
        if rid not in {r.id for r in robots}:
            raise ScenarioError(file, f"planner.free_points_of.{rid}", "not a robot's id")
    limits.check_planner(file, planner, workspace)

    polygons = [Polygon(poly) for poly in obstacles]
    cells = _Cells(grid, len(obstacles)) if grid is not None else None
    for i, robot in enumerate(robots):
        for pose_name in ("start", "goal"):
            _check_clearance(file, f"robots[{i}].{pose_name}", getattr(robot, pose_name),
                             robot.safety_radius, workspace, polygons, cells)
    for pose_name in ("start", "goal"):
        _check_separation(file, robots, pose_name)

    return Scenario(
        name=name,
        workspace=workspace,
        obstacles=tuple(obstacles),
        robots=tuple(robots),
        planner=planner,
        grid=grid,
    )


def _name_from_file(file: str) -> str:
    stem = Path(file).stem
    return "unnamed" if not stem or file.startswith("<") else stem


def _workspace(file: str, value: Any) -> Workspace:
    table = doc.table(file, "workspace", value, _WORKSPACE_KEYS)
    bounds = {
        key: doc.number(file, f"workspace.{key}", doc.require(file, "workspace", table, key))
        for key in _WORKSPACE_KEYS
    }
    for low, high in (("xmin", "xmax"), ("ymin", "ymax")):
        if bounds[low] >= bounds[high]:
            raise ScenarioError(
                file, f"workspace.{low}",
                f"must be < {high} ({bounds[low]!r} >= {bounds[high]!r})",
            )
    return Workspace(**bounds)


def _robot_defaults(file: str, value: Any) -> dict[str, Any]:
    table = doc.table(file, "robot_defaults", value,
                      (*ROBOT_DEFAULT_FIELDS, *ROBOT_OPTIONAL_FIELDS, *ROBOT_MODEL_FIELDS))
    return {key: _robot_field(file, f"robot_defaults.{key}", key, v) for key, v in table.items()}


def _robot_field(file: str, field: str, key: str, value: Any) -> Any:
    """One robot field, as given in [robot_defaults] or on a robot."""
    if key in ROBOT_MODEL_FIELDS:
        return _model_field(file, field, key, value)
    return doc.read(file, field, value, _ROBOT_SPECS[key])


def _model_field(file: str, field: str, key: str, value: Any) -> Any:
    """A robot's `model` (one of MOTION_MODELS) or `reverse` (a boolean)."""
    if key == "reverse":
        return doc.boolean(file, field, value)
    name = doc.string(file, field, value)
    if name not in MOTION_MODELS:
        raise ScenarioError(file, field, f"unknown motion model {doc.shown(name)}; expected one "
                                         f"of {', '.join(MOTION_MODELS)}")
    return name


def _obstacles(file: str, value: Any, base: Path | None
               ) -> tuple[list[tuple[tuple[float, float], ...]], OccupancyGrid | None]:
    """The polygons, and the occupancy grid if an entry gives one (at most one may)."""
    items = doc.array(file, "obstacles", value)
    result, grid, grid_at = [], None, None
    for i, item in enumerate(items):
        where = f"obstacles[{i}]"
        if isinstance(item, dict) and is_grid_entry(item):
            if grid is not None:
                raise ScenarioError(file, where, f"a second occupancy grid (the first is "
                                                 f"{grid_at}); merge the maps into one")
            grid, grid_at = read_grid_entry(file, where, item, base), where
            continue
        table = doc.table(file, where, item, _OBSTACLE_KEYS)
        result.append(_polygon(file, f"{where}.polygon", doc.require(file, where, table, "polygon")))
    return result, grid


def _polygon(file: str, field: str, value: Any) -> tuple[tuple[float, float], ...]:
    vertices = [
        doc.numbers(file, f"{field}[{k}]", v, 2, "a vertex [x, y]")
        for k, v in enumerate(doc.array(file, field, value))
    ]
    if len(vertices) >= 2 and vertices[0] == vertices[-1]:
        vertices.pop()  # an explicitly closed ring: the closing vertex is redundant
    if len(vertices) < 3:
        raise ScenarioError(file, field, f"needs at least 3 distinct vertices, got {len(vertices)}")
    for k in range(len(vertices)):
        if vertices[k] == vertices[k - 1]:
            raise ScenarioError(file, f"{field}[{k}]", "repeats the previous vertex")
    try:
        simple = LinearRing(vertices).is_simple and Polygon(vertices).is_valid
    except Exception as exc:  # GEOS failures on pathological coordinates
        raise ScenarioError(file, field, f"cannot be checked: {exc}") from None
    if not simple:
        raise ScenarioError(
            file, field, "not a simple polygon (edges cross or touch, or it has no area)"
        )
    return tuple(vertices)  # type: ignore[return-value]


def _robots(file: str, value: Any, defaults: dict[str, float]) -> list[Robot]:
    items = doc.array(file, "robots", value)
    if not items:
        raise ScenarioError(file, "robots", "must list at least one robot")
    robots: list[Robot] = []
    seen: dict[str, int] = {}
    for i, item in enumerate(items):
        robot = _robot(file, i, item, defaults)
        if robot.id in seen:
            raise ScenarioError(
                file, f"robots[{i}].id", f"duplicate id {robot.id!r} (also robots[{seen[robot.id]}])"
            )
        seen[robot.id] = i
        robots.append(robot)
    return robots


def _robot(file: str, i: int, value: Any, defaults: dict[str, float]) -> Robot:
    where = f"robots[{i}]"
    table = doc.table(file, where, value, _ROBOT_KEYS)
    robot_id = doc.string(file, f"{where}.id", doc.require(file, where, table, "id"))
    if not _ID_RE.fullmatch(robot_id):
        raise ScenarioError(file, f"{where}.id", f"{robot_id!r} must match [A-Za-z0-9_-]+")
    start = doc.numbers(file, f"{where}.start", doc.require(file, where, table, "start"), 3, "[x, y, heading]")
    goal = doc.numbers(file, f"{where}.goal", doc.require(file, where, table, "goal"), 3, "[x, y, heading]")

    params: dict[str, float] = {}
    source: dict[str, str] = {}  # where each parameter came from, for error messages
    for key in ROBOT_DEFAULT_FIELDS:
        if key in table:
            params[key] = doc.read(file, f"{where}.{key}", table[key], _ROBOT_SPECS[key])
            source[key] = f"{where}.{key}"
        elif key in defaults:
            params[key] = defaults[key]
            source[key] = f"robot_defaults.{key}"
        else:
            params[key] = next(f.default for f in fields(Robot) if f.name == key)
            source[key] = f"{where}.{key}"
    # absent: the Robot's default (no limit, the paper's model)
    for key in (*ROBOT_OPTIONAL_FIELDS, *ROBOT_MODEL_FIELDS):
        if key in table:
            params[key] = _robot_field(file, f"{where}.{key}", key, table[key])
            source[key] = f"{where}.{key}"
        elif key in defaults:
            params[key] = defaults[key]
            source[key] = f"robot_defaults.{key}"
    _check_robot_params(file, params, source)
    namespace = None
    if "ros_namespace" in table:
        namespace = doc.string(file, f"{where}.ros_namespace", table["ros_namespace"])
        try:
            namespace = check_namespace(namespace)
        except RosNameError as exc:
            raise ScenarioError(file, f"{where}.ros_namespace", str(exc)) from None
    return Robot(id=robot_id, start=start, goal=goal, ros_namespace=namespace,
                 **params)  # type: ignore[arg-type]


def _check_robot_params(file: str, p: dict[str, float], source: dict[str, str]) -> None:
    rules = (
        ("v_min", p["v_min"] <= p["v_max"], f"v_min ({p['v_min']!r}) > v_max ({p['v_max']!r})"),
        ("v_pref", p["v_min"] <= p["v_pref"] <= p["v_max"],
         f"v_pref ({p['v_pref']!r}) outside [v_min, v_max] = [{p['v_min']!r}, {p['v_max']!r}]"),
        ("safety_radius", p["safety_radius"] >= p["radius"],
         f"safety_radius ({p['safety_radius']!r}) < radius ({p['radius']!r})"),
    )
    for key, ok, reason in rules:
        if not ok:
            raise ScenarioError(file, source[key], reason)
    model = p.get("model", "unicycle")
    if p.get("reverse") and model != "diff-drive":
        raise ScenarioError(file, source["reverse"], f"reverse needs model = \"diff-drive\" "
                                                     f"(the {model} drives forward only)")
    if "v_reverse_max" in p:
        if not p.get("reverse"):
            raise ScenarioError(file, source["v_reverse_max"],
                                "v_reverse_max needs reverse = true")
        if p["v_reverse_max"] < p["v_min"]:
            raise ScenarioError(file, source["v_reverse_max"],
                                f"v_reverse_max ({p['v_reverse_max']!r}) < v_min "
                                f"({p['v_min']!r})")
    ramp_cap = limits.limit("ramp_s")
    for key, top, what in (("a_max", "v_max", "m/s^2"), ("alpha_max", "omega_max", "rad/s^2")):
        if key in p and not p[top] / p[key] <= ramp_cap:   # a ramp of hours, or an overflow
            raise ScenarioError(file, source[key],
                                f"{p[key]!r} {what} takes {p[top] / p[key]:.4g} s to reach "
                                f"{top} = {p[top]!r}; the limit is {limits.size_text(ramp_cap)} s")


def _planner(file: str, value: Any) -> PlannerConfig:
    table = doc.table(file, "planner", value, PLANNER_FIELDS)
    settings = {
        key: doc.read(file, f"planner.{key}", v, _planner_spec(key)) for key, v in table.items()
        if key not in ("free_points_of", "holds")
    }
    if "free_points_of" in table:
        counts = doc.table(file, "planner.free_points_of", table["free_points_of"],
                           table["free_points_of"] if isinstance(table["free_points_of"], dict)
                           else ())
        settings["free_points_of"] = tuple(sorted(
            (str(rid), doc.read(file, f"planner.free_points_of.{rid}", n, doc.between(1, 64)))
            for rid, n in counts.items()))
    if "holds" in table:
        holds = doc.table(file, "planner.holds", table["holds"],
                          table["holds"] if isinstance(table["holds"], dict) else ())
        settings["holds"] = tuple(sorted(
            (str(rid), doc.read(file, f"planner.holds.{rid}", t, doc.NON_NEGATIVE))
            for rid, t in holds.items()))
    config = PlannerConfig(**settings)
    if config.weight_min > config.weight_max:
        field = "planner.weight_min" if "weight_min" in settings else "planner.weight_max"
        raise ScenarioError(
            file, field, f"weight_min ({config.weight_min!r}) > weight_max ({config.weight_max!r})"
        )
    return config


# --------------------------------------------------------------------------- geometry


class _Cells:
    """An occupancy grid's blocked cells, for the poses' clearance (the `k` of obstacles[k])."""

    def __init__(self, grid: OccupancyGrid, k: int):
        self.grid, self.k = grid, k
        self.distance = BlockedCells(grid).distance


def _check_clearance(
    file: str,
    field: str,
    pose: tuple[float, ...],
    rho: float,
    ws: Workspace,
    polygons: list[Polygon],
    cells: _Cells | None = None,
) -> None:
    x, y = pose[0], pose[1]
    walls = {"xmin": x - ws.xmin, "xmax": ws.xmax - x, "ymin": y - ws.ymin, "ymax": ws.ymax - y}
    wall, gap = min(walls.items(), key=lambda kv: kv[1])
    if gap < 0:
        raise ScenarioError(file, field, f"({x!r}, {y!r}) is outside the workspace (beyond {wall})")
    if gap < rho - _CLEARANCE_EPS:
        raise ScenarioError(
            file, field,
            f"({x!r}, {y!r}) is {gap:.6g} m from the wall {wall}, closer than rho = {rho!r}",
        )
    point = Point(x, y)
    for k, polygon in enumerate(polygons):
        distance = point.distance(polygon)  # 0 inside the polygon
        if distance < rho - _CLEARANCE_EPS:
            raise ScenarioError(
                file, field,
                f"({x!r}, {y!r}) is {distance:.6g} m from obstacles[{k}], closer than rho = {rho!r}",
            )
    if cells is not None:
        distance = max(0.0, float(cells.distance(np.array([[x, y]]))[0]))
        if distance < rho - _CLEARANCE_EPS:
            where = ("inside a blocked cell of the map" if distance == 0 else
                     f"{distance:.6g} m from a blocked cell of the map")
            raise ScenarioError(file, field, f"({x!r}, {y!r}) is {where} (obstacles[{cells.k}]), "
                                             f"closer than rho = {rho!r}")


def _check_separation(file: str, robots: list[Robot], pose_name: str) -> None:
    for j, b in enumerate(robots):
        pb = getattr(b, pose_name)
        for i in range(j):
            a = robots[i]
            pa = getattr(a, pose_name)
            distance = math.hypot(pa[0] - pb[0], pa[1] - pb[1])
            needed = a.safety_radius + b.safety_radius
            if distance < needed - _CLEARANCE_EPS:
                raise ScenarioError(
                    file, f"robots[{j}].{pose_name}",
                    f"{distance:.6g} m from robots[{i}].{pose_name} ({a.id!r}), "
                    f"closer than rho_i + rho_j = {needed:.6g}",
                )
