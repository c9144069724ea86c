"""Timed paths: a robot moving along a sampled curve at constant speed (`Trajectory`), and
positions at given arc lengths along many sampled curves at once (`ArcLookup`)."""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np


class ArcLookup:
    """Positions at given arc lengths along P sampled curves (row-wise linear interpolation).

    Each row has its own grid, which np.interp cannot do; scaling every row into its own
    disjoint interval [2p, 2p + 1] turns all the searches into one searchsorted. The scaled
    grid is built once and serves every query on these curves.
    """

    def __init__(self, arc: np.ndarray, values: np.ndarray):
        self.n = arc.shape[1]
        self.values = values                                   # (P, S, 2)
        self.start = arc[:, 0]
        self.span = np.maximum(arc[:, -1] - self.start, 1e-300)
        self.offset = 2.0 * np.arange(arc.shape[0])
        self.grid = ((arc - self.start[:, None]) / self.span[:, None]
                     + self.offset[:, None])                    # (P, S)
        self.flat = self.grid.ravel()
        self.flat_x = np.ravel(values[..., 0])                 # no copy when values is (2, P, S)
        self.flat_y = np.ravel(values[..., 1])                 # underneath (NurbsBasis.evaluate)

    def rows(self, query: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """query (P, M) arc lengths, row p on curve p -> x and y, each (P, M)."""
        rows = np.broadcast_to(np.arange(query.shape[0])[:, None], query.shape)
        return self.pairs(rows, query)

    def pairs(self, rows: np.ndarray, query: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Arc length query[i] on curve rows[i] (any equal shapes) -> x and y (that shape)."""
        q = (np.clip((query - self.start[rows]) / self.span[rows], 0.0, 1.0)
             + self.offset[rows])
        found = np.searchsorted(self.flat, q.ravel(), side="right").reshape(q.shape) - 1
        base = self.n * rows
        idx = np.clip(found - base, 0, self.n - 2) + base    # flat index of the left sample
        g0, g1 = self.flat.take(idx), self.flat.take(idx + 1)
        frac = np.clip((q - g0) / np.maximum(g1 - g0, 1e-300), 0.0, 1.0)
        x0, y0 = self.flat_x.take(idx), self.flat_y.take(idx)
        return (x0 + frac * (self.flat_x.take(idx + 1) - x0),
                y0 + frac * (self.flat_y.take(idx + 1) - y0))


@dataclass(frozen=True)
class Trajectory:
    """A robot waiting at its start until `departure`, then moving along a sampled curve at
    constant speed, resting at its goal."""

    points: np.ndarray   # (S, 2)
    arc: np.ndarray      # (S,) cumulative arc length
    speed: float
    safety_radius: float
    departure: float = 0.0

    @property
    def length(self) -> float:
        return float(self.arc[-1])

    @property
    def travel_time(self) -> float:
        return self.length / self.speed

    @property
    def arrival(self) -> float:
        return self.departure + self.travel_time

    @cached_property
    def reach(self) -> float:
        """Top speed of the interpolated position: speed x the largest chord / arc ratio."""
        chord = np.hypot(*np.diff(self.points, axis=0).T)
        return self.speed * max(1.0, float(np.max(chord / np.maximum(np.diff(self.arc), 1e-300))))

    def position_at(self, t: np.ndarray) -> np.ndarray:
        # (t - 0.0 is t: without a departure the positions are those of before, bit for bit)
        s = np.minimum(self.speed * np.maximum(np.asarray(t) - self.departure, 0.0), self.length)
        return np.stack(
            [np.interp(s, self.arc, self.points[:, 0]), np.interp(s, self.arc, self.points[:, 1])],
            axis=-1,
        )
