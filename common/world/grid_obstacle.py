"""The occupancy-grid obstacle entry of a scenario document (docs/formats.md), in its three
forms, read into an `OccupancyGrid`:

* a reference to a nav2 map_server map: ``{map = "warehouse.yaml"}`` (relative to the scenario
  file), with ``unknown`` ("obstacle", the default, or "free") and ``exact_thresholds`` (read
  shade 205 by the thresholds, as map_server does; common.importers.rosmap);
* the cells inline, a row of characters per map row, top row first: ``{grid = {origin = [x, y],
  resolution = r, rows = ["..##", ...]}}`` ('.' free, '#' occupied, '?' unknown);
* the compact form plan files and the wire carry: ``{grid = {origin, resolution, width, height,
  encoding = "zlib+base64", data = "..."}}``, the cell codes (0 free, 1 occupied, 2 unknown)
  row by row from the top, compressed.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from common.importers import ImportFormatError
from common.world import document as doc
from common.world import limits
from common.world.document import ScenarioError
from common.world.occupancy import ENCODING, ROW_CODES, UNKNOWN_RULES, OccupancyGrid, decode_cells

MAP_KEYS = ("map", "unknown", "exact_thresholds")
GRID_KEYS = ("origin", "resolution", "rows", "width", "height", "encoding", "data", "unknown")


def is_grid_entry(table: dict) -> bool:
    return "map" in table or "grid" in table


def read_grid_entry(file: str, where: str, table: dict, base: Path | None) -> OccupancyGrid:
    """The grid of obstacle entry `where` (a table with `map` or `grid`); `base` is the folder
    a relative map path is read from (None for a document without a file)."""
    if "map" in table:
        return _map_reference(file, where, doc.table(file, where, table, MAP_KEYS), base)
    doc.table(file, where, table, ("grid",))
    return _inline(file, f"{where}.grid", doc.table(file, f"{where}.grid", table["grid"],
                                                     GRID_KEYS))


def _unknown_rule(file: str, field: str, table: dict) -> str:
    rule = doc.string(file, field, table.get("unknown", "obstacle"))
    if rule not in UNKNOWN_RULES:
        raise ScenarioError(file, field, f"must be one of {', '.join(UNKNOWN_RULES)}, got {rule!r}")
    return rule


def _map_reference(file: str, where: str, table: dict, base: Path | None) -> OccupancyGrid:
    from common.importers.rosmap import read_map

    name = doc.string(file, f"{where}.map", table["map"])
    path = Path(name)
    if not path.is_absolute():
        if base is None:
            raise ScenarioError(file, f"{where}.map", f"{name!r} is relative, but the document "
                                                      "has no folder to read it from")
        path = base / path
    rule = _unknown_rule(file, f"{where}.unknown", table)
    exact = doc.boolean(file, f"{where}.exact_thresholds", table.get("exact_thresholds", False))
    try:
        cells, info = read_map(path, exact_thresholds=exact)
    except ImportFormatError as exc:
        raise ScenarioError(file, f"{where}.map", f"{exc}") from None
    _check_size(file, f"{where}.map", cells.shape[1], cells.shape[0])
    return OccupancyGrid(cells, info["resolution"], tuple(info["origin"]), rule, str(path))


def _inline(file: str, where: str, table: dict) -> OccupancyGrid:
    origin = doc.numbers(file, f"{where}.origin", doc.require(file, where, table, "origin"), 2,
                         "[x, y] of the lower-left corner")
    resolution = doc.read(file, f"{where}.resolution",
                          doc.require(file, where, table, "resolution"), doc.POSITIVE)
    rule = _unknown_rule(file, f"{where}.unknown", table)
    if "rows" in table:
        for key in ("width", "height", "encoding", "data"):
            if key in table:
                raise ScenarioError(file, f"{where}.{key}", "not with `rows` (the rows give the "
                                                           "cells and their size)")
        cells = _rows(file, f"{where}.rows", table["rows"])
    else:
        cells = _encoded(file, where, table)
    return OccupancyGrid(cells, resolution, origin, rule)  # type: ignore[arg-type]


def _rows(file: str, field: str, value: Any) -> np.ndarray:
    rows = doc.array(file, field, value)
    if not rows:
        raise ScenarioError(file, field, "must hold at least one row")
    width = None
    codes = np.full(256, -1, dtype=np.int16)
    for ch, code in ROW_CODES.items():
        codes[ord(ch)] = code
    out = []
    for k, row in enumerate(rows):
        text = doc.string(file, f"{field}[{k}]", row)
        if width is None:
            width = len(text)
            if not width:
                raise ScenarioError(file, f"{field}[{k}]", "must not be empty")
            _check_size(file, field, width, len(rows))
        if len(text) != width:
            raise ScenarioError(file, f"{field}[{k}]", f"{len(text)} cells, the first row has "
                                                       f"{width}")
        raw = np.frombuffer(text.encode("utf-8"), dtype=np.uint8)
        row_codes = codes[raw] if len(raw) == width else np.full(width, -1)
        if (row_codes < 0).any():
            bad = next(c for c in text if c not in ROW_CODES)
            raise ScenarioError(file, f"{field}[{k}]", f"{bad!r} is not a cell ('.' free, "
                                                       "'#' occupied, '?' unknown)")
        out.append(row_codes.astype(np.int8))
    return np.stack(out)


def _encoded(file: str, where: str, table: dict) -> np.ndarray:
    width = doc.read(file, f"{where}.width", doc.require(file, where, table, "width"),
                     doc.at_least(1))
    height = doc.read(file, f"{where}.height", doc.require(file, where, table, "height"),
                      doc.at_least(1))
    _check_size(file, where, width, height)
    encoding = doc.string(file, f"{where}.encoding", doc.require(file, where, table, "encoding"))
    if encoding != ENCODING:
        raise ScenarioError(file, f"{where}.encoding", f"must be {ENCODING!r} (or give `rows`), "
                                                       f"got {encoding!r}")
    data = doc.string(file, f"{where}.data", doc.require(file, where, table, "data"))
    try:
        return decode_cells(data, width, height)
    except ValueError as exc:
        raise ScenarioError(file, f"{where}.data", str(exc)) from None


def _check_size(file: str, field: str, width: int, height: int) -> None:
    # limit map_cells (5000 x 5000): the planner's lattice and trees stay < 1 GB
    reason = limits.exceeded("map_cells", width * height, f"{width} x {height} cells")
    if reason:
        raise ScenarioError(file, field, reason)
