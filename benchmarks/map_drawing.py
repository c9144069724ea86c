"""The benchmark's nav2-style maps, drawn here cell by cell (maps of our own drawing, not nav2's).

Each map is what a SLAM run and map_saver would leave behind: a building outline of walls a
few cells thick with ragged edges, unknown space outside it (and behind shelves' backs),
interior walls with doors, shelves and pillars, and a little sensor noise (isolated occupied
specks near walls, a few unknown ones in the open). Everything is drawn from a fixed seed, so
`python -m benchmarks.map_family --write` gives the same PGM files on every machine.

Cell codes are those of common.importers.rosmap: FREE, OCCUPIED, UNKNOWN; row 0 is the top
of the image, as in the PGM.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from common.importers.rosmap import FREE, OCCUPIED, UNKNOWN


class Canvas:
    """Cells of a map of `width` x `height` metres at `resolution`, origin at the lower left."""

    def __init__(self, width: float, height: float, resolution: float, fill: int = UNKNOWN):
        self.res = resolution
        self.w = int(round(width / resolution))
        self.h = int(round(height / resolution))
        self.cells = np.full((self.h, self.w), fill, dtype=np.int8)

    def _span(self, x0: float, y0: float, x1: float, y1: float):
        """Rows and columns of the cells whose centres lie in the box (metres, y up)."""
        c0, c1 = sorted((x0, x1))
        r0, r1 = sorted((y0, y1))
        i0 = max(0, int(np.ceil(c0 / self.res - 0.5)))
        i1 = min(self.w, int(np.floor(c1 / self.res - 0.5)) + 1)
        j0 = max(0, int(np.ceil(r0 / self.res - 0.5)))
        j1 = min(self.h, int(np.floor(r1 / self.res - 0.5)) + 1)
        return slice(self.h - j1, self.h - j0), slice(i0, i1)

    def box(self, x0, y0, x1, y1, value: int) -> None:
        rows, cols = self._span(x0, y0, x1, y1)
        self.cells[rows, cols] = value

    def outline(self, x0, y0, x1, y1, thick: float, value: int = OCCUPIED) -> None:
        """The border of a box, `thick` metres wide, inside it."""
        self.box(x0, y0, x1, y0 + thick, value)
        self.box(x0, y1 - thick, x1, y1, value)
        self.box(x0, y0, x0 + thick, y1, value)
        self.box(x1 - thick, y0, x1, y1, value)

    def wall(self, x0, y0, x1, y1, thick: float, doors=()) -> None:
        """An axis-aligned wall from (x0, y0) to (x1, y1) with door gaps (centre, width) along
        it."""
        horizontal = abs(y1 - y0) < abs(x1 - x0)
        if horizontal:
            self.box(x0, y0 - thick / 2, x1, y0 + thick / 2, OCCUPIED)
            for centre, width in doors:
                self.box(centre - width / 2, y0 - thick, centre + width / 2, y0 + thick, FREE)
        else:
            self.box(x0 - thick / 2, y0, x0 + thick / 2, y1, OCCUPIED)
            for centre, width in doors:
                self.box(x0 - thick, centre - width / 2, x0 + thick, centre + width / 2, FREE)

    def noise(self, rng: np.random.Generator, specks: float, unknown_specks: float) -> None:
        """Ragged wall edges and specks: free cells next to occupied ones turn occupied with
        probability `specks`; free cells in the open turn unknown with `unknown_specks`."""
        occ = self.cells == OCCUPIED
        near = np.zeros_like(occ)
        near[1:] |= occ[:-1]
        near[:-1] |= occ[1:]
        near[:, 1:] |= occ[:, :-1]
        near[:, :-1] |= occ[:, 1:]
        free = self.cells == FREE
        self.cells[free & near & (rng.random(occ.shape) < specks)] = OCCUPIED
        free = self.cells == FREE
        self.cells[free & ~near & (rng.random(occ.shape) < unknown_specks)] = UNKNOWN


def warehouse() -> Canvas:
    """30 x 50 m at 0.03 m: rows of shelves with aisles, a cross aisle, an office block with
    doors, loading bays, unknown space around the building."""
    rng = np.random.default_rng(29)
    c = Canvas(30.0, 50.0, 0.03)
    c.box(1.0, 1.0, 29.0, 49.0, FREE)
    c.outline(1.0, 1.0, 29.0, 49.0, 0.15)
    # loading bays in the south wall: openings to unknown space, closed by a shutter
    for x in (6.0, 13.0, 20.0):
        c.box(x, 0.4, x + 3.0, 1.15, OCCUPIED)
        c.box(x + 0.15, 0.55, x + 2.85, 1.15, FREE)
    # shelves: 6 columns of racks, aisles of 2.2 m; a cross aisle at y = 24..27
    for k in range(6):
        x0 = 3.0 + k * 3.9
        for y0, y1 in ((5.0, 22.5), (28.5, 38.0)):
            c.box(x0, y0, x0 + 1.1, y1, OCCUPIED)
            c.box(x0 + 0.15, y0 + 0.15, x0 + 0.95, y1 - 0.15, UNKNOWN)   # behind the racks
    # pillars in the cross aisle
    for x in np.arange(4.0, 28.0, 6.0):
        c.box(x, 25.3, x + 0.4, 25.7, OCCUPIED)
    # office block at the north end: a corridor with rooms on both sides
    c.wall(1.0, 41.0, 29.0, 41.0, 0.12, doors=[(4.0, 1.2), (15.0, 2.0), (26.0, 1.2)])
    c.wall(1.0, 45.0, 29.0, 45.0, 0.12, doors=[(3.5, 0.9), (9.5, 0.9), (15.5, 0.9),
                                               (21.5, 0.9), (27.0, 0.9)])
    for x in (6.5, 12.5, 18.5, 24.5):
        c.wall(x, 45.0, x, 49.0, 0.12)
    c.wall(10.0, 41.0, 10.0, 45.0, 0.12, doors=[(43.0, 1.0)])
    c.wall(20.0, 41.0, 20.0, 45.0, 0.12, doors=[(43.0, 1.0)])
    # pallets and boxes on the floor
    for _ in range(14):
        x, y = rng.uniform(3.0, 27.0), rng.uniform(2.0, 4.2)
        c.box(x, y, x + rng.uniform(0.4, 1.0), y + rng.uniform(0.4, 0.8), OCCUPIED)
    c.noise(rng, 0.04, 0.00005)
    return c


def depot() -> Canvas:
    """30 x 15 m at 0.05 m: a hall with parked crates, a workshop behind a wall with two
    doors, columns, unknown space outside."""
    rng = np.random.default_rng(30)
    c = Canvas(30.0, 15.0, 0.05)
    c.box(0.6, 0.6, 29.4, 14.4, FREE)
    c.outline(0.6, 0.6, 29.4, 14.4, 0.2)
    c.wall(20.0, 0.6, 20.0, 14.4, 0.2, doors=[(3.5, 1.4), (11.0, 1.4)])
    for x in np.arange(3.0, 19.0, 4.0):
        for y in (4.0, 10.0):
            c.box(x, y, x + 0.5, y + 0.5, OCCUPIED)           # columns
    for _ in range(10):
        x, y = rng.uniform(2.0, 18.0), rng.uniform(1.5, 13.0)
        c.box(x, y, x + rng.uniform(0.6, 1.6), y + rng.uniform(0.6, 1.2), OCCUPIED)
    for y in (2.0, 5.5, 9.0):
        c.box(22.0, y, 28.5, y + 1.2, OCCUPIED)               # workbenches
    c.noise(rng, 0.05, 0.0001)
    return c


def office() -> Canvas:
    """24 x 18 m at 0.05 m: two corridors, rooms off them through doors about 0.9 m wide, an
    open-plan area with desks."""
    rng = np.random.default_rng(31)
    c = Canvas(24.0, 18.0, 0.05)
    c.box(0.5, 0.5, 23.5, 17.5, FREE)
    c.outline(0.5, 0.5, 23.5, 17.5, 0.15)
    # a corridor along y = 7..9 and one along x = 11..13
    c.wall(0.5, 7.0, 11.0, 7.0, 0.12, doors=[(2.5, 0.9), (6.5, 0.9), (9.5, 0.9)])
    c.wall(13.0, 7.0, 23.5, 7.0, 0.12, doors=[(15.0, 0.9), (19.0, 0.9), (22.0, 0.9)])
    c.wall(0.5, 9.0, 11.0, 9.0, 0.12, doors=[(4.0, 1.0), (8.5, 1.0)])
    c.wall(11.0, 0.5, 11.0, 7.0, 0.12, doors=[(3.5, 0.9)])
    c.wall(13.0, 0.5, 13.0, 7.0, 0.12, doors=[(5.0, 0.9)])
    c.wall(11.0, 9.0, 11.0, 17.5, 0.12, doors=[(12.0, 0.9)])
    for x in (4.5, 8.0):
        c.wall(x, 0.5, x, 7.0, 0.12)
    for x in (17.0, 20.5):
        c.wall(x, 0.5, x, 7.0, 0.12)
    c.wall(0.5, 13.0, 11.0, 13.0, 0.12, doors=[(2.0, 0.9), (7.5, 0.9)])
    c.wall(5.5, 13.0, 5.5, 17.5, 0.12)
    for x in np.arange(14.5, 23.0, 2.6):                       # desks in the open plan
        for y in (10.5, 13.0, 15.5):
            c.box(x, y, x + 1.4, y + 0.7, OCCUPIED)
    c.noise(rng, 0.04, 0.0001)
    return c


def yard() -> Canvas:
    """40 x 40 m at 0.05 m: a fenced yard with containers, stacks and a partly unmapped corner."""
    rng = np.random.default_rng(32)
    c = Canvas(40.0, 40.0, 0.05)
    c.box(0.5, 0.5, 39.5, 39.5, FREE)
    c.outline(0.5, 0.5, 39.5, 39.5, 0.1)
    c.box(28.0, 28.0, 39.4, 39.4, UNKNOWN)                    # never mapped
    for _ in range(26):
        x, y = rng.uniform(2.0, 36.0), rng.uniform(2.0, 36.0)
        if x > 26.0 and y > 26.0:
            continue
        long = rng.random() < 0.5
        w, h = (6.0, 2.4) if long else (2.4, 6.0)
        if rng.random() < 0.4:
            w, h = rng.uniform(0.6, 1.5), rng.uniform(0.6, 1.5)
        c.box(x, y, x + w, y + h, OCCUPIED)
    c.noise(rng, 0.03, 0.00005)
    return c


@dataclass(frozen=True)
class MapSpec:
    name: str
    draw: object
    description: str


MAPS = (
    MapSpec("warehouse", warehouse, "30 x 50 m, 0.03 m cells: shelves, aisles, offices, doors"),
    MapSpec("depot", depot, "30 x 15 m, 0.05 m cells: a hall with crates and a workshop"),
    MapSpec("office", office, "24 x 18 m, 0.05 m cells: corridors, rooms behind 0.9 m doors"),
    MapSpec("yard", yard, "40 x 40 m, 0.05 m cells: containers, an unmapped corner"),
)


def shades(cells: np.ndarray) -> np.ndarray:
    """The map_saver shades of the cells: free 254, occupied 0, unknown 205."""
    out = np.full(cells.shape, 205, dtype=np.uint8)
    out[cells == FREE] = 254
    out[cells == OCCUPIED] = 0
    return out
