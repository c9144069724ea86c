"""Occupancy grids as obstacles: a map's cells, and the exact distance to its blocked ones.

A grid is what nav2's map_server serves: square cells of side `resolution`, the lower-left
corner of the lower-left cell at `origin`, each cell FREE, OCCUPIED or UNKNOWN. Unknown cells
count as blocked unless the grid's `unknown` rule is "free". The blocked region is the union
of the blocked cells' closed squares, and clearance is the exact Euclidean distance to it: no
outline is traced, so no polygon simplification moves a wall.

Two exact computations, both linear in the cells:

* `corner_distances`: at the cell corners (and at any lattice that refines them), the nearest
  point of a closed square to a lattice point is itself a lattice point (clamping an integer
  into [i, i + 1] gives i, i + 1 or the integer), hence a corner of a blocked cell, so one
  Euclidean distance transform of the blocked corners is exact there. The same transform of
  the free corners gives the depth inside blocked space.
* `BlockedCells.distance`: at any point, the distance to the nearest blocked square, from a
  k-d tree of the squares on the blocked region's border (a point outside it is nearest to
  one of those) and the squares' own distance formula.
"""
from __future__ import annotations

import base64
import hashlib
import zlib
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np


FREE, OCCUPIED, UNKNOWN = 0, 1, 2   # a cell's code
UNKNOWN_RULES = ("obstacle", "free")
ROW_CODES = {".": FREE, "#": OCCUPIED, "?": UNKNOWN}   # the inline `rows` form
ENCODING = "zlib+base64"                                 # the compact `data` form


@dataclass(frozen=True, eq=False)
class OccupancyGrid:
    """A map's cells (H, W) of FREE/OCCUPIED/UNKNOWN, row 0 at the top as in its image."""

    cells: np.ndarray
    resolution: float
    origin: tuple[float, float]
    unknown: str = "obstacle"      # unknown cells are "obstacle" or "free"
    source: str | None = field(default=None, compare=False)   # the map file, for the record

    def __post_init__(self):
        cells = np.ascontiguousarray(self.cells, dtype=np.int8)
        cells.setflags(write=False)
        object.__setattr__(self, "cells", cells)

    @property
    def shape(self) -> tuple[int, int]:
        return self.cells.shape

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) of the map."""
        h, w = self.shape
        x0, y0 = self.origin
        return (x0, y0, x0 + w * self.resolution, y0 + h * self.resolution)

    @cached_property
    def blocked(self) -> np.ndarray:
        """(H, W) bool, row 0 at the BOTTOM (y up): blocked[j, i] is the square
        [x0 + i r, x0 + (i + 1) r] x [y0 + j r, y0 + (j + 1) r]."""
        b = self.cells == OCCUPIED
        if self.unknown == "obstacle":
            b = b | (self.cells == UNKNOWN)
        out = np.ascontiguousarray(b[::-1])
        out.setflags(write=False)
        return out

    @cached_property
    def digest(self) -> str:
        h = hashlib.sha256()
        h.update(np.asarray(self.shape, np.int64).tobytes())
        h.update(np.asarray([self.resolution, *self.origin], float).tobytes())
        h.update(self.unknown.encode())
        h.update(self.cells.tobytes())
        return h.hexdigest()

    def __eq__(self, other) -> bool:
        return isinstance(other, OccupancyGrid) and self.digest == other.digest

    def __hash__(self) -> int:
        return hash(self.digest)

    def counts(self) -> dict[str, int]:
        return {name: int((self.cells == code).sum())
                for name, code in (("free", FREE), ("occupied", OCCUPIED), ("unknown", UNKNOWN))}

    def to_document(self) -> dict:
        """The grid as a scenario document's obstacle entry, in the compact form."""
        h, w = self.shape
        data = base64.b64encode(zlib.compress(self.cells.astype(np.uint8).tobytes(), 6))
        return {"grid": {"origin": [float(self.origin[0]), float(self.origin[1])],
                         "resolution": float(self.resolution), "width": int(w), "height": int(h),
                         "unknown": self.unknown, "encoding": ENCODING,
                         "data": data.decode("ascii")}}

    def covering(self, xmin: float, ymin: float, xmax: float, ymax: float) -> "OccupancyGrid":
        """The same cells cut or extended (with UNKNOWN) to the smallest cell-aligned box that
        holds the given one: what a field over that workspace needs. Cells beyond the box do
        not matter there (a wall is at least as near as anything outside it)."""
        r = self.resolution
        x0, y0 = self.origin
        i0 = int(np.floor((xmin - x0) / r + 1e-9))
        j0 = int(np.floor((ymin - y0) / r + 1e-9))
        i1 = int(np.ceil((xmax - x0) / r - 1e-9))
        j1 = int(np.ceil((ymax - y0) / r - 1e-9))
        h, w = self.shape
        if (i0, j0, i1, j1) == (0, 0, w, h):
            return self
        up = np.full((j1 - j0, i1 - i0), UNKNOWN, dtype=np.int8)     # rows from the bottom
        src = self.cells[::-1]
        sj0, sj1 = max(j0, 0), min(j1, h)
        si0, si1 = max(i0, 0), min(i1, w)
        if sj0 < sj1 and si0 < si1:
            up[sj0 - j0:sj1 - j0, si0 - i0:si1 - i0] = src[sj0:sj1, si0:si1]
        return OccupancyGrid(up[::-1], r, (x0 + i0 * r, y0 + j0 * r), self.unknown, self.source)


def decode_cells(data: str, width: int, height: int) -> np.ndarray:
    """The compact form's cells (ValueError with the reason if they do not decode)."""
    raw = zlib.decompressobj()
    try:
        packed = base64.b64decode(data.encode("ascii"), validate=True)
        # never inflate beyond the grid's own size (a zip bomb stops here)
        body = raw.decompress(packed, width * height + 1)
    except (ValueError, zlib.error) as exc:
        raise ValueError(f"cannot decode ({exc})") from None
    if len(body) != width * height or raw.unconsumed_tail:
        raise ValueError(f"holds {len(body)}{'+' if raw.unconsumed_tail else ''} cells, "
                         f"width x height = {width * height}")
    cells = np.frombuffer(body, dtype=np.uint8).reshape(height, width)
    if cells.max(initial=0) > UNKNOWN:
        raise ValueError(f"cell codes are 0 (free), 1 (occupied), 2 (unknown); found "
                         f"{int(cells.max())}")
    return cells.astype(np.int8)


def corner_distances(blocked: np.ndarray, resolution: float) -> np.ndarray:
    """The exact signed distance to the blocked squares at every cell corner: (H + 1, W + 1)
    for blocked (H, W) (row 0 at the bottom; corner [j, i] at origin + (i, j) r); positive
    outside, minus the distance to the free squares inside, 0 on the border; +inf where
    nothing is blocked."""
    from scipy.ndimage import distance_transform_edt

    h, w = blocked.shape
    padded = np.zeros((h + 2, w + 2), bool)
    padded[1:-1, 1:-1] = blocked
    # corner (j, i) touches the cells (j - 1 .. j, i - 1 .. i)
    touch_blocked = (padded[:-1, :-1] | padded[:-1, 1:] | padded[1:, :-1] | padded[1:, 1:])
    free = ~padded
    free[0, :] = free[-1, :] = free[:, 0] = free[:, -1] = False   # beyond the grid: nothing
    touch_free = (free[:-1, :-1] | free[:-1, 1:] | free[1:, :-1] | free[1:, 1:])
    if not touch_blocked.any():
        return np.full((h + 1, w + 1), np.inf)
    outside = distance_transform_edt(~touch_blocked) * resolution
    if touch_free.any():
        inside = distance_transform_edt(~touch_free) * resolution
        outside = np.where(touch_free, outside, -inside)
    else:
        outside = np.where(touch_blocked, 0.0, outside)
    return outside


class BlockedCells:
    """The exact distance from any point to an occupancy grid's blocked squares."""

    def __init__(self, grid: OccupancyGrid):
        from scipy.spatial import cKDTree

        self.grid = grid
        b = grid.blocked
        h, w = b.shape
        pad = np.zeros((h + 2, w + 2), bool)
        pad[1:-1, 1:-1] = b
        # a blocked cell with a free edge-neighbour (off the grid counts as free): the border
        border = b & ~(pad[:-2, 1:-1] & pad[2:, 1:-1] & pad[1:-1, :-2] & pad[1:-1, 2:])
        inner_free = ~b
        fpad = np.zeros((h + 2, w + 2), bool)
        fpad[1:-1, 1:-1] = inner_free
        free_border = inner_free & ~(fpad[:-2, 1:-1] & fpad[2:, 1:-1] & fpad[1:-1, :-2]
                                     & fpad[1:-1, 2:])
        r = grid.resolution
        x0, y0 = grid.origin
        self.half = 0.5 * r

        def centres(mask):
            j, i = np.nonzero(mask)
            return np.stack([x0 + (i + 0.5) * r, y0 + (j + 0.5) * r], -1)

        self.blocked_centres = centres(border)
        self.free_centres = centres(free_border)
        self.blocked_tree = cKDTree(self.blocked_centres) if len(self.blocked_centres) else None
        self.free_tree = cKDTree(self.free_centres) if len(self.free_centres) else None

    def _nearest_square(self, tree, centres, points: np.ndarray) -> np.ndarray:
        """min over the tree's squares of the exact point-square distance, for points (M, 2)."""
        if tree is None or not len(points):
            return np.full(len(points), np.inf)
        d0, _ = tree.query(points)
        # every square within half a diagonal more than the nearest centre may be nearer
        reach = d0 + self.half * np.sqrt(2.0) + 1e-12
        k = 8
        out = np.full(len(points), np.inf)
        todo = np.arange(len(points))
        while len(todo):
            kk = min(k, len(centres))
            dist, idx = tree.query(points[todo], k=kk)
            dist = dist.reshape(len(todo), kk)
            idx = idx.reshape(len(todo), kk)
            valid = dist <= reach[todo, None]
            c = centres[idx]                                               # (T, k, 2)
            dx = np.maximum(np.abs(points[todo, None, 0] - c[..., 0]) - self.half, 0.0)
            dy = np.maximum(np.abs(points[todo, None, 1] - c[..., 1]) - self.half, 0.0)
            out[todo] = np.where(valid, np.hypot(dx, dy), np.inf).min(axis=1)
            # the k-th neighbour still within reach: more may be, ask again with more
            more = valid[:, -1] & (kk < len(centres))
            todo = todo[more]
            k *= 4
        return out

    def distance(self, points: np.ndarray) -> np.ndarray:
        """Signed distance (negative inside a blocked square, by the depth to the free ones;
        +inf with nothing blocked) at points (..., 2)."""
        shape = points.shape[:-1]
        flat = np.asarray(points, float).reshape(-1, 2)
        g = self.grid
        j = np.floor((flat[:, 1] - g.origin[1]) / g.resolution).astype(np.int64)
        i = np.floor((flat[:, 0] - g.origin[0]) / g.resolution).astype(np.int64)
        h, w = g.blocked.shape
        on = (i >= 0) & (i < w) & (j >= 0) & (j < h)
        inside = np.zeros(len(flat), bool)
        inside[on] = g.blocked[j[on], i[on]]
        out = np.empty(len(flat))
        out[~inside] = self._nearest_square(self.blocked_tree, self.blocked_centres,
                                            flat[~inside])
        if inside.any():
            depth = self._nearest_square(self.free_tree, self.free_centres, flat[inside])
            out[inside] = -np.where(np.isfinite(depth), depth, 0.0)
        return out.reshape(shape)
