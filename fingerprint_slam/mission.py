"""A whole simulated mission: explore, build the map, localize on new paths, report.

Driving (the glue between the simulator and the SLAM modules):

* :func:`free_space_grid` rasterises a world's free floor (cells at least ``margin`` metres
  from every segment standing on the floor, inside a region); :func:`plan_path` finds the
  cheapest grid path between two points with a cost per metre of 1 + ``keep_off`` /
  clearance, which keeps the robot on the mid-line of corridors and doorways (the
  behaviour of thesis §5.3) and smooths it; :func:`resample_path` cuts it into steps of
  Δd metres with headings along the way;
* :func:`exploration_targets` orders the regions depth first from the start (the
  exploration strategy of §6.3.1.1: corridors first, every room whose door is open entered
  at its centre of free space, §5.4);
* :func:`drive` turns true poses into noisy odometry (eq. 2.2–2.3) and sensor readings,
  and those into fingerprints.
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
from fingerprint_slam.fingerprint import Fingerprint, wrap_angle
from fingerprint_slam.sensors import Odometry
from fingerprint_slam.sim.geometry import Geometry, region_at
from fingerprint_slam.sim.sampling import clearance
from fingerprint_slam.sim.world import World

__all__ = [
    "Drive",
    "FreeSpace",
    "drive",
    "exploration_targets",
    "free_space_grid",
    "odometry_readings",
    "plan_path",
    "resample_path",
]


# --------------------------------------------------------------------------- free space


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


# --------------------------------------------------------------------------- exploration


def region_targets(space: FreeSpace) -> dict[str, tuple[float, float]]:
    """For every region with free floor, its centre of free space: the free cell of the
    region with the largest clearance, nearest to the region's centroid among near-ties
    (metres)."""
    out = {}
    for k, name in enumerate(space.labels):
        rows, cols = np.nonzero(space.free & (space.label == k))
        if rows.size == 0:
            continue
        pts = space.xy(rows, cols)
        clear = space.clearance[rows, cols]
        centre = pts.mean(axis=0)
        near_best = clear >= clear.max() - 0.25
        d = np.hypot(*(pts - centre).T)
        j = int(np.flatnonzero(near_best)[np.argmin(d[near_best])])
        out[name] = (float(pts[j, 0]), float(pts[j, 1]))
    return out


def region_graph(space: FreeSpace) -> dict[str, set[str]]:
    """Which regions touch through free floor (4-neighbour cells of different regions)."""
    adj: dict[str, set[str]] = {}
    lab = np.where(space.free, space.label, -1)
    for a, b in ((lab[:, :-1], lab[:, 1:]), (lab[:-1, :], lab[1:, :])):
        ok = (a >= 0) & (b >= 0) & (a != b)
        for i, j in set(zip(a[ok].tolist(), b[ok].tolist(), strict=True)):
            adj.setdefault(space.labels[i], set()).add(space.labels[j])
            adj.setdefault(space.labels[j], set()).add(space.labels[i])
    return adj


def exploration_targets(space: FreeSpace, start: str) -> list[tuple[str, tuple[float, float]]]:
    """The regions reachable from region ``start`` in depth-first order (nearest unvisited
    neighbour first), each with its centre of free space (metres)."""
    targets = region_targets(space)
    adj = region_graph(space)
    if start not in targets:
        raise DomainError(f"region {start!r} has no free floor to start from")
    order: list[str] = []

    def visit(name: str) -> None:
        order.append(name)
        here = np.asarray(targets[name])
        nxt = sorted((n for n in adj.get(name, ()) if n in targets),
                     key=lambda n: float(np.hypot(*(np.asarray(targets[n]) - here))))
        for n in nxt:
            if n not in order:
                visit(n)

    visit(start)
    return [(name, targets[name]) for name in order]


# --------------------------------------------------------------------------- odometry


def odometry_readings(
    true_poses: np.ndarray, odometry: Odometry, rng: np.random.Generator | None
) -> np.ndarray:
    """(T, 3) dead-reckoned poses (metres, radians) from the wheel displacements between
    consecutive true poses, each disturbed by the slip noise of eq. 2.2 (none without
    ``rng``); the first pose is the true one."""
    true_poses = np.asarray(true_poses, dtype=float)
    d = np.diff(true_poses[:, :2], axis=0)
    d_theta = np.array([wrap_angle(a) for a in np.diff(true_poses[:, 2])])
    mid = true_poses[:-1, 2] + 0.5 * d_theta
    # the travelled distance signed by whether the move was forward along the mid heading
    d_rho = np.hypot(d[:, 0], d[:, 1]) * np.sign(
        np.cos(mid) * d[:, 0] + np.sin(mid) * d[:, 1] + 1e-12)
    right = d_rho + 0.5 * odometry.wheelbase * d_theta
    left = d_rho - 0.5 * odometry.wheelbase * d_theta
    if rng is not None:
        right, left = odometry.measure(rng, right, left)
    return odometry.integrate(true_poses[0], right, left)


@dataclass(frozen=True, eq=False)
class Drive:
    """A recorded drive: per step the true pose, the odometric pose (metres, radians), the
    region label under the robot and the fingerprint perceived there."""

    true_poses: np.ndarray
    odometry: np.ndarray
    labels: tuple[str | None, ...]
    fingerprints: tuple[Fingerprint, ...]

    def __len__(self) -> int:
        return len(self.fingerprints)

    @property
    def travelled(self) -> np.ndarray:
        """(T,) odometric distance travelled since the first step, metres."""
        step = np.hypot(*np.diff(self.odometry[:, :2], axis=0).T)
        return np.concatenate([[0.0], np.cumsum(step)])


def drive(
    world: World,
    poses: np.ndarray,
    perceive,
    odometry: Odometry,
    rng: np.random.Generator,
    progress=None,
) -> Drive:
    """Drive along true ``poses`` (T, 3): noisy odometry, and at each pose the fingerprint
    ``perceive(pose, rng)`` (the sensors and the feature extraction)."""
    poses = np.asarray(poses, dtype=float)
    odo = odometry_readings(poses, odometry, rng)
    labels = tuple(region_at(world, poses[:, :2]))
    fps = []
    for pose in poses:
        fps.append(perceive(pose, rng))
        if progress is not None:
            progress.update(1)
    return Drive(poses, odo, labels, tuple(fps))
