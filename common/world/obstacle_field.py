"""Exact, vectorised clearance of points from obstacle polygons and workspace walls.

Distances are computed edge by edge for all query points at once; the result is the exact
Euclidean distance (tested against shapely), signed negative inside an obstacle.
"""
from __future__ import annotations

import numpy as np

from common.world.model import Point, Workspace

_POINT_EDGE_BLOCK = 1 << 18  # point-edge pairs per slice in obstacle_distance
_GRID_STEP = 0.01            # m, finest step of the clearance grid (ObstacleField.shortfall)
_GRID_POINTS = 70000         # its step grows so that it has at most about this many points


class ObstacleField:
    def __init__(self, workspace: Workspace, obstacles: tuple[tuple[Point, ...], ...]):
        self.workspace = workspace
        # The clearance grid's step: 0.01 m, coarser in large arenas so that it has at most
        # about _GRID_POINTS points (exact distances on 10 x 10 m at 0.01 m took ~12 s CPU).
        self.grid_step = max(_GRID_STEP,
                             float(np.sqrt(workspace.width * workspace.height / _GRID_POINTS)))
        starts, ends = [], []
        for poly in obstacles:
            p = np.asarray(poly, dtype=float)
            starts.append(p)
            ends.append(np.roll(p, -1, axis=0))
        self.n_polygons = len(obstacles)
        if self.n_polygons:
            self.a = np.concatenate(starts)            # (E, 2) edge start
            self.b = np.concatenate(ends)              # (E, 2) edge end
            self.ab = self.b - self.a
            self.ab2 = np.maximum((self.ab**2).sum(axis=1), 1e-300)
            self.edge_offsets = np.cumsum([0] + [len(s) for s in starts[:-1]])
            self.inv_ab2 = 1.0 / self.ab2
            with np.errstate(divide="ignore", invalid="ignore"):
                self.abx_per_dy = self.ab[:, 0] / self.ab[:, 1]  # inf for horizontal edges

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
        shape = points.shape[:-1]
        if not self.n_polygons:
            return np.full(shape, np.inf)
        flat = points.reshape(-1, 2)
        # Grids of tens of thousands of points: in slices, so the (M, E) temporaries stay
        # a few MB instead of peaking at hundreds.
        step = max(1, _POINT_EDGE_BLOCK // len(self.a))
        return np.concatenate([self._signed(flat[i:i + step])
                               for i in range(0, len(flat), step)] or [np.zeros(0)]
                              ).reshape(shape)

    def _signed(self, points: np.ndarray) -> np.ndarray:
        """obstacle_distance of points (M, 2)."""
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
        signed = np.where(inside, -per_poly, per_poly)
        return signed.min(axis=1)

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
        if not self.n_polygons:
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
        w, h = self.workspace, self.grid_step
        nx = int(np.ceil(w.width / h)) + 1
        ny = int(np.ceil(w.height / h)) + 1
        return w.xmin + h * np.arange(nx), w.ymin + h * np.arange(ny)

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
            gx, gy = np.meshgrid(*self.grid_coordinates(), indexing="ij")
            grid = self.clearance(np.stack([gx, gy], axis=-1))          # (nx, ny), exact
            self._grid_values = grid
        return grid

    def _interpolate(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Bilinear interpolation of the clearance grid; `known` is False off the grid."""
        grid = self._grid()
        w, h = self.workspace, self.grid_step
        fx = (points[..., 0] - w.xmin) / h
        fy = (points[..., 1] - w.ymin) / h
        known = (fx >= 0) & (fy >= 0) & (fx <= grid.shape[0] - 1) & (fy <= grid.shape[1] - 1)
        ix = np.clip(np.floor(fx).astype(np.intp), 0, grid.shape[0] - 2)
        iy = np.clip(np.floor(fy).astype(np.intp), 0, grid.shape[1] - 2)
        ax = np.clip(fx - ix, 0.0, 1.0)
        ay = np.clip(fy - iy, 0.0, 1.0)
        v00, v10 = grid[ix, iy], grid[ix + 1, iy]
        v01, v11 = grid[ix, iy + 1], grid[ix + 1, iy + 1]
        approx = ((1 - ax) * ((1 - ay) * v00 + ay * v01) + ax * ((1 - ay) * v10 + ay * v11))
        return approx, known
