"""Free-space planning in a simulated world: the floor raster and mid-line paths.

:func:`free_space_grid` rasterises a world's free floor (cells at least ``margin`` metres
from every segment standing on the floor, inside a region); :class:`Planner` finds the
cheapest grid path between two points with a cost per metre of 1 + ``keep_off`` /
clearance, which keeps the robot on the mid-line of corridors and doorways (the behaviour
of thesis §5.3) and smooths it; :func:`resample_path` cuts a path into steps of Δd metres
with headings along the way.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import dijkstra

from bayesprog.errors import DomainError
from fingerprint_slam.sim.geometry import Geometry, region_at
from fingerprint_slam.sim.sampling import clearance
from fingerprint_slam.sim.world import World

__all__ = ["FreeSpace", "Planner", "free_space_grid", "plan_path", "resample_path"]


@dataclass(frozen=True, eq=False)
class FreeSpace:
    """A raster of a world's free floor: cell (i, j) is centred at (x0 + j·res, y0 + i·res)
    metres; ``clearance`` in metres to the nearest floor segment, ``label`` the region id
    index (−1 outside every region), ``free`` where the robot may stand."""

    x0: float
    y0: float
    resolution: float
    clearance: np.ndarray
    label: np.ndarray
    labels: tuple[str, ...]
    free: np.ndarray

    @property
    def shape(self) -> tuple[int, int]:
        return self.free.shape

    def cell(self, point: Sequence[float]) -> tuple[int, int]:
        """The (row, column) of the free cell nearest to ``point`` (x, y metres)."""
        rows, cols = np.nonzero(self.free)
        x = self.x0 + cols * self.resolution
        y = self.y0 + rows * self.resolution
        k = int(np.argmin((x - point[0]) ** 2 + (y - point[1]) ** 2))
        return int(rows[k]), int(cols[k])

    def xy(self, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        """(K, 2) cell centres in metres."""
        return np.column_stack([self.x0 + np.asarray(cols) * self.resolution,
                                self.y0 + np.asarray(rows) * self.resolution])


def free_space_grid(
    world: World, geometry: Geometry, resolution: float = 0.2, margin: float = 0.35
) -> FreeSpace:
    """The free floor of ``world`` on a grid of ``resolution`` metres: inside a region and
    at least ``margin`` metres (the robot's radius) from every segment reaching the floor."""
    if not world.regions:
        raise DomainError(f"world {world.name!r} has no regions to drive in")
    corners = np.concatenate([np.asarray(r.polygon, dtype=float) for r in world.regions])
    (x0, y0), (x1, y1) = corners.min(axis=0), corners.max(axis=0)
    xs = np.arange(x0 + resolution / 2, x1, resolution)
    ys = np.arange(y0 + resolution / 2, y1, resolution)
    gx, gy = np.meshgrid(xs, ys)
    pts = np.column_stack([gx.ravel(), gy.ravel()])
    clear = np.concatenate([clearance(geometry, chunk, height=0.05)
                            for chunk in np.array_split(pts, max(1, len(pts) // 4000))])
    names = region_at(world, pts)
    labels = tuple(r.id for r in world.regions)
    index = {name: k for k, name in enumerate(labels)}
    label = np.array([-1 if n is None else index[n] for n in names], dtype=np.int32)
    shape = gx.shape
    clear, label = clear.reshape(shape), label.reshape(shape)
    return FreeSpace(float(xs[0]), float(ys[0]), resolution, clear, label, labels,
                     (clear >= margin) & (label >= 0))


def _grid_graph(space: FreeSpace, keep_off: float) -> sp.csr_matrix:
    rows, cols = space.shape
    cost = 1.0 + keep_off / np.maximum(space.clearance, 0.05)
    i, j = np.nonzero(space.free)
    src, dst, w = [], [], []
    for di, dj in ((0, 1), (1, 0), (1, 1), (1, -1)):
        i2, j2 = i + di, j + dj
        ok = (i2 < rows) & (j2 >= 0) & (j2 < cols)
        ok[ok] = space.free[i2[ok], j2[ok]]
        step = space.resolution * math.hypot(di, dj)
        src.append(i[ok] * cols + j[ok])
        dst.append(i2[ok] * cols + j2[ok])
        w.append(step * 0.5 * (cost[i[ok], j[ok]] + cost[i2[ok], j2[ok]]))
    src, dst, w = (np.concatenate(x) for x in (src, dst, w))
    n = rows * cols
    graph = sp.coo_matrix((w, (src, dst)), shape=(n, n))
    return (graph + graph.T).tocsr()


@dataclass(frozen=True, eq=False)
class Planner:
    """Shortest mid-line paths on a :class:`FreeSpace` (see :func:`plan_path`)."""

    space: FreeSpace
    keep_off: float = 0.5
    graph: sp.csr_matrix = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "graph", _grid_graph(self.space, self.keep_off))

    def path(self, a: Sequence[float], b: Sequence[float], smooth: float = 0.6) -> np.ndarray:
        """(K, 2) points (metres) of the cheapest path from ``a`` to ``b``, smoothed by a
        moving average over ``smooth`` metres."""
        cols = self.space.shape[1]
        ra, ca = self.space.cell(a)
        rb, cb = self.space.cell(b)
        start, goal = ra * cols + ca, rb * cols + cb
        _, pred = dijkstra(self.graph, indices=start, return_predecessors=True)
        if goal != start and pred[goal] < 0:
            raise DomainError(f"no free path from {tuple(a)} to {tuple(b)}")
        chain = [goal]
        while chain[-1] != start:
            chain.append(int(pred[chain[-1]]))
        chain = np.array(chain[::-1])
        pts = self.space.xy(chain // cols, chain % cols)
        k = max(1, round(smooth / self.space.resolution))
        if len(pts) > 2 * k + 1:
            pad = np.concatenate([np.repeat(pts[:1], k, 0), pts, np.repeat(pts[-1:], k, 0)])
            kernel = np.ones(2 * k + 1) / (2 * k + 1)
            pts = np.column_stack([np.convolve(pad[:, d], kernel, mode="valid") for d in (0, 1)])
        return pts


def plan_path(planner: Planner, waypoints: Sequence[Sequence[float]]) -> np.ndarray:
    """(K, 2) points (metres) of the mid-line path through ``waypoints`` in order."""
    legs = [planner.path(a, b) for a, b in itertools.pairwise(waypoints)]
    if not legs:
        raise DomainError("a path needs at least two waypoints")
    return np.concatenate([legs[0], *[leg[1:] for leg in legs[1:]]])


def resample_path(points: np.ndarray, step: float) -> np.ndarray:
    """(T, 3) poses every ``step`` metres along the polyline ``points`` (x, y metres), the
    heading (radians) along the direction of travel."""
    points = np.asarray(points, dtype=float)
    seg = np.hypot(*np.diff(points, axis=0).T)
    keep = np.concatenate([[True], seg > 1e-9])
    points = points[keep]
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(points, axis=0).T))])
    if s[-1] <= 0:
        raise DomainError("a path of zero length cannot be resampled")
    at = np.arange(0.0, s[-1] + 1e-9, step)
    x, y = np.interp(at, s, points[:, 0]), np.interp(at, s, points[:, 1])
    # the heading looks a little ahead (0.3 m) so that a corner is turned smoothly
    ahead = np.minimum(at + 0.3, s[-1])
    behind = np.maximum(at - 0.3, 0.0)
    hx = np.interp(ahead, s, points[:, 0]) - np.interp(behind, s, points[:, 0])
    hy = np.interp(ahead, s, points[:, 1]) - np.interp(behind, s, points[:, 1])
    return np.column_stack([x, y, np.arctan2(hy, hx)])
