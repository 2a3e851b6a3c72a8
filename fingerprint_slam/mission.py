"""A whole simulated mission: explore, build the map, localize on new paths, report.

:func:`run_mission` explores a world, maps it with loop closing, localizes globally on new
paths with kidnappings while updating the map, compares the POMDP with the stability mode
and the route-consistency localizer, and writes the report (Table 1 of paper 001 side by
side), the map file and the pictures.  :func:`map_log` and :func:`localize_log` do the
mapping and the localization for a real CARMEN log.

Driving (the glue between the simulator and the SLAM modules):

* :func:`free_space_grid` rasterises a world's free floor (cells at least ``margin`` metres
  from every segment standing on the floor, inside a region); :func:`plan_path` finds the
  cheapest grid path between two points with a cost per metre of 1 + ``keep_off`` /
  clearance, which keeps the robot on the mid-line of corridors and doorways (the
  behaviour of thesis §5.3) and smooths it; :func:`resample_path` cuts it into steps of
  Δd metres with headings along the way;
* :func:`exploration_targets` orders the regions depth first from the start with
  backtracking (the exploration strategy of §6.3.1.1: every room whose door is open
  entered at its centre of free space, §5.4; every passage driven, so that the rings of
  corridors are closed); :func:`exploration_route` turns it into waypoints, crossing a
  wide hall again from passage to passage rather than through its centre;
* :func:`drive` turns true poses into noisy odometry (eq. 2.2–2.3) and sensor readings,
  and those into fingerprints.
"""

from __future__ import annotations

import itertools
import json
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import NamedTuple

import numpy as np
import scipy.sparse as sp
from matplotlib.figure import Figure
from scipy.sparse.csgraph import dijkstra
from tqdm.auto import tqdm

from bayesprog.errors import DomainError
from fingerprint_slam.alignment import best_rotation, encode_references
from fingerprint_slam.cost import CostModel
from fingerprint_slam.experiments.report import markdown_table
from fingerprint_slam.features.extract import place_fingerprint
from fingerprint_slam.fingerprint import Feature, Fingerprint, wrap_angle
from fingerprint_slam.io.atomic import atomic_write_text
from fingerprint_slam.io.carmen import read_carmen_scans
from fingerprint_slam.io.mapfile import save_map
from fingerprint_slam.localization import (
    Localizer,
    LocalizerConfig,
    LoopConfig,
    UpdateConfig,
    calibrate_sharpness,
    map_with_loops,
    truth_nodes,
    truth_sets,
    update_map,
)
from fingerprint_slam.mapping import (
    DEFAULT_THETA_LASER,
    MappingConfig,
    build_map,
    calibrate_theta,
    sample_indices,
)
from fingerprint_slam.plots import (
    plot_beliefs,
    plot_entropy,
    plot_fingerprints,
    plot_map,
    save_figure,
)
from fingerprint_slam.route import ael, observed_nodes, route_localize
from fingerprint_slam.sensors import Odometry
from fingerprint_slam.sim.camera import render_panorama
from fingerprint_slam.sim.geometry import Geometry, compile_world, region_at
from fingerprint_slam.sim.lidar import simulate_scan
from fingerprint_slam.sim.sampling import clearance
from fingerprint_slam.sim.world import World, load_world
from fingerprint_slam.stability import long_term_map

__all__ = [
    "CONDITIONS",
    "PAPER_TABLE_1",
    "RESET",
    "Drive",
    "FreeSpace",
    "MissionConfig",
    "Planner",
    "drive",
    "exploration_route",
    "exploration_targets",
    "free_space_grid",
    "localize_log",
    "log_drive",
    "map_log",
    "odometry_readings",
    "passage_points",
    "perturb",
    "plan_path",
    "region_targets",
    "report_markdown",
    "resample_path",
    "revisit_episodes",
    "run_mission",
    "score_loops",
    "touching_regions",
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


def passage_points(space: FreeSpace) -> dict[frozenset[str], tuple[float, float]]:
    """The middle of the passage between every two regions that touch through free floor:
    the mean of the points on the boundary between their 4-neighbour free cells (metres)."""
    points: dict[frozenset[str], list[np.ndarray]] = {}
    lab = np.where(space.free, space.label, -1)
    for a, b, (di, dj) in ((lab[:, :-1], lab[:, 1:], (0, 1)), (lab[:-1, :], lab[1:, :], (1, 0))):
        ok = (a >= 0) & (b >= 0) & (a != b)
        rows, cols = np.nonzero(ok)
        mid = space.xy(rows + di / 2, cols + dj / 2)
        for i, j, xy in zip(a[ok].tolist(), b[ok].tolist(), mid, strict=True):
            points.setdefault(frozenset((space.labels[i], space.labels[j])), []).append(xy)
    return {key: tuple(float(v) for v in np.mean(xy, axis=0)) for key, xy in points.items()}


def touching_regions(space: FreeSpace) -> dict[str, set[str]]:
    """Which regions touch through free floor (4-neighbour cells of different regions)."""
    adj: dict[str, set[str]] = {}
    for a, b in passage_points(space):
        adj.setdefault(a, set()).add(b)
        adj.setdefault(b, set()).add(a)
    return adj


def exploration_targets(space: FreeSpace, start: str) -> list[tuple[str, tuple[float, float]]]:
    """The regions to drive to, in order, from region ``start``: depth first with
    backtracking (§6.3.1.1), every passage between two touching regions driven once out
    and once back, nearest neighbour first (by name among equally near ones: the symmetric
    world has such ties); each with its centre of free space (metres).

    A passage into a region already visited (a corridor that closes a ring) is driven into
    and backed out of: the robot closes the loop and backtracks, as the thesis's
    depth-first exploration does.  A region appears once per arrival.
    """
    targets = region_targets(space)
    adj = touching_regions(space)
    if start not in targets:
        raise DomainError(f"region {start!r} has no free floor to start from")
    order = [start]
    seen, driven = {start}, set()

    def visit(name: str) -> None:
        here = np.asarray(targets[name])
        nxt = sorted((n for n in adj.get(name, ()) if n in targets),
                     key=lambda n: (float(np.hypot(*(np.asarray(targets[n]) - here))), n))
        for n in nxt:
            passage = frozenset((name, n))
            if passage in driven:
                continue
            driven.add(passage)
            order.append(n)
            if n not in seen:
                seen.add(n)
                visit(n)
            order.append(name)

    visit(start)
    return [(name, targets[name]) for name in order]


def exploration_route(space: FreeSpace, start: str, regions: int | None = None,
                      wide: float = 2.0) -> tuple[list[str], list[tuple[float, float]]]:
    """The exploration drive: the regions of :func:`exploration_targets` from ``start``
    (up to the first arrival in the ``regions + 1``-th distinct one, None: all) and the
    waypoints (metres) through them, back to the start at the end.

    A region is driven to its centre of free space, except a wide one (its clearance
    reaches ``wide`` metres: a hall, not a corridor) crossed again from one neighbour to
    another: that crossing goes from passage to passage (:func:`passage_points`), the
    direct way later paths take.  Through its centre only, the office's 10 m wide east hall
    left a path along its west side 1.5–2.8 m from every mapping reading.
    """
    order = exploration_targets(space, start)
    if regions is not None:
        distinct = list(dict.fromkeys(name for name, _ in order))
        if len(distinct) > regions:
            order = order[: next(k for k, (name, _) in enumerate(order)
                                 if name == distinct[regions])]
    names = [name for name, _ in order]
    clearance = {name: float(space.clearance[space.free & (space.label == k)].max(initial=0.0))
                 for k, name in enumerate(space.labels)}
    passages = passage_points(space)
    waypoints: list[tuple[float, float]] = []
    for k, (name, centre) in enumerate(order):
        before, after = names[k - 1] if k else None, names[k + 1] if k + 1 < len(names) else None
        if (name in names[:k] and after is not None and before != after
                and clearance[name] >= wide):
            waypoints += [passages[frozenset((before, name))], passages[frozenset((name, after))]]
        else:
            waypoints.append(centre)
    # the robot comes back to where it started: the exploration ends by closing a loop
    if names[-1] != names[0]:
        names.append(names[0])
        waypoints.append(order[0][1])
    return names, waypoints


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
    region label under the robot and the fingerprint perceived there; ``kidnapped`` lists
    the steps at which the robot was carried elsewhere without its odometry noticing;
    ``extract_ms`` the time the feature extraction took at each step (milliseconds)."""

    true_poses: np.ndarray
    odometry: np.ndarray
    labels: tuple[str | None, ...]
    fingerprints: tuple[Fingerprint, ...]
    kidnapped: tuple[int, ...] = ()
    extract_ms: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.fingerprints)

    @property
    def steps(self) -> np.ndarray:
        """(T,) odometric distance of each step (0 for the first), metres."""
        return np.concatenate([[0.0], np.hypot(*np.diff(self.odometry[:, :2], axis=0).T)])

    @property
    def travelled(self) -> np.ndarray:
        """(T,) odometric distance travelled since the first step, metres."""
        return np.cumsum(self.steps)

    def part(self, start: int, stop: int) -> Drive:
        """Steps ``start..stop-1`` as a drive of their own."""
        kid = tuple(k - start for k in self.kidnapped if start < k < stop)
        ms = None if self.extract_ms is None else self.extract_ms[start:stop]
        return Drive(self.true_poses[start:stop], self.odometry[start:stop],
                     self.labels[start:stop], self.fingerprints[start:stop], kid, ms)


def drive(
    world: World,
    segments: Sequence[np.ndarray],
    sense,
    extract,
    odometry: Odometry,
    rng: np.random.Generator,
    progress=None,
) -> Drive:
    """Drive along the true poses of ``segments`` (each (T_k, 3)), one after the other.

    At every pose ``sense(pose, rng)`` returns the sensor readings (the simulator) and
    ``extract(*readings)`` their fingerprint (timed).  Odometry is noisy (eq. 2.2); between
    two segments the robot is kidnapped: carried to the next segment's start while its
    encoders report one ordinary step straight ahead.
    """
    if not segments:
        raise DomainError("drive needs at least one segment of poses")
    poses, odo, kidnapped = [], [], []
    last = None
    for seg in segments:
        seg = np.asarray(seg, dtype=float)
        if last is None:
            part = odometry_readings(seg, odometry, rng)
        else:
            kidnapped.append(sum(len(p) for p in poses))
            step = float(np.median(np.hypot(*np.diff(seg[:, :2], axis=0).T))) if len(seg) > 1 \
                else 0.15
            # the encoders saw one step straight ahead from the last dead-reckoned pose
            start = last + np.array([step * math.cos(last[2]), step * math.sin(last[2]), 0.0])
            part = odometry_readings(seg, odometry, rng)
            part = _moved(part, start)
        poses.append(seg)
        odo.append(part)
        last = part[-1]
    poses_all, odo_all = np.concatenate(poses), np.concatenate(odo)
    labels = tuple(region_at(world, poses_all[:, :2]))
    fps, ms = [], []
    for pose in poses_all:
        readings = sense(pose, rng)
        t0 = time.perf_counter()
        fps.append(extract(*readings))
        ms.append(1e3 * (time.perf_counter() - t0))
        if progress is not None:
            progress.update(1)
    return Drive(poses_all, odo_all, labels, tuple(fps), tuple(kidnapped), np.array(ms))


def _moved(odometry_poses: np.ndarray, start: np.ndarray) -> np.ndarray:
    """Dead-reckoned poses re-anchored so that the first one is ``start`` (rigid motion)."""
    first = odometry_poses[0]
    turn = wrap_angle(float(start[2] - first[2]))
    c, s = math.cos(turn), math.sin(turn)
    rel = odometry_poses[:, :2] - first[:2]
    xy = start[:2] + np.column_stack([c * rel[:, 0] - s * rel[:, 1], s * rel[:, 0] + c * rel[:, 1]])
    theta = (odometry_poses[:, 2] + turn + math.pi) % (2 * math.pi) - math.pi
    return np.column_stack([xy, theta])


# --------------------------------------------------------------------------- evaluation


def revisit_episodes(true_xy: np.ndarray, travelled: np.ndarray, radius: float = 1.0,
                     gap: float = 8.0, min_length: float = 3.0) -> list[tuple[int, int]]:
    """The ground-truth loop closures of a drive: maximal runs of steps (start, stop) where
    the robot is within ``radius`` metres of a place it passed more than ``gap`` metres of
    travel earlier, runs closer than 1 m of travel joined, those shorter than
    ``min_length`` metres dropped: a loop is closed on a topological map by following the
    robot along old nodes (two places or more, 3 m), and a junction crossed for a metre
    holds nothing to follow."""
    true_xy = np.asarray(true_xy, dtype=float)
    flags = np.zeros(len(true_xy), dtype=bool)
    for t in range(len(true_xy)):
        earlier = travelled < travelled[t] - gap
        if earlier.any():
            flags[t] = np.hypot(*(true_xy[earlier] - true_xy[t]).T).min() < radius
    runs: list[list[int]] = []
    for t in np.flatnonzero(flags):
        if runs and travelled[t] - travelled[runs[-1][1]] < 1.0:
            runs[-1][1] = int(t)
        else:
            runs.append([int(t), int(t)])
    return [(a, b + 1) for a, b in runs if travelled[b] - travelled[a] >= min_length]


def _member_distance(topomap, assignment, true_xy, node_id, point, before: int) -> float:
    """Distance (m) from ``point`` to the nearest reading mapped into ``node_id`` before
    step ``before``."""
    idx = np.flatnonzero(assignment[:before] == node_id)
    if idx.size == 0:
        pose = topomap.node(node_id).true_pose
        return math.inf if pose is None else math.dist(pose[:2], point)
    return float(np.hypot(*(true_xy[idx] - point).T).min())


def score_loops(result, explore: Drive, episodes: list[tuple[int, int]],
                false_distance: float = 2.0) -> dict:
    """Loop closures against ground truth: an episode is detected when a loop closes while
    it lasts; a closure is a false merge when the old node it found the robot in (or an old
    node a new one was merged into) is more than ``false_distance`` metres from where the
    robot (or the new node's readings) truly was."""
    xy = explore.true_poses[:, :2]
    detected = [any(a <= e.step < b for e in result.events) for a, b in episodes]
    false = []
    for e in result.events:
        wrong = _member_distance(result.topomap, result.assignment, xy, e.into, xy[e.step],
                                 e.start) > false_distance
        if wrong:
            false.append({"step": e.step, "into": e.into})
    return {"episodes": [list(map(int, ep)) for ep in episodes],
            "detected": [bool(d) for d in detected],
            "events": [{"step": e.step, "start": e.start, "into": e.into,
                        "merged": [list(p) for p in e.merged]} for e in result.events],
            "false": false}


def _convergence(entropy: np.ndarray, threshold: float) -> int:
    below = np.flatnonzero(entropy < threshold)
    return int(below[0]) if below.size else len(entropy)


def perturb(fp: Fingerprint, rng: np.random.Generator, noise: bool, occlusion: float
            ) -> Fingerprint:
    """A harder view of a place, after the test conditions of paper 004 (Tables 1–2).

    ``noise``: bearings jittered by 2° and 3 spurious features (``v`` or a random hue,
    certainty 0.6–0.9) added at random bearings; ``occlusion``: the fraction of the circle
    (0.25, 0.5) hidden behind a random obstacle, whose features are removed.
    """
    features = list(fp.features)
    if occlusion > 0:
        centre = rng.uniform(-math.pi, math.pi)
        half = math.pi * occlusion
        kept = [f for f in features if abs(wrap_angle(f.angle - centre)) > half]
        features = kept or features[:1]
    if noise:
        features = [Feature(f.symbol, f.angle + rng.normal(0.0, math.radians(2.0)),
                            f.uncertainty, f.sensor) for f in features]
        for _ in range(3):
            symbol = str(rng.choice(["v", "A", "E", "I", "M"]))
            features.append(Feature(symbol, rng.uniform(-math.pi, math.pi),
                                    rng.uniform(0.6, 0.9), "camera"))
    return Fingerprint(tuple(sorted(features, key=lambda f: f.angle)))


@dataclass(frozen=True)
class MissionConfig:
    """What a simulated mission does (``None``: the full-size default, or the quick one).

    world: a built-in world name or a world-file path; seed: every random choice;
    quick: small sizes (what the tests use): exploration of the first 4 regions, 2 paths
    of 6 m, 1 kidnapping; delta_d: metres between fingerprints; paths, min_path_length
    (metres), kidnappings: the localization test; recovery_steps: the steps a kidnapped
    robot has to find its node again; calibration_length: metres of exploration θ is
    calibrated on; theta / sharpness: fixed values instead of calibrated ones; camera:
    False for laser-only fingerprints.
    """

    world: str = "office"
    seed: int = 0
    quick: bool = False
    delta_d: float = 0.15
    paths: int | None = None
    min_path_length: float | None = None
    kidnappings: int | None = None
    recovery_steps: int = 5
    calibration_length: float = 5.0
    theta: float | None = None
    sharpness: float | None = None
    camera: bool = True
    explore_regions: int | None = None

    def sizes(self) -> tuple[int, float, int, int | None]:
        """(paths, min_path_length m, kidnappings, explored regions) after defaults."""
        paths = self.paths if self.paths is not None else (2 if self.quick else 10)
        length = self.min_path_length or (6.0 if self.quick else 25.0)
        kidnap = self.kidnappings if self.kidnappings is not None else (1 if self.quick else 7)
        regions = self.explore_regions or (4 if self.quick else None)
        return paths, float(length), min(kidnap, paths), regions


#: sensor resetting of the mission's localizer (nats, :func:`~fingerprint_slam.localization.
#: relocalize`): on kidnappings spliced into the paths of a calibration seed of the office it
#: kept 6/6 recoveries and gave the best success of 3, 5, 8 and none (91.0 % against 90.7 %)
RESET = 3.0

#: the motion states of the mission's localizer (:func:`~fingerprint_slam.localization.
#: node_motion`): a node's stay in 4 phases and the neighbour it was entered from.  On the
#: office mission (seed 0) the thesis's one state per node lagged a place behind in the
#: look-alike corridors: 18 wrong steps after convergence, against 1 with these (and 0
#: with the crossing's copies joined, :class:`~fingerprint_slam.localization.LoopConfig`)
MOTION = {"phases": 4, "directed": True}

#: Table 1 of paper 001 (indoor localization with POMDP)
PAPER_TABLE_1 = {
    "fingerprints": "1024 samples",
    "distance": "250 m",
    "scenarios": "10/10",
    "kidnapping": "7/7",
    "ga": "81%",
    "pomdp": "100%",
    "loops": "5/5",
}


class _Setup(NamedTuple):
    world: World
    geometry: Geometry
    space: FreeSpace
    planner: Planner
    targets: dict[str, tuple[float, float]]
    sense: Callable
    odometry: Odometry
    cost: CostModel


def _setup(config: MissionConfig) -> _Setup:
    world = load_world(config.world)
    geometry = compile_world(world)
    space = free_space_grid(world, geometry)

    def sense(pose, rng):
        scan = simulate_scan(geometry, pose, rng=rng)
        image = render_panorama(geometry, pose, rng=rng) if config.camera else None
        return scan, image

    return _Setup(world, geometry, space, Planner(space), region_targets(space), sense,
                  Odometry(), CostModel.with_uncertainty())


def _start_region(world: World, targets) -> str:
    for kind in ("corridor", "hallway", "crossing", "outdoor", "room"):
        for region in world.regions:
            if region.kind == kind and region.id in targets:
                return region.id
    raise DomainError(f"world {world.name!r}: no region with free floor to start in")


def _calibrate(explore: Drive, cost: CostModel, config: MissionConfig) -> tuple[float, float]:
    """θ on the first ``calibration_length`` metres (its real places from the region labels)
    and β on the exploration's own off-line map (in-sample: no test path is used).

    β is fitted on the costs against the nodes' means alone: against the exemplars too,
    every reading would find itself among its node's views at cost 0 and β would run to
    its bound, while the test paths pass 0–0.3 m beside the mapping readings."""
    mapping = MappingConfig(delta_d=config.delta_d)
    theta = config.theta
    if theta is None:
        k = max(3, int(np.searchsorted(explore.travelled, config.calibration_length)))
        labels = [lab for lab in explore.labels[:k] if lab is not None]
        changes = sum(1 for a, b in itertools.pairwise(labels) if a != b)
        theta = calibrate_theta(explore.fingerprints[:k], changes, cost, mapping)
    beta = config.sharpness
    if beta is None:
        offline, assignment = build_map(explore.fingerprints, explore.odometry, cost,
                                        replace(mapping, theta=theta))
        refs = encode_references(offline.means, cost)
        costs = np.stack([best_rotation(fp, refs, cost)[0]
                          for fp in explore.fingerprints])
        truth = np.array([offline.index(int(i)) for i in assignment])
        beta = calibrate_sharpness(costs, truth)
    return float(theta), float(beta)


def _path_between(setup: _Setup, rng, names: list[str], min_length: float, step: float,
                  start: str | None = None):
    """A new path (true poses every ``step`` m) between two region centres, at least
    ``min_length`` metres, its waypoints moved by up to 0.3 m."""
    for _ in range(200):
        a = start or str(rng.choice(names))
        b = str(rng.choice(names))
        if a == b:
            continue
        ends = [np.asarray(setup.targets[n]) + rng.uniform(-0.3, 0.3, 2) for n in (a, b)]
        try:
            pts = setup.planner.path(ends[0], ends[1])
        except DomainError:
            continue
        poses = resample_path(pts, step)
        if len(poses) * step >= min_length:
            return poses
    raise DomainError(f"no path of {min_length} m found between the mapped regions")


def _localize(topomap, drive_: Drive, cost, lconf, uconf, member_xy, member_node):
    """Localization of one drive from a uniform belief, updating the map when confident;
    returns the map after it and the per-step records."""
    localizer = Localizer(topomap, cost, lconf)
    belief = localizer.uniform()
    steps = drive_.steps
    rows = {"best": [], "entropy": [], "ga_best": [], "beliefs": [], "ms": []}
    updates = 0
    for t, fp in enumerate(drive_.fingerprints):
        t0 = time.perf_counter()
        res = localizer.step(belief, float(steps[t]) if t else None, fp)
        rows["ms"].append(1e3 * (time.perf_counter() - t0))
        belief = res.state
        rows["best"].append(res.best)
        rows["entropy"].append(res.entropy)
        rows["ga_best"].append(int(np.argmin(res.costs)))
        rows["beliefs"].append(res.belief)
        updated, node = update_map(topomap, res.belief, fp, cost, uconf, res.costs)
        if node is not None:
            topomap, updates = updated, updates + 1
            localizer = localizer.with_map(topomap)
    out = {k: np.asarray(v) for k, v in rows.items()}
    out["places"] = truth_sets(topomap, member_xy, member_node, drive_.true_poses[:, :2])
    out["truth"] = truth_nodes(topomap, member_xy, member_node, drive_.true_poses[:, :2])
    out["updates"] = updates
    return topomap, out


def _path_scores(rec: dict, kidnapped: Sequence[int], confident: float, recovery: int) -> dict:
    steps = np.arange(len(rec["best"]))
    ok = rec["places"][steps, rec["best"]]
    strict = rec["best"] == rec["truth"]
    conv = _convergence(rec["entropy"], confident)
    counted = np.zeros(len(ok), dtype=bool)
    counted[conv:] = True
    recovered = []
    for k in kidnapped:
        counted[k : k + recovery] = False
        window = slice(k, k + recovery)
        recovered.append(bool(ok[window].any()))
    return {
        "steps": len(ok),
        "converged_at": conv,
        "counted": int(counted.sum()),
        "correct": int((ok & counted).sum()),
        "correct_nearest": int((strict & counted).sum()),
        "ga_correct": int(rec["places"][steps, rec["ga_best"]].sum()),
        "ga_correct_nearest": int((rec["ga_best"] == rec["truth"]).sum()),
        "final_correct": bool(ok[-1]),
        "recovered": recovered,
        "updates": int(rec["updates"]),
    }


CONDITIONS = (("original", False, 0.0), ("noise", True, 0.0),
              ("noise + 25% occlusion", True, 0.25), ("noise + 50% occlusion", True, 0.5))


def _compare(topomap, parts: Sequence[Drive], setup: _Setup, lconf, mapping, member_xy,
             member_node, rng) -> dict:
    """POMDP with fingerprints, the stability mode and the route-consistency localizer on
    the same drives under the conditions of paper 004: success and AEL at the observed
    places of each drive (where the route localizer gives its estimates)."""
    plain = Localizer(topomap, setup.cost, lconf)
    stable = Localizer(long_term_map(topomap), setup.cost, lconf)
    out = {}
    for name, noise, occlusion in CONDITIONS:
        scores = {m: {"correct": 0, "total": 0, "ael": 0.0} for m in ("pomdp", "stability",
                                                                       "route")}
        for part in parts:
            fps = [perturb(fp, rng, noise, occlusion) if (noise or occlusion) else fp
                   for fp in part.fingerprints]
            places = observed_nodes(fps, part.odometry, setup.cost, mapping)
            if len(places) < 2:
                continue
            at = np.array([p.middle for p in places[1:]])
            xy = part.true_poses[at, :2]
            truth = truth_nodes(topomap, member_xy, member_node, xy)
            right = truth_sets(topomap, member_xy, member_node, xy)
            route = route_localize(topomap, fps, part.odometry, setup.cost, mapping=mapping)
            results = {"route": (route.estimate, route.end_weights)}
            for method, localizer in (("pomdp", plain), ("stability", stable)):
                run = localizer.run(part.steps, fps)
                results[method] = (run.best[at], run.beliefs[at])
            for method, (estimate, weights) in results.items():
                scores[method]["correct"] += int(right[np.arange(len(at)), estimate].sum())
                scores[method]["total"] += len(truth)
                scores[method]["ael"] += ael(weights, truth)
        for method in scores.values():
            method["success"] = method["correct"] / max(1, method["total"])
        out[name] = scores
    return out


def _progress(enabled: bool, total: int, desc: str):
    return tqdm(total=total, desc=desc, disable=not enabled, leave=False)


def run_mission(config: MissionConfig, out: str | Path, *, progress: bool = True) -> dict:
    """The whole simulated mission; writes ``out``/report.md, report.json, map.json and the
    pictures, and returns the report's JSON object.

    1. explore the world depth first (§6.3.1.1) and build the map with loop closing
       (:func:`~fingerprint_slam.localization.map_with_loops`), θ calibrated on the first
       5 m and β on the exploration's own map;
    2. drive new paths between the mapped places, some with a kidnapping, and localize
       globally on each from a uniform belief, the map updated when confident;
    3. compare POMDP, stability mode and route consistency on the same drives under noise
       and occlusion.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    n_paths, min_length, n_kidnap, regions = config.sizes()
    rng = np.random.default_rng(config.seed)
    setup = _setup(config)
    timings: dict[str, float] = {}

    # 1. exploration and mapping with loop closing
    clock = time.perf_counter()
    _, waypoints = exploration_route(setup.space, _start_region(setup.world, setup.targets),
                                     regions or None)
    poses = resample_path(plan_path(setup.planner, waypoints), config.delta_d)
    with _progress(progress, len(poses), "exploring") as bar:
        explore = drive(setup.world, [poses], setup.sense, place_fingerprint, setup.odometry,
                        rng, bar)
    timings["explore_s"] = time.perf_counter() - clock
    theta, beta = _calibrate(explore, setup.cost, config)
    mapping = MappingConfig(theta=theta, delta_d=config.delta_d)
    lconf = LocalizerConfig(sharpness=beta, delta_d=config.delta_d, reset=RESET, **MOTION)
    uconf = UpdateConfig(confident=lconf.confident)
    clock = time.perf_counter()
    with _progress(progress, len(explore), "mapping") as bar:
        slam = map_with_loops(explore.fingerprints, explore.odometry, setup.cost, mapping, lconf,
                              LoopConfig(), uconf, true_poses=explore.true_poses,
                              labels=explore.labels, name=setup.world.name, progress=bar)
    timings["mapping_s"] = time.perf_counter() - clock
    topomap = slam.topomap.with_meta(world=setup.world.name, seed=config.seed, theta=theta,
                                     sharpness=beta)
    loops = score_loops(slam, explore, revisit_episodes(explore.true_poses[:, :2],
                                                        explore.travelled))
    member_xy, member_node = explore.true_poses[:, :2], slam.assignment

    # 2. localization on new paths, with kidnappings and map update
    visited = sorted({lab for lab in explore.labels if lab in setup.targets})
    drives = []
    for i in range(n_paths):
        first = _path_between(setup, rng, visited, min_length, config.delta_d)
        segments = [first]
        if i < n_kidnap:
            k = int(len(first) * rng.uniform(0.4, 0.6))
            here = first[k, :2]
            far = [n for n in visited if math.dist(setup.targets[n], here) > 8.0] or visited
            rest = _path_between(setup, rng, visited, 0.5 * min_length, config.delta_d,
                                 start=str(rng.choice(far)))
            segments = [first[:k], rest]
        drives.append(segments)
    records, scores = [], []
    clock = time.perf_counter()
    with _progress(progress, sum(len(s) for segs in drives for s in segs), "localizing") as bar:
        for segments in drives:
            d = drive(setup.world, segments, setup.sense, place_fingerprint, setup.odometry,
                      rng, bar)
            topomap, rec = _localize(topomap, d, setup.cost, lconf, uconf, member_xy,
                                     member_node)
            rec["drive"] = d
            records.append(rec)
            scores.append(_path_scores(rec, d.kidnapped, lconf.confident,
                                       config.recovery_steps))
    timings["localization_s"] = time.perf_counter() - clock

    # 3. the three localizers side by side
    parts = []
    for rec in records:
        d = rec["drive"]
        cuts = [0, *d.kidnapped, len(d)]
        parts += [d.part(a, b) for a, b in itertools.pairwise(cuts) if b - a > 10]
    clock = time.perf_counter()
    comparison = _compare(topomap, parts, setup, lconf, mapping, member_xy, member_node,
                          np.random.default_rng(config.seed + 1))
    timings["comparison_s"] = time.perf_counter() - clock

    report = _summary(config, setup, explore, slam, topomap, loops, records, scores,
                      comparison, theta, beta, timings)
    save_map(topomap, out / "map.json")
    _figures(out, setup, explore, slam, topomap, records, lconf.confident)
    _write_report(out, report)
    return report


def _summary(config, setup, explore, slam, topomap, loops, records, scores, comparison,
             theta, beta, timings) -> dict:
    kinds = {r.id: r.kind for r in setup.world.regions}
    rooms = sorted(r for r, k in kinds.items() if k == "room")
    visited_rooms = sorted({lab for lab in explore.labels if lab in rooms})
    labels = [n.label for n in topomap.nodes]
    steps = sum(s["steps"] for s in scores)
    ms = np.concatenate([rec["ms"] + rec["drive"].extract_ms for rec in records])
    recovered = [r for s in scores for r in s["recovered"]]
    return {
        "world": setup.world.name,
        "seed": config.seed,
        "quick": config.quick,
        "nodes": len(topomap),
        "edges": len(topomap.edges),
        "rooms": len(rooms),
        "rooms_visited": len(visited_rooms),
        "nodes_per_visited_room": {r: labels.count(r) for r in visited_rooms},
        "corridor_nodes": sum(1 for lab in labels if lab is not None and kinds.get(lab) in
                              ("corridor", "crossing", "hallway", "outdoor")),
        "exploration_m": round(float(explore.travelled[-1]), 2),
        "exploration_samples": len(explore),
        "paths": len(records),
        "samples": steps,
        "distance_m": round(float(sum(rec["drive"].travelled[-1] for rec in records)), 2),
        "localization_success": sum(s["correct"] for s in scores)
        / max(1, sum(s["counted"] for s in scores)),
        "ga_only_success": sum(s["ga_correct"] for s in scores) / max(1, steps),
        "localization_success_nearest": sum(s["correct_nearest"] for s in scores)
        / max(1, sum(s["counted"] for s in scores)),
        "ga_only_success_nearest": sum(s["ga_correct_nearest"] for s in scores) / max(1, steps),
        "scenarios_successful": sum(1 for s in scores if s["converged_at"] < s["steps"]
                                    and s["final_correct"]),
        "kidnappings": len(recovered),
        "kidnappings_recovered": int(sum(recovered)),
        "loop_closures": len(loops["episodes"]),
        "loop_closures_detected": int(sum(loops["detected"])),
        "loops_closed": len(loops["events"]),
        "false_merges": len(loops["false"]),
        "mean_step_ms": float(ms.mean()),
        "map_updates": int(sum(s["updates"] for s in scores)),
        "theta": theta,
        "sharpness": beta,
        "per_path": scores,
        "loops": loops,
        "comparison": comparison,
        "timings_s": {k: round(v, 1) for k, v in timings.items()},
    }


def _figures(out: Path, setup, explore, slam, topomap, records, confident: float) -> None:
    ax = plot_map(topomap, setup.geometry, path=explore.true_poses)
    save_figure(ax.figure, out / "map.png")
    rec = records[0]
    ax = plot_beliefs(rec["beliefs"], rec["truth"], title="belief over the nodes, path 1")
    save_figure(ax.figure, out / "belief.png")
    fig = Figure(figsize=(12, 6))
    top, bottom = fig.subplots(2, 1)
    plot_entropy(rec["entropy"], {"kidnapping": rec["drive"].kidnapped}, threshold=confident,
                 ax=top, title="entropy of the belief, path 1")
    plot_entropy(slam.entropy, {"loop closed": [e.step for e in slam.events]}, ax=bottom,
                 title="entropy while mapping (exploration)")
    fig.tight_layout()
    save_figure(fig, out / "entropy.png")
    nodes = topomap.nodes[: min(10, len(topomap))]
    ax = plot_fingerprints([n.mean for n in nodes], [f"node {n.id} ({n.label})" for n in nodes],
                           title="mean fingerprints of the first nodes")
    save_figure(ax.figure, out / "fingerprints.png")


def _pct(x: float) -> str:
    return f"{100 * x:.1f}%"


def report_markdown(report: dict) -> str:
    """The mission report in Markdown: Table 1 of paper 001 side by side with this run."""
    r = report
    table = (
        ("Fingerprints", PAPER_TABLE_1["fingerprints"], f"{r['samples']} samples"),
        ("Distance travelled", PAPER_TABLE_1["distance"], f"{r['distance_m']:.0f} m"),
        ("Scenarios", PAPER_TABLE_1["scenarios"], f"{r['scenarios_successful']}/{r['paths']}"),
        ("Kidnapping", PAPER_TABLE_1["kidnapping"],
         f"{r['kidnappings_recovered']}/{r['kidnappings']}"),
        ("Fingerprint Matching (GA)", PAPER_TABLE_1["ga"], _pct(r["ga_only_success"])),
        ("POMDP localization", PAPER_TABLE_1["pomdp"], _pct(r["localization_success"])),
        ("Loop closing", PAPER_TABLE_1["loops"],
         f"{r['loop_closures_detected']}/{r['loop_closures']} "
         f"({r['false_merges']} false merges)"),
    )
    lines = [
        f"# Topological SLAM mission: world `{r['world']}`, seed {r['seed']}"
        + (" (quick)" if r["quick"] else ""),
        "",
        "## Table 1 of paper 001, side by side",
        "",
        markdown_table(("", "paper (001, Table 1)", "this run"), table),
        "",
        "## The map",
        "",
        f"{r['nodes']} nodes and {r['edges']} edges from {r['exploration_samples']} fingerprints "
        f"over {r['exploration_m']:.0f} m of exploration (θ = {r['theta']:.2f}, calibrated on "
        f"the first 5 m; β = {r['sharpness']:.2f}, calibrated on the exploration's own map). "
        f"Ground truth: {r['rooms']} rooms, {r['rooms_visited']} visited (the others are behind "
        f"closed or half-open doors); {r['corridor_nodes']} nodes lie in corridors, crossings "
        "and halls.",
        "",
        markdown_table(("visited room", "nodes"),
                       tuple(r["nodes_per_visited_room"].items())),
        "",
        "![map](map.png)",
        "",
        "## Localization",
        "",
        f"{r['paths']} new paths, {r['samples']} fingerprints, {r['distance_m']:.0f} m, global "
        f"localization from a uniform belief on each; {r['kidnappings']} kidnappings. The "
        f"belief is over {MOTION['phases']} phases of the stay in each node and the neighbour "
        "it was entered from (`mission.MOTION`), reported over the nodes. A step "
        "succeeds when the most probable node is the robot's place: a node one of whose "
        "mapping readings lies within 0.75 m of the distance to the nearest mapping reading "
        "(the nearest node, the one across a place boundary, a node mapped twice over the "
        "same place). Success is counted from the first step whose entropy is under the "
        "confidence level (1 nat), without the 5 recovery steps after each kidnapping; a "
        "scenario succeeds when its path ends on a right node; a kidnapping is recovered when "
        "a right node is found again within 5 steps. With the nearest node only as the truth: "
        f"POMDP {_pct(r['localization_success_nearest'])}, GA alone "
        f"{_pct(r['ga_only_success_nearest'])}. "
        f"Mean step: {r['mean_step_ms']:.1f} ms (feature extraction, matching, belief update; "
        f"the simulator's rendering excluded). Map updates: {r['map_updates']}.",
        "",
        markdown_table(("path", "steps", "converged at", "success after convergence",
                        "GA only", "kidnappings recovered"),
                       tuple((k + 1, s["steps"], s["converged_at"],
                              _pct(s["correct"] / max(1, s["counted"])),
                              _pct(s["ga_correct"] / max(1, s["steps"])),
                              f"{sum(s['recovered'])}/{len(s['recovered'])}")
                             for k, s in enumerate(r["per_path"]))),
        "",
        "![belief](belief.png)",
        "",
        "![entropy](entropy.png)",
        "",
        "## POMDP, stability mode and route consistency",
        "",
        "The same drives (split at the kidnappings), evaluated at the places the route "
        "localizer detects; conditions after paper 004 (noise: 2° bearing jitter and 3 "
        "spurious features; occlusion: a random sector of the circle hidden). AEL is paper "
        "003's accumulated error (lower is better).",
        "",
        markdown_table(
            ("condition", "POMDP", "stability (LTM)", "route consistency", "AEL POMDP",
             "AEL stability", "AEL route", "places"),
            tuple((name, _pct(c["pomdp"]["success"]), _pct(c["stability"]["success"]),
                   _pct(c["route"]["success"]), round(c["pomdp"]["ael"], 2),
                   round(c["stability"]["ael"], 2), round(c["route"]["ael"], 2),
                   c["pomdp"]["total"]) for name, c in r["comparison"].items())),
        "",
        "## Loop closing",
        "",
        f"{r['loop_closures']} revisits in the exploration (ground truth: the robot back "
        "within 1 m of a place passed more than 8 m of travel earlier, for at least 3 m); "
        f"{r['loop_closures_detected']} detected, {r['loops_closed']} loops closed, "
        f"{r['false_merges']} false merges (closed into a node whose readings lie more than "
        "2 m from the robot).",
        "",
        "![fingerprints](fingerprints.png)",
        "",
        f"Timings (s): {r['timings_s']}",
        "",
    ]
    return "\n".join(lines)


def _write_report(out: Path, report: dict) -> None:
    atomic_write_text(out / "report.json", json.dumps(report, indent=1, default=_json) + "\n")
    atomic_write_text(out / "report.md", report_markdown(report))


def _json(value):
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"{type(value).__name__} is not JSON serialisable")


# --------------------------------------------------------------------------- real logs


def log_drive(path: str | Path, *, start: float = 0.0, stop: float = 1.0,
              delta_d: float = 0.15, seed: int = 0, progress: bool = False) -> Drive:
    """The readings of a CARMEN log as a drive of laser-only fingerprints every Δd metres.

    The part from fraction ``start`` to ``stop`` of the log's scans is used.  The logged
    (pose-corrected) laser poses are the ground truth; the odometry is made from them with
    the noise of eq. 2.2 (seeded), since these logs carry no raw odometry.
    """
    if not 0.0 <= start < stop <= 1.0:
        raise DomainError(f"log part [{start}, {stop}] must satisfy 0 <= start < stop <= 1")
    scans = list(read_carmen_scans(path))
    if not scans or any(s.pose is None for s in scans):
        raise DomainError(f"{path}: the log has no laser scans with poses")
    scans = scans[int(start * len(scans)) : max(int(stop * len(scans)), 1)]
    poses = np.array([s.pose for s in scans])
    keep = sample_indices(poses, delta_d)
    scans = [scans[k] for k in keep]
    poses = poses[keep]
    rng = np.random.default_rng(seed)
    odo = odometry_readings(poses, Odometry(), rng)
    fps, ms = [], []
    with _progress(progress, len(scans), "fingerprints") as bar:
        for scan in scans:
            t0 = time.perf_counter()
            fps.append(place_fingerprint(scan, None))
            ms.append(1e3 * (time.perf_counter() - t0))
            bar.update(1)
    return Drive(poses, odo, (None,) * len(scans), tuple(fps), (), np.array(ms))


def map_log(path: str | Path, out: str | Path, *, start: float = 0.0, stop: float = 1.0,
            theta: float | None = None, delta_d: float = 0.15, seed: int = 0,
            loops: bool = False, progress: bool = True) -> dict:
    """Build a map from (part of) a CARMEN log and save it to ``out``.

    Off-line mapping by default, as the paper built its maps; ``loops=True`` runs the
    mapping with loop closing (:func:`~fingerprint_slam.localization.map_with_loops`),
    which on the laser-only fingerprints of Freiburg 079 merged look-alike places (200 m
    of the log's first half into 16 nodes, 4 loops closed).  θ defaults to
    :data:`~fingerprint_slam.mapping.DEFAULT_THETA_LASER`; β is calibrated on the map
    built off-line from the same readings.  Returns a summary.
    """
    d = log_drive(path, start=start, stop=stop, delta_d=delta_d, seed=seed, progress=progress)
    theta = DEFAULT_THETA_LASER if theta is None else theta
    cost = CostModel.with_uncertainty()
    _, beta = _calibrate(d, cost, MissionConfig(theta=theta, delta_d=delta_d))
    mapping = MappingConfig(theta=theta, delta_d=delta_d)
    lconf = LocalizerConfig(sharpness=beta, delta_d=delta_d)
    closed = 0
    if loops:
        with _progress(progress, len(d), "mapping") as bar:
            slam = map_with_loops(d.fingerprints, d.odometry, cost, mapping, lconf, LoopConfig(),
                                  UpdateConfig(confident=lconf.confident),
                                  true_poses=d.true_poses, name=Path(path).name, progress=bar)
        topomap, closed = slam.topomap, len(slam.events)
    else:
        topomap, _ = build_map(d.fingerprints, d.odometry, cost, mapping,
                               true_poses=d.true_poses, name=Path(path).name)
    topomap = topomap.with_meta(source=str(path), part=[start, stop], theta=theta,
                                sharpness=beta, delta_d=delta_d, loops=loops)
    save_map(topomap, out)
    return {"log": str(path), "part": [start, stop], "readings": len(d),
            "distance_m": round(float(d.travelled[-1]), 2), "nodes": len(topomap),
            "edges": len(topomap.edges), "loops_closed": closed, "theta": theta,
            "sharpness": beta, "map": str(out)}


def localize_log(path: str | Path, topomap, out: str | Path, *, start: float = 0.0,
                 stop: float = 1.0, seed: int = 1, progress: bool = True) -> dict:
    """Localize (part of) a CARMEN log on a saved map, globally from a uniform belief.

    Ground truth: the map node whose true pose (the mean logged pose of its readings) is
    nearest to the logged pose.  Success is counted after convergence (entropy under the
    confidence level).  Writes ``out``/report.json, report.md and the pictures.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    meta = topomap.meta
    delta_d = float(meta.get("delta_d", 0.15))
    lconf = LocalizerConfig(sharpness=float(meta.get("sharpness", 1.0)), delta_d=delta_d,
                            reset=RESET, **MOTION)
    d = log_drive(path, start=start, stop=stop, delta_d=delta_d, seed=seed, progress=progress)
    truth_xy = topomap.true_poses()[:, :2]
    if np.isnan(truth_xy).any():
        raise DomainError(f"map {topomap.name!r} has nodes without a true pose: no ground truth")
    localizer = Localizer(topomap, CostModel.with_uncertainty(), lconf)
    t0 = time.perf_counter()
    run = localizer.run(d.steps, d.fingerprints)
    step_ms = 1e3 * (time.perf_counter() - t0) / len(d)
    truth = np.array([int(np.argmin(np.hypot(*(truth_xy - p).T))) for p in d.true_poses[:, :2]])
    places = np.zeros((len(d), len(topomap)), dtype=bool)
    places[np.arange(len(d)), truth] = True
    rec = {"best": run.best, "entropy": run.entropy, "ga_best": run.costs.argmin(axis=1),
           "truth": truth, "places": places, "updates": 0}
    score = _path_scores(rec, (), lconf.confident, 0)
    report = {
        "log": str(path), "part": [start, stop], "map": topomap.name, "nodes": len(topomap),
        "readings": len(d), "distance_m": round(float(d.travelled[-1]), 2),
        "converged_at": score["converged_at"],
        "localization_success": score["correct"] / max(1, score["counted"]),
        "ga_only_success": score["ga_correct"] / max(1, score["steps"]),
        "mean_step_ms": float(np.mean(d.extract_ms) + step_ms),
    }
    atomic_write_text(out / "report.json", json.dumps(report, indent=1, default=_json) + "\n")
    atomic_write_text(out / "report.md", "\n".join([
        f"# Localization of `{Path(path).name}` on map `{topomap.name}`", "",
        markdown_table(("", "value"), tuple((k, v) for k, v in report.items())), "",
        "Laser-only fingerprints; ground truth: the map node nearest to the logged pose; "
        "success counted from the first step whose entropy is under "
        f"{lconf.confident} nats.", "", "![belief](belief.png)", "", "![entropy](entropy.png)",
        ""]))
    save_figure(plot_beliefs(run.beliefs, truth).figure, out / "belief.png")
    save_figure(plot_entropy(run.entropy, threshold=lconf.confident).figure, out / "entropy.png")
    return report
