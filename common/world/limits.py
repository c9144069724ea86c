"""How large an input may be, and the checks that refuse it before anything is allocated.

Every limit below is documented in docs/formats.md (Limits), with what it protects. A check
raises `LimitError(field, reason)`, the reason naming the quantity, its size and the limit
("v_min 1e-06 m/s makes the time grid 4.2e9 instants; the limit is 1e7"); the scenario checks
raise `ScenarioError` directly. Every caller turns these into its own exit-2 refusal.

`MAPP_LIMITS="name=value,..."` raises (or lowers) a limit for one process, for a machine with
more memory or a test; the names are those of `LIMITS`.
"""
from __future__ import annotations

import math
import os
import stat
from dataclasses import dataclass
from typing import Any, Iterable

from common.world.document import ScenarioError, shown as short


@dataclass(frozen=True)
class Limit:
    value: float
    what: str       # the quantity as messages name it
    unit: str = ""


LIMITS: dict[str, Limit] = {
    # files, checked before they are read
    "scenario_file_bytes": Limit(16 << 20, "a scenario file", "bytes"),
    "plan_file_bytes": Limit(64 << 20, "a plan file", "bytes"),
    "yaml_file_bytes": Limit(4 << 20, "a YAML file", "bytes"),
    "image_file_bytes": Limit(256 << 20, "a map image", "bytes"),
    # parsed documents
    "nesting_depth": Limit(32, "nesting", "levels"),
    "integer_digits": Limit(19, "an integer", "digits"),
    "list_items": Limit(1_000_000, "a list", "items"),
    # scenarios
    "robots": Limit(1000, "the team", "robots"),
    "obstacles": Limit(10_000, "the obstacles", "polygons"),
    "obstacle_vertices": Limit(100_000, "the obstacles' outlines", "vertices"),
    "workspace_m": Limit(10_000.0, "the workspace", "m across"),
    "speed_m_s": Limit(100.0, "a speed", "m/s"),
    # a_max and alpha_max: how long a ramp from rest to the top speed (v_max / a_max) or turn
    # rate (omega_max / alpha_max) may last; the plan's timing and the execution grow with it
    "ramp_s": Limit(60.0, "a speed ramp", "s"),
    # plans
    "control_points": Limit(1000, "a curve", "control points"),
    "degree": Limit(10, "a curve's degree"),
    # maps
    "map_cells": Limit(25_000_000, "the map", "cells"),
    "plain_pgm_pixels": Limit(4_000_000, "a plain (P2, text) PGM image", "pixels"),
    "map_outline_edges": Limit(100_000, "the outline of the map's blocked cells", "cell edges"),
    # `mapp run`'s worker processes on this machine (coordinator.local.workers_problem)
    "local_worker_bytes": Limit(200 << 20, "a local worker process", "bytes"),
    # what a run or a check allocates (common.planner.sizes, common.plans.validate)
    "time_samples": Limit(10_000_000, "the planner's time grid", "instants"),
    "robot_instants": Limit(30_000_000, "the planner's positions of all robots",
                            "robots x instants"),
    "seed_plan_positions": Limit(20_000_000, "the seed plan's conflict table",
                                 "options x instants"),
    "dense_instants": Limit(200_000_000, "the dense check's time grid", "instants"),
    "dense_robot_instants": Limit(1_000_000_000, "the dense check's positions",
                                  "robots x instants"),
    "dense_clearance_work": Limit(2_000_000_000, "the dense check's clearance",
                                  "samples x obstacle edges"),
    "tracked_robot_steps": Limit(10_000_000, "the tracked execution's record",
                                 "robots x steps"),
    "tracked_pair_steps": Limit(2_000_000_000, "the tracked execution's separation check",
                                "pairs x steps"),
}


class LimitError(ValueError):
    """An input beyond a limit, or a path that is not a readable file: `field` and `reason`."""

    def __init__(self, field: str, reason: str):
        super().__init__(field, reason)
        self.field = field
        self.reason = reason

    def __str__(self) -> str:
        return f"{self.field}: {self.reason}"


def _overrides() -> dict[str, float]:
    out = {}
    for item in filter(None, os.environ.get("MAPP_LIMITS", "").split(",")):
        name, _, value = item.partition("=")
        try:
            out[name.strip()] = float(value)
        except ValueError:
            pass
    return out


def limit(name: str) -> float:
    """The value of limit `name` (MAPP_LIMITS may change it)."""
    return _overrides().get(name, LIMITS[name].value)


def size_text(x: float) -> str:
    """A size as people read it: 12,000 or 4.2e9."""
    if x < 1e6 and float(x).is_integer():
        return f"{int(x):,}"
    if x < 1e6:
        return f"{x:.3g}"
    if isinstance(x, int) and x >= 1e300:   # beyond a float (a header of 400 digits)
        digits, exponent = str(x), len(str(x)) - 1
        head = int(digits[:2]) + (digits[2] >= "5")   # two digits, rounded
        if head == 100:
            head, exponent = 10, exponent + 1
        return f"{head // 10}.{head % 10}e{exponent}".replace(".0e", "e")
    mantissa, exponent = f"{x:.1e}".split("e")
    return f"{mantissa.rstrip('0').rstrip('.')}e{int(exponent)}"


def exceeded(name: str, size: float, cause: str = "", verb: str = "makes") -> str | None:
    """The reason why `size` of quantity `name` is refused, or None within the limit:
    "{cause} {verb} {quantity} {size}; the limit is {limit}"."""
    cap = limit(name)
    if size <= cap:
        return None
    spec = LIMITS[name]
    unit = f" {spec.unit}" if spec.unit else ""
    lead = f"{cause} {verb} {spec.what}" if cause else f"{spec.what}:"
    return f"{lead} {size_text(size)}{unit}; the limit is {size_text(cap)}"


def check(name: str, size: float, field: str, cause: str = "") -> None:
    reason = exceeded(name, size, cause)
    if reason:
        raise LimitError(field, reason)


# --------------------------------------------------------------------------- files


def read_file(path: str | os.PathLike, name: str) -> bytes:
    """The bytes of a regular file of at most limit `name` bytes. A FIFO, a device or a folder
    is refused before anything is read (opened without blocking, so a FIFO does not wait for
    a writer), as is a file beyond the limit; OSError as open and read raise it."""
    fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            raise LimitError("<file>", f"is {_kind(info.st_mode)}, not a regular file")
        cap = int(limit(name))
        check(name, info.st_size, "<file>")
        os.set_blocking(fd, True)
        with os.fdopen(fd, "rb", closefd=False) as f:
            data = f.read(cap + 1)   # a file that grows meanwhile, or /proc's size 0
        check(name, len(data), "<file>")
        return data
    finally:
        os.close(fd)


def _kind(mode: int) -> str:
    if stat.S_ISDIR(mode):
        return "a folder"
    if stat.S_ISFIFO(mode):
        return "a FIFO (named pipe)"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device"
    if stat.S_ISSOCK(mode):
        return "a socket"
    return "not a file"


# --------------------------------------------------------------------------- documents


def check_document(data: Any) -> None:
    """Refuse a parsed document (JSON, TOML, YAML) nested deeper than `nesting_depth`, with a
    list longer than `list_items` or an integer longer than `integer_digits`: what the
    readers after it would otherwise meet as a RecursionError, a MemoryError or an
    OverflowError. Iterative, so any depth the parser accepted can be walked; a field's path
    is only spelt out for the one refused."""
    depth_cap, items_cap = limit("nesting_depth"), limit("list_items")
    int_cap = 10 ** int(limit("integer_digits"))
    # (node, key, parent record, depth): floats and strings, most of a document, are skipped
    stack: list[tuple] = [(data, None, None, 0)]
    while stack:
        record = stack.pop()
        node, depth = record[0], record[3]
        if isinstance(node, int) and not isinstance(node, bool):
            if abs(node) >= int_cap:
                raise LimitError(_path(record), f"an integer of {size_text(_digits(node))} "
                                 f"digits; the limit is {int(limit('integer_digits'))} digits")
            continue
        if not isinstance(node, (dict, list, tuple)):
            continue   # the root itself may be a scalar
        if depth >= depth_cap:
            raise LimitError(_path(record), f"the document is nested deeper than "
                                            f"{int(depth_cap)} levels (the limit)")
        if isinstance(node, dict):
            pairs: Iterable = node.items()
        else:
            if len(node) > items_cap:
                raise LimitError(_path(record), exceeded("list_items", len(node)))
            pairs = enumerate(node)
        stack.extend((value, key, record, depth + 1) for key, value in pairs
                     if isinstance(value, (dict, list, tuple, int)))


def _path(record: tuple) -> str:
    """The dotted path (robots[2].start) of a record of check_document."""
    keys = []
    while record[2] is not None:
        keys.append((record[1], isinstance(record[2][0], dict)))
        record = record[2]
    text = ""
    for key, named in reversed(keys):
        text = (f"{text}.{key}" if text else str(key)) if named else f"{text}[{key}]"
    return text or "<root>"


def _digits(n: int) -> int:
    """Decimal digits of |n| without converting it to text (which Python limits)."""
    return max(1, math.ceil(abs(n).bit_length() * math.log10(2)))


# --------------------------------------------------------------------------- scenarios


def check_scenario_sizes(file: str, top: dict) -> None:
    """Count robots, obstacles and outline vertices of a parsed scenario before any of them
    is read (a malformed entry is left to the section readers)."""
    robots = top.get("robots")
    if isinstance(robots, list):
        _refuse(file, "robots", exceeded("robots", len(robots)))
    obstacles = top.get("obstacles")
    if not isinstance(obstacles, list):
        return
    _refuse(file, "obstacles", exceeded("obstacles", len(obstacles)))
    total = 0
    for i, item in enumerate(obstacles):
        polygon = item.get("polygon") if isinstance(item, dict) else None
        if isinstance(polygon, list):
            total += len(polygon)
            _refuse(file, f"obstacles[{i}].polygon", exceeded(
                "obstacle_vertices", total, f"obstacles[0..{i}]" if i else "this polygon"))


def check_workspace(file: str, ws) -> None:
    """A workspace no robot team has: wider or higher than `workspace_m`."""
    cap = limit("workspace_m")
    for key, side, size in (("xmax", "width", ws.width), ("ymax", "height", ws.height)):
        if size > cap:
            raise ScenarioError(file, f"workspace.{key}",
                                f"a {side} of {size_text(size)} m is more than any robot team "
                                f"covers (lengths are metres); the limit is {size_text(cap)} m")


def check_obstacle_extent(file: str, obstacles, ws) -> None:
    """Obstacle vertices farther outside the workspace than it may be wide: a unit or sign
    mistake, and coordinates whose squares would overflow the distance computations."""
    reach = limit("workspace_m")
    for i, polygon in enumerate(obstacles):
        for k, (x, y) in enumerate(polygon):
            out = max(ws.xmin - x, x - ws.xmax, ws.ymin - y, y - ws.ymax)
            if out > reach:
                raise ScenarioError(file, f"obstacles[{i}].polygon[{k}]",
                                    f"({short(x)}, {short(y)}) lies {size_text(out)} m outside "
                                    f"the workspace; the limit is {size_text(reach)} m")


HEADING_LIMIT = 2 * math.pi


def check_robots(file: str, robots, ws) -> None:
    """Headings in radians within [-2 pi, 2 pi], speeds no robot has, and a robot that cannot
    fit in the workspace."""
    speed_cap = limit("speed_m_s")
    for i, r in enumerate(robots):
        where = f"robots[{i}]"
        for name, pose in (("start", r.start), ("goal", r.goal)):
            if abs(pose[2]) > HEADING_LIMIT + 1e-9:
                hint = (f" ({short(pose[2])} deg would be {math.radians(pose[2]):.6g} rad)"
                        if abs(pose[2]) <= 720 else "")
                raise ScenarioError(file, f"{where}.{name}",
                                    f"heading {short(pose[2])} is outside [-2 pi, 2 pi]: angles "
                                    f"are radians{hint}")
        if r.v_max > speed_cap:
            raise ScenarioError(file, f"{where}.v_max",
                                f"{short(r.v_max)} m/s is faster than any robot; the limit is "
                                f"{size_text(speed_cap)} m/s")
        room = min(ws.width, ws.height)
        if 2 * r.safety_radius > room:
            raise ScenarioError(file, f"{where}.safety_radius",
                                f"{short(r.safety_radius)} m: a robot of this safety radius "
                                f"does not fit in the {ws.width:g} x {ws.height:g} m workspace")


def check_planner(file: str, config, ws) -> None:
    """Planner settings whose size has no sense in this workspace (and whose products would
    overflow): a free point's move per epoch beyond the workspace's extent."""
    extent = max(ws.width, ws.height)
    if config.displacement_bound > extent:
        raise ScenarioError(file, "planner.displacement_bound",
                            f"{short(config.displacement_bound)} m is more than the workspace's "
                            f"extent ({extent:g} m), the most a free point can usefully move")
    for name in ("initial_spread", "restart_spread"):
        value = getattr(config, name)
        if value * config.displacement_bound > 10 * extent:
            raise ScenarioError(file, f"planner.{name}",
                                f"{short(value)} displacement bounds = "
                                f"{size_text(value * config.displacement_bound)} m is more than "
                                f"10 x the workspace's extent ({extent:g} m)")


def _refuse(file: str, field: str, reason: str | None) -> None:
    if reason:
        raise ScenarioError(file, field, reason)
