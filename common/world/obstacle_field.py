"""Exact clearance of points from the workspace walls, obstacle polygons and an occupancy
grid's blocked cells (signed: negative inside an obstacle).

Polygons: a few dozen edges are measured for every point; beyond, a spatial index (shapely's
STRtree over the edges' boxes) finds the edges that can be nearest to a point, and the plain
formula is applied to those only, so the values are the same bit for bit at a cost that grows
with the edges near a point, not with all of them. Grid cells: the exact distance to the
blocked squares (common.world.occupancy).

A lattice of exact values (`grid_coordinates`, `_grid`) lets `shortfall`, and the compiled
evaluator, skip the exact computation where the lattice already proves a point clear: the
clearance is 1-Lipschitz, so its bilinear interpolant is within step / sqrt(2) of it. With an
occupancy grid the lattice is the grid's cell corners, where the exact values come from one
distance transform.
"""
from __future__ import annotations

import numpy as np

from common.world.model import Point, Workspace
from common.world.occupancy import BlockedCells, OccupancyGrid, corner_distances

_GRID_STEP = 0.01            # m, finest step of the clearance grid (ObstacleField.shortfall)
_GRID_POINTS = 70000         # its step grows so that it has at most about this many points
_LATTICE_POINTS = 6_000_000  # an occupancy grid's lattice: corners of every k-th cell beyond
_NEAR_TOLERANCE = 1e-7       # m: edges this much beyond the upper bound are candidates too
_FEW_EDGES = 256             # up to this many edges, every edge for every point
_POINT_EDGE_BLOCK = 1 << 18  # point-edge pairs per slice then


class ObstacleField:
    def __init__(self, workspace: Workspace, obstacles: tuple[tuple[Point, ...], ...],
                 grid: OccupancyGrid | None = None):
        self.workspace = workspace
        # The clearance grid's step: 0.01 m, coarser in large arenas so that it has at most
        # about _GRID_POINTS points (exact distances on 10 x 10 m at 0.01 m took ~12 s CPU).
        self.grid_step = max(_GRID_STEP,
                             float(np.sqrt(workspace.width * workspace.height / _GRID_POINTS)))
        self.grid_origin = (workspace.xmin, workspace.ymin)
        self.occupancy = None
        self.cells = None
        if grid is not None:
            ws = workspace
            self.occupancy = grid.covering(ws.xmin, ws.ymin, ws.xmax, ws.ymax)
            self.cells = BlockedCells(self.occupancy)
            h, w = self.occupancy.shape
            self._lattice_stride = max(1, int(np.ceil(np.sqrt((h + 1) * (w + 1)
                                                              / _LATTICE_POINTS))))
            self.grid_step = self.occupancy.resolution * self._lattice_stride
            self.grid_origin = self.occupancy.origin
        starts, ends = [], []
        for poly in obstacles:
            p = np.asarray(poly, dtype=float)
            starts.append(p)
            ends.append(np.roll(p, -1, axis=0))
        self.polygons = obstacles
        self.n_polygons = len(obstacles)
        if self.n_polygons:
            self.a = np.concatenate(starts)            # (E, 2) edge start
            self.b = np.concatenate(ends)              # (E, 2) edge end
            self.ab = self.b - self.a
            self.ab2 = np.maximum((self.ab**2).sum(axis=1), 1e-300)
            self.edge_offsets = np.cumsum([0] + [len(s) for s in starts[:-1]])
            self.edge_counts = np.array([len(s) for s in starts])
            self.inv_ab2 = 1.0 / self.ab2
            with np.errstate(divide="ignore", invalid="ignore"):
                self.abx_per_dy = self.ab[:, 0] / self.ab[:, 1]  # inf for horizontal edges
            self._tree = None

    @classmethod
    def of(cls, scenario) -> "ObstacleField":
        return cls(scenario.workspace, scenario.obstacles, scenario.grid)

    @property
    def has_obstacles(self) -> bool:
        return bool(self.n_polygons) or self.cells is not None

    def wall_distance(self, points: np.ndarray) -> np.ndarray:
        """Distance from each point to the nearest wall, negative outside the workspace."""
        w = self.workspace
        x, y = points[..., 0], points[..., 1]
        inside = np.minimum(np.minimum(x - w.xmin, w.xmax - x), np.minimum(y - w.ymin, w.ymax - y))
        dx = np.maximum(np.maximum(w.xmin - x, x - w.xmax), 0.0)
        dy = np.maximum(np.maximum(w.ymin - y, y - w.ymax), 0.0)
        return np.where(inside >= 0.0, inside, -np.hypot(dx, dy))

    def obstacle_distance(self, points: np.ndarray) -> np.ndarray:
        """Signed distance to the nearest obstacle (negative inside one); +inf with none."""
        points = np.asarray(points, dtype=float)
        shape = points.shape[:-1]
        out = np.full(shape, np.inf)
        if self.n_polygons:
            out = self._polygon_distance(points.reshape(-1, 2)).reshape(shape)
        if self.cells is not None:
            out = np.minimum(out, self.cells.distance(points))
        return out

    def _polygon_distance(self, flat: np.ndarray) -> np.ndarray:
        """Signed distance to the polygons for points (M, 2): the distance to the nearest
        edge, negative inside a polygon (GEOS's point-in-polygon test).

        For polygons with disjoint interiors this is min over polygons of (+-) the distance to
        each one's boundary, as the plain formula gives it edge by edge; it is computed only
        for the edges whose bounding boxes lie within an upper bound of the nearest one (the
        distance to the nearest of points spread along every edge), so the minimum is the
        same, bit for bit, at a cost that grows with the edges near a point. (Inside
        overlapping polygons the depth is that to the nearest edge, inner ones included.)"""
        if not len(flat):
            return np.zeros(0)
        if len(self.a) <= _FEW_EDGES:
            return self._distance_to_every_edge(flat)
        if self._tree is None:
            self._build_index()
        import shapely

        pts = shapely.points(flat)
        upper, _ = self._edge_points.query(flat)
        pt, edge = self._edge_tree.query(pts, predicate="dwithin",
                                         distance=upper + _NEAR_TOLERANCE)
        order = np.argsort(pt, kind="stable")
        pt, edge = pt[order], edge[order]
        qx, qy = flat[pt, 0], flat[pt, 1]
        ax, ay = self.a[edge, 0], self.a[edge, 1]
        abx, aby = self.ab[edge, 0], self.ab[edge, 1]
        rx, ry = qx - ax, qy - ay
        t = np.clip((rx * abx + ry * aby) * self.inv_ab2[edge], 0.0, 1.0)
        dx, dy = rx - t * abx, ry - t * aby
        d2 = dx * dx + dy * dy
        firsts = np.flatnonzero(np.r_[True, pt[1:] != pt[:-1]])
        out = np.full(len(flat), np.inf)
        out[pt[firsts]] = np.sqrt(np.minimum.reduceat(d2, firsts))
        holder, _ = self._polygon_tree.query(pts, predicate="intersects")
        inside = np.zeros(len(flat), bool)
        inside[holder] = True
        return np.where(inside, -out, out)

    def _distance_to_every_edge(self, flat: np.ndarray) -> np.ndarray:
        """_polygon_distance edge by edge (faster than the index for a few dozen edges), the
        inside test by the even-odd rule, in slices that keep the (M, E) temporaries small."""
        step = max(1, _POINT_EDGE_BLOCK // len(self.a))
        return np.concatenate([self._signed(flat[i:i + step])
                               for i in range(0, len(flat), step)])

    def _signed(self, points: np.ndarray) -> np.ndarray:
        qx = points[:, 0:1]                                  # (M, 1)
        qy = points[:, 1:2]
        ax, ay = self.a[:, 0], self.a[:, 1]                  # (E,)
        abx, aby = self.ab[:, 0], self.ab[:, 1]
        rx, ry = qx - ax, qy - ay                            # (M, E)
        t = np.clip((rx * abx + ry * aby) * self.inv_ab2, 0.0, 1.0)
        dx, dy = rx - t * abx, ry - t * aby
        d2 = dx * dx + dy * dy
        per_poly = np.sqrt(np.minimum.reduceat(d2, self.edge_offsets, axis=1))  # (M, K)
        # Even-odd rule: a horizontal ray from the point crosses an odd number of edges inside.
        by = self.b[:, 1]
        straddles = (ay > qy) != (by > qy)
        with np.errstate(divide="ignore", invalid="ignore"):
            x_cross = ax + (qy - ay) * self.abx_per_dy
        crossing = straddles & (qx < x_cross)
        inside = (np.add.reduceat(crossing.astype(np.int32), self.edge_offsets, axis=1) % 2) == 1
        return np.where(inside, -per_poly, per_poly).min(axis=1)

    def _build_index(self) -> None:
        """Points along every edge (the nearest of them bounds the distance to the nearest
        edge from above), an index of the edges' boxes and one of the polygons."""
        import shapely
        from scipy.spatial import cKDTree

        lengths = np.sqrt(self.ab2)
        spacing = max(float(np.median(lengths)), lengths.sum() / 200_000, 1e-6)
        counts = np.maximum(1, np.ceil(lengths / spacing).astype(np.int64))
        edge = np.repeat(np.arange(len(lengths)), counts)
        frac = (np.arange(len(edge)) - np.repeat(np.cumsum(counts) - counts, counts)) \
            / np.repeat(counts, counts)
        self._edge_points = cKDTree(self.a[edge] + frac[:, None] * self.ab[edge])
        lo, hi = np.minimum(self.a, self.b), np.maximum(self.a, self.b)
        self._edge_tree = shapely.STRtree(shapely.box(lo[:, 0], lo[:, 1], hi[:, 0], hi[:, 1]))
        self._polygon_tree = shapely.STRtree([shapely.Polygon(p) for p in self.polygons])
        self._tree = True

    def clearance(self, points: np.ndarray) -> np.ndarray:
        """Signed distance to the nearest wall or obstacle."""
        return np.minimum(self.wall_distance(points), self.obstacle_distance(points))

    def shortfall(self, points: np.ndarray, needed: np.ndarray) -> np.ndarray:
        """max(0, needed - clearance(points)), exactly, but computing the exact distance only
        where a precomputed grid cannot prove the point clear.

        Clearance is 1-Lipschitz, so its bilinear interpolant on a grid of spacing h is within
        h / sqrt(2) of it: a point whose interpolated clearance exceeds `needed` by that much
        contributes exactly 0.
        """
        out = np.zeros(points.shape[:-1])
        if not self.has_obstacles:
            return np.maximum(0.0, needed - self.wall_distance(points))
        approx, known = self._interpolate(points)
        unsure = ~known | (approx - self.grid_error < needed)
        if unsure.any():
            out[unsure] = np.maximum(0.0, needed[unsure] - self.clearance(points[unsure]))
        return out

    # --- the grid -----------------------------------------------------------------------------

    @property
    def grid_error(self) -> float:
        return self.grid_step / np.sqrt(2.0)

    def grid_coordinates(self) -> tuple[np.ndarray, np.ndarray]:
        """The clearance grid's x (nx,) and y (ny,) coordinates."""
        h = self.grid_step
        x0, y0 = self.grid_origin
        if self.occupancy is not None:
            rows, cols = self.occupancy.shape
            k = self._lattice_stride
            return x0 + h * np.arange(cols // k + 1), y0 + h * np.arange(rows // k + 1)
        w = self.workspace
        nx = int(np.ceil(w.width / h)) + 1
        ny = int(np.ceil(w.height / h)) + 1
        return x0 + h * np.arange(nx), y0 + h * np.arange(ny)

    def has_grid(self) -> bool:
        return "_grid_values" in self.__dict__

    def adopt_grid(self, grid: np.ndarray) -> None:
        """Use a clearance grid computed elsewhere: the compiled evaluator computes the same
        exact values (common.planner.kernels.clearance_grid) in a fraction of the time."""
        xs, ys = self.grid_coordinates()
        if grid.shape != (len(xs), len(ys)):
            raise ValueError(f"clearance grid of shape {grid.shape}, not {(len(xs), len(ys))}")
        self._grid_values = grid

    def _grid(self) -> np.ndarray:
        grid = self.__dict__.get("_grid_values")
        if grid is None:
            if self.occupancy is not None:
                grid = self._lattice_of_cells()
            else:
                gx, gy = np.meshgrid(*self.grid_coordinates(), indexing="ij")
                grid = self.clearance(np.stack([gx, gy], axis=-1))          # (nx, ny), exact
            self._grid_values = grid
        return grid

    def _lattice_of_cells(self) -> np.ndarray:
        """The exact clearance at the occupancy grid's (every k-th) cell corners, (nx, ny)."""
        k = self._lattice_stride
        return self.corner_clearance()[2][::k, ::k]

    def corner_clearance(self, refine: int = 1) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """x (nx,), y (ny,) and the exact clearance (nx, ny) at the corners of the occupancy
        grid's cells, each cut into refine x refine (their corners are exact too: the nearest
        point of a square to a point of a lattice that holds its corners is on that lattice):
        the corners' distance transform, the walls and any polygons."""
        occ = self.occupancy
        blocked = occ.blocked
        if refine > 1:
            blocked = np.repeat(np.repeat(blocked, refine, axis=0), refine, axis=1)
        step = occ.resolution / refine
        grid = np.ascontiguousarray(corner_distances(blocked, step).T)
        xs = occ.origin[0] + step * np.arange(grid.shape[0])
        ys = occ.origin[1] + step * np.arange(grid.shape[1])
        gx, gy = np.meshgrid(xs, ys, indexing="ij")
        pts = np.stack([gx, gy], axis=-1)
        grid = np.minimum(grid, self.wall_distance(pts))
        if self.n_polygons:
            grid = np.minimum(grid, self._polygon_distance(pts.reshape(-1, 2)).reshape(gx.shape))
        return xs, ys, grid

    def _interpolate(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Bilinear interpolation of the clearance grid; `known` is False off the grid."""
        grid = self._grid()
        h = self.grid_step
        x0, y0 = self.grid_origin
        fx = (points[..., 0] - x0) / h
        fy = (points[..., 1] - y0) / h
        known = (fx >= 0) & (fy >= 0) & (fx <= grid.shape[0] - 1) & (fy <= grid.shape[1] - 1)
        ix = np.clip(np.floor(fx).astype(np.intp), 0, grid.shape[0] - 2)
        iy = np.clip(np.floor(fy).astype(np.intp), 0, grid.shape[1] - 2)
        ax = np.clip(fx - ix, 0.0, 1.0)
        ay = np.clip(fy - iy, 0.0, 1.0)
        v00, v10 = grid[ix, iy], grid[ix + 1, iy]
        v01, v11 = grid[ix, iy + 1], grid[ix + 1, iy + 1]
        approx = ((1 - ax) * ((1 - ay) * v00 + ay * v01) + ax * ((1 - ay) * v10 + ay * v11))
        return approx, known


def segment_keeps(clearance, a, b, need: float, gap: float) -> bool:
    """Whether the segment from a to b keeps clearance `need` everywhere: samples at most `gap`
    apart, each clear by half their spacing more (clearance is 1-Lipschitz). `clearance`:
    points (M, 2) -> (M,), e.g. ObstacleField.clearance."""
    a, b = np.asarray(a[:2], float), np.asarray(b[:2], float)
    length = float(np.hypot(*(b - a)))
    n = max(2, int(np.ceil(length / gap)) + 1)
    points = a + np.linspace(0.0, 1.0, n)[:, None] * (b - a)
    spacing = length / (n - 1)
    return bool(np.all(clearance(points) - 0.5 * spacing >= need))

