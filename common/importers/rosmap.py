"""ROS occupancy maps (the nav2 map_server's YAML + PGM) as scenarios.

The cells are classified the way nav2's map_server does (`nav2_map_server/src/map_io.cpp`,
loadMapFromFile): with shade = pixel / maxval and occ = shade if negate else 1 - shade,
a cell is occupied if occ > occupied_thresh, free if occ < free_thresh, else unknown (trinary
and scale modes; in raw mode the pixel is the occupancy in percent, compared with the
thresholds times 100). Two departures, both towards safety:

- map_saver writes unknown cells as shade 205 but, by default, free_thresh 0.25, and
  1 - 205/255 = 0.196 < 0.25, so map_server reads its own unknown cells back as free. Here a
  trinary, non-negated pixel of exactly 205 (in 8 bits) stays unknown; `exact_thresholds`
  follows map_server instead.
- scale mode's in-between cells (occupancy 1-99 %) are treated like unknown ones.

Unknown cells are obstacles unless `unknown="free"`. Blocked cells become the union of their
squares (exact, in cell units), simplified with a tolerance of half a cell (the obstacle
outline moves by at most that much, inwards or outwards), and each polygon with holes is cut
into simple polygons by vertical lines through its holes: a free region enclosed by an
obstacle stays free (the scenario format has no holes). The image's row 0 is the top, so
`origin` is the lower-left corner of the lower-left cell; the map's extent is the workspace.
A non-zero origin yaw is refused: the workspace is an axis-aligned box.

The robots are the team file's as given (`[robot_defaults]`, `[[robots]]`): without a `model`
field they are the paper's forward-only unicycles; a team of robots that turn on the spot sets
`model = "diff-drive"` (and `reverse`) there, like every other robot field.
"""
from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import shapely
from shapely.geometry import LineString, MultiPolygon, Polygon
from shapely.ops import split

from common.importers import ImportFormatError
from common.importers.image import read_image
from common.importers.yaml_in import number, numbers, read_yaml, require
from common.world import limits
from common.world.occupancy import FREE, OCCUPIED, UNKNOWN, OccupancyGrid

MODES = ("trinary", "scale", "raw")
SAVER_UNKNOWN = 205   # the shade map_saver gives unknown cells
_FINEST = 1e-6   # m, the smallest cell
_ROBOTS_KEYS = ("name", "robot_defaults", "robots", "planner")


def read_map(path: Path, *, exact_thresholds: bool = False):
    """The map's cells (H, W) of FREE/OCCUPIED/UNKNOWN, row 0 at the top, and its metadata."""
    file = str(path)
    meta = read_yaml(path)
    image = require(file, "", meta, "image")
    if not isinstance(image, str) or not image:
        raise ImportFormatError(file, "image", "must be a file name")
    resolution = number(file, "resolution", require(file, "", meta, "resolution"))
    if not resolution >= _FINEST:   # the scenario keeps 1e-9 m: cells stay apart in it
        raise ImportFormatError(file, "resolution", f"must be at least {_FINEST:g} m (a "
                                                    f"micrometre), got {resolution!r}")
    ox, oy, yaw = numbers(file, "origin", require(file, "", meta, "origin"), (3,))
    if yaw != 0:
        raise ImportFormatError(file, "origin[2]", f"yaw {yaw!r} is not 0: a rotated map has no "
                                "axis-aligned workspace; rotate the image and set the yaw to 0")
    occ_th = number(file, "occupied_thresh", require(file, "", meta, "occupied_thresh"))
    free_th = number(file, "free_thresh", require(file, "", meta, "free_thresh"))
    if not 0 <= free_th < occ_th <= 1:
        raise ImportFormatError(file, "free_thresh", f"need 0 <= free_thresh < occupied_thresh "
                                f"<= 1, got {free_th!r} and {occ_th!r}")
    negate = meta.get("negate", 0)
    if negate not in (0, 1, True, False):
        raise ImportFormatError(file, "negate", f"must be 0 or 1, got {negate!r}")
    mode = meta.get("mode", "trinary")
    if mode not in MODES:
        raise ImportFormatError(file, "mode", f"must be one of {', '.join(MODES)}, got {mode!r}")
    image_path = Path(image) if Path(image).is_absolute() else path.parent / image
    shade, opacity = read_image(image_path)
    extent = resolution * max(shade.shape)
    if extent > limits.limit("workspace_m"):
        raise ImportFormatError(file, "resolution", f"{resolution:g} m cells make the map "
                                f"{extent:.6g} m across; the limit is "
                                f"{limits.size_text(limits.limit('workspace_m'))} m")
    if opacity is not None and mode == "trinary":
        shade = 0.75 * shade + 0.25 * opacity   # map_server averages opacity in as a channel
    if mode == "raw":
        percent = np.rint(shade * 255)
        cells = np.full(shade.shape, UNKNOWN, dtype=np.int8)
        known = percent <= 100
        cells[known & (percent > 100 * occ_th)] = OCCUPIED
        cells[known & (percent < 100 * free_th)] = FREE
    else:
        occ = shade if negate else 1.0 - shade
        cells = np.full(shade.shape, UNKNOWN, dtype=np.int8)
        cells[occ > occ_th] = OCCUPIED
        cells[occ < free_th] = FREE
        if mode == "trinary" and not negate and not exact_thresholds:
            cells[np.rint(shade * 255) == SAVER_UNKNOWN] = UNKNOWN
        if mode == "scale" and opacity is not None:
            cells[opacity < 1.0] = UNKNOWN
    info = {"image": str(image_path), "resolution": resolution, "origin": (ox, oy),
            "mode": mode, "negate": bool(negate), "occupied_thresh": occ_th,
            "free_thresh": free_th}
    return cells, info


def check_outline(file: str, blocked: np.ndarray) -> None:
    """Refuse a map whose blocked cells' outline has more unit cell edges than the limit,
    before the union of its cells (whose time grows faster than the edges: a 200 x 200
    checkerboard's 80,000 took 25 s, 2026-12-22 on a loaded machine)."""
    padded = np.pad(blocked, 1)
    edges = (np.count_nonzero(padded[:, 1:] != padded[:, :-1])
             + np.count_nonzero(padded[1:, :] != padded[:-1, :]))
    reason = limits.exceeded("map_outline_edges", edges)
    if reason:
        raise ImportFormatError(file, "image", f"{reason}: a map this intricate (speckles, "
                                "noise) is refused; clean or coarsen it (fewer, larger cells)")


def blocked_polygons(blocked: np.ndarray) -> list[Polygon]:
    """Simple polygons, in cell units with y up, covering the blocked cells (row 0 on top)."""
    height = blocked.shape[0]
    boxes = []
    for row in range(height):
        line = np.concatenate(([False], blocked[row], [False])).astype(np.int8)
        edges = np.flatnonzero(np.diff(line))
        y0 = height - 1 - row
        for c0, c1 in zip(edges[::2], edges[1::2]):
            boxes.append((c0, y0, c1, y0 + 1))
    if not boxes:
        return []
    b = np.array(boxes, dtype=float)
    union = shapely.union_all(shapely.box(b[:, 0], b[:, 1], b[:, 2], b[:, 3]))
    union = union.simplify(0.5, preserve_topology=True)
    parts = list(union.geoms) if isinstance(union, MultiPolygon) else [union]
    result = []
    for poly in parts:
        result += _without_holes(shapely.normalize(poly))
    return [p for p in result if p.area > 0]


def _without_holes(poly: Polygon) -> list[Polygon]:
    """Cut a polygon with holes into simple polygons by vertical lines through the holes."""
    done, todo = [], [poly]
    while todo:
        p = todo.pop()
        if not p.interiors:
            done.append(p)
            continue
        hole = Polygon(p.interiors[0])
        x = hole.representative_point().x   # strictly inside the hole: the cut opens it
        _, miny, _, maxy = p.bounds
        pieces = split(p, LineString([(x, miny - 1), (x, maxy + 1)]))
        polys = [g for g in pieces.geoms if isinstance(g, Polygon)]
        if len(polys) < 2:
            raise RuntimeError("cannot cut a map obstacle around its hole")  # not expected
        todo += polys
    return done


CELLS = ("reference", "inline", "polygons")   # how the scenario holds the map's cells


def import_rosmap(map_path: str | Path, robots_path: str | Path, *, unknown: str = "obstacle",
                  exact_thresholds: bool = False, cells: str = "reference",
                  out_dir: str | Path = "."):
    """The scenario document of a nav2 map with the robots of a TOML file, and the notes.

    `cells`: "reference" (the default) keeps the map where it is, the scenario naming its YAML
    (relative to `out_dir`, the folder the scenario is written to); "inline" copies the cells
    into the scenario (compact form); "polygons" traces the blocked cells' outline as
    polygons, as mapp did before it planned on grids (simplified to within half a cell)."""
    if cells not in CELLS:
        raise ValueError(f"cells must be one of {CELLS}")
    map_path, robots_path = Path(map_path), Path(robots_path)
    grid, info = read_map(map_path, exact_thresholds=exact_thresholds)
    team = _read_robots(robots_path)
    blocked = grid == OCCUPIED
    if unknown == "obstacle":
        blocked |= grid == UNKNOWN
    res = info["resolution"]
    ox, oy = info["origin"]
    height, width = grid.shape
    if cells == "polygons":   # the traced outline's size, before it is traced
        check_outline(str(map_path), blocked)

    def world(x: float, y: float) -> list[float]:
        return [round(ox + res * x, 9), round(oy + res * y, 9)]

    obstacles = _obstacles(map_path, grid, info, blocked, world, cells=cells, unknown=unknown,
                           exact_thresholds=exact_thresholds, out_dir=Path(out_dir))
    doc = {"name": team.get("name", map_path.stem),
           "workspace": {"xmin": world(0, 0)[0], "ymin": world(0, 0)[1],
                         "xmax": world(width, height)[0], "ymax": world(width, height)[1]}}
    for key in ("robot_defaults", "planner"):
        if key in team:
            doc[key] = team[key]
    doc["obstacles"] = obstacles
    doc["robots"] = team["robots"]
    counts = {name: int((grid == v).sum()) for name, v in
              (("occupied", OCCUPIED), ("free", FREE), ("unknown", UNKNOWN))}
    header = [
        f"Imported from the ROS map {map_path.name} ({Path(info['image']).name}, {width} x "
        f"{height} cells of {res:g} m, mode {info['mode']}, negate {int(info['negate'])}, "
        f"thresholds {info['occupied_thresh']:g}/{info['free_thresh']:g}) by `mapp import rosmap`,",
        f"robots from {robots_path.name}.",
        f"Cells: {counts['occupied']} occupied, {counts['unknown']} unknown, {counts['free']} free; "
        f"unknown cells are {'obstacles' if unknown == 'obstacle' else 'free'}"
        + ("" if exact_thresholds or info["mode"] != "trinary" or info["negate"] else
           f"; shade {SAVER_UNKNOWN} (map_saver's unknown) counts as unknown whatever the thresholds")
        + ".",
        _obstacles_note(cells, obstacles, res, map_path),
        "Workspace: the map's extent (origin = lower-left corner of the image).",
    ]
    return doc, header


def _obstacles(map_path: Path, grid, info, blocked, world, *, cells: str, unknown: str,
               exact_thresholds: bool, out_dir: Path) -> list[dict]:
    if cells == "reference":
        entry = {"map": _relative(map_path, out_dir), "unknown": unknown}
        if exact_thresholds:
            entry["exact_thresholds"] = True
        return [entry]
    if cells == "inline":
        return [OccupancyGrid(grid, info["resolution"], info["origin"], unknown).to_document()]
    out = []
    for poly in blocked_polygons(blocked):
        ring = [world(x, y) for x, y in poly.exterior.coords[:-1]]
        ring = [v for k, v in enumerate(ring) if v != ring[k - 1]]
        out.append({"polygon": ring})
    return out


def _relative(path: Path, folder: Path) -> str:
    """`path` as the scenario written in `folder` names it: relative where they share a root."""
    import os
    try:
        return Path(os.path.relpath(path.resolve(), folder.resolve())).as_posix()
    except ValueError:   # another drive (Windows)
        return path.resolve().as_posix()


def _obstacles_note(cells: str, obstacles: list[dict], res: float, map_path: Path) -> str:
    if cells == "reference":
        return (f"Obstacles: the map's cells themselves, read from {map_path.name} whenever the "
                "scenario is loaded (planned and checked exactly against the blocked cells).")
    if cells == "inline":
        return ("Obstacles: the map's cells themselves, copied in (planned and checked exactly "
                "against the blocked cells).")
    vertices = sum(len(o["polygon"]) for o in obstacles)
    return (f"Obstacles: {len(obstacles)} polygons, {vertices} vertices: the blocked cells' "
            f"outline simplified to within half a cell ({res / 2:g} m, inwards or outwards); "
            "free regions enclosed by an obstacle stay free (the obstacle is cut into simple "
            "polygons around them).")


def _read_robots(path: Path) -> dict:
    file = str(path)
    try:
        data = tomllib.loads(limits.read_file(path, "scenario_file_bytes").decode("utf-8-sig"))
        limits.check_document(data)
    except limits.LimitError as exc:
        raise ImportFormatError(file, exc.field, exc.reason) from None
    except FileNotFoundError:
        raise ImportFormatError(file, "<file>", "no such file") from None
    except OSError as exc:
        raise ImportFormatError(file, "<file>", f"cannot read file: {exc.strerror or exc}") from None
    except RecursionError:
        raise ImportFormatError(file, "<file>", "invalid TOML: nested too deeply") from None
    except (UnicodeDecodeError, ValueError) as exc:   # TOMLDecodeError is a ValueError
        raise ImportFormatError(file, "<file>", f"invalid TOML: {exc}") from None
    for key in data:
        if key not in _ROBOTS_KEYS:
            raise ImportFormatError(file, key, f"unknown key (allowed: {', '.join(_ROBOTS_KEYS)}; "
                                               "the map gives workspace and obstacles)")
    if "robots" not in data:
        raise ImportFormatError(file, "robots", "missing required field")
    return data
