"""Automatic topological mapping with fingerprints of places (thesis §6.3.1.2, §6.3.2).

The robot takes a fingerprint every Δd metres (15 cm) or Δt seconds and compares it with
the previous one:

    prob_matching = P(f_i | f_{i−1}) = 1 / (1 + GA*(f_i, f_{i−1}))
    dissimilarity(f_i, f_{i−1}) = 1 − prob_matching

with GA* the global alignment with uncertainty, best over the rotations of f_i.  When the
dissimilarity exceeds θ, an important change of the environment has happened: f_i opens a
new node, and an edge carrying the odometry displacement joins it to the previous node.
Every node thus gathers a run of similar fingerprints, which :func:`mean_fingerprint`
clusters into one representative with per-feature re-observation counts.

θ is calibrated, as the paper did, on a small part of a world (:func:`calibrate_theta`):
the value that makes the nodes of a 5 m stretch match its real structure.  The defaults
:data:`DEFAULT_THETA` and :data:`DEFAULT_THETA_LASER` (laser-only fingerprints) were
calibrated so on the first 5 m of the office exploration; the mission recalibrates on its
own first 5 m.

The fingerprints come from :func:`fingerprint_slam.features.extract.place_fingerprint`
(laser corners, camera edges and colour patches, thesis §3.4.3).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
from scipy.spatial import cKDTree

from bayesprog.errors import DomainError
from fingerprint_slam.alignment import best_rotation, encode_references
from fingerprint_slam.cost import CostModel
from fingerprint_slam.fingerprint import Feature, Fingerprint, wrap_angle
from fingerprint_slam.stability import correspondence
from fingerprint_slam.topomap import MapEdge, MapNode, TopologicalMap, relative_pose

__all__ = [
    "DEFAULT_THETA",
    "DEFAULT_THETA_LASER",
    "MappingConfig",
    "Segmenter",
    "build_map",
    "calibrate_theta",
    "dissimilarities",
    "join_places",
    "mean_fingerprint",
    "node_from_readings",
    "odometric_travel",
    "sample_indices",
    "segment_nodes",
]

#: the map-building threshold θ on the dissimilarity 1 − 1/(1 + GA*), laser and camera
#: fingerprints: calibrated on the first 5 m of the exploration of the built-in office
#: (seed 0; :func:`calibrate_theta`), as the paper calibrated once on 5 m of its lab
DEFAULT_THETA = 0.85
#: the same for laser-only fingerprints from a front 180° laser (a CARMEN log's FLASER),
#: calibrated on the same 5 m of the office with the simulated laser's back half blinded
DEFAULT_THETA_LASER = 0.61


# --------------------------------------------------------------------------- sampling


def odometric_travel(odometry: np.ndarray) -> np.ndarray:
    """(T,) metres of odometric path from the first pose to each of the (T, ≥ 2) poses."""
    xy = np.asarray(odometry, dtype=float)[:, :2]
    return np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])


def sample_indices(
    odometry: np.ndarray,
    delta_d: float = 0.15,
    timestamps: np.ndarray | None = None,
    delta_t: float | None = None,
) -> np.ndarray:
    """The readings to fingerprint: the first, then each one after the robot has moved
    ``delta_d`` metres (odometric path length) or ``delta_t`` seconds since the last taken.
    """
    odometry = np.asarray(odometry, dtype=float)
    if delta_d <= 0 and delta_t is None:
        raise DomainError("sample_indices needs delta_d > 0 or a delta_t")
    step = np.concatenate([[0.0], np.hypot(*np.diff(odometry[:, :2], axis=0).T)])
    taken = [0]
    travelled = 0.0
    for k in range(1, len(odometry)):
        travelled += step[k]
        late = (delta_t is not None and timestamps is not None
                and timestamps[k] - timestamps[taken[-1]] >= delta_t)
        if (delta_d > 0 and travelled >= delta_d) or late:
            taken.append(k)
            travelled = 0.0
    return np.array(taken, dtype=np.int64)


# --------------------------------------------------------------------------- mean fingerprint


def _circular_mean(angles: Sequence[float]) -> float:
    return wrap_angle(math.atan2(sum(map(math.sin, angles)), sum(map(math.cos, angles))))


def mean_fingerprint(
    members: Sequence[Fingerprint], cost: CostModel, candidates: int = 24
) -> tuple[Fingerprint, tuple[int, ...], int]:
    """The mean fingerprint of a node's members (thesis §6.3.2), its counts and medoid.

    Clustering: the medoid m = argmin_i Σ_j GA*(f_i, f_j) is the representative; every
    other member is aligned to it at its best rotation and turned into its frame
    (:func:`~fingerprint_slam.stability.correspondence`).  Feature k of m is re-observed by
    member j when the alignment pairs it with a feature of the same symbol.  The mean
    fingerprint keeps m's symbols with, for feature k,

    * bearing: the circular mean of the re-observed bearings (m's included), radians in
      m's frame;
    * uncertainty: Σ_j u_jk / M over all M members, where u_jk is the uncertainty of the
      feature of j that re-observes k and 0 when j does not: the probability that the
      feature is present, as its extraction certainty times how often it is seen;
    * count: the number of members that re-observe it (m included).

    Returns (mean, counts, medoid index).  One member is its own mean with counts 1.
    The medoid is searched among at most ``candidates`` members spread evenly over the
    run (all of them for small nodes): Σ_j GA* is flat near its minimum and the exact
    medoid of a 300-member node would cost 90,000 alignments.
    """
    members = list(members)
    if not members:
        raise DomainError("mean_fingerprint: a node needs at least one member fingerprint")
    if len(members) == 1:
        return members[0], (1,) * len(members[0]), 0
    pool = np.unique(np.linspace(0, len(members) - 1, min(candidates, len(members))).round()
                     ).astype(int)
    encoded = encode_references(members, cost)
    # Σ_j GA*(f_c, f_j) for every candidate c: one call against all members each
    totals = [best_rotation(members[c], encoded, cost)[0].sum() for c in pool]
    medoid = int(pool[int(np.argmin(totals))])
    ref = members[medoid]
    angles = [[f.angle] for f in ref.features]
    certainty = [f.uncertainty for f in ref.features]
    counts = [1] * len(ref)
    for j, fp in enumerate(members):
        if j == medoid:
            continue
        found = correspondence(ref, fp, cost)
        for k, i in found.pairs:
            angles[k].append(fp.features[i].angle + found.offset)
            certainty[k] += fp.features[i].uncertainty
            counts[k] += 1
    n = len(members)
    mean = Fingerprint(tuple(
        Feature(f.symbol, _circular_mean(angles[k]), min(1.0, certainty[k] / n), f.sensor)
        for k, f in enumerate(ref.features)
    ))
    return mean, tuple(counts), medoid


# --------------------------------------------------------------------------- segmentation


def dissimilarities(fingerprints: Sequence[Fingerprint], cost: CostModel) -> np.ndarray:
    """dissimilarity(f_i, f_{i−1}) = 1 − 1/(1 + GA*(f_i, f_{i−1})) for i ≥ 1 (entry 0 is 0)."""
    out = np.zeros(len(fingerprints))
    for i in range(1, len(fingerprints)):
        costs, _ = best_rotation(fingerprints[i], [fingerprints[i - 1]], cost)
        out[i] = 1.0 - 1.0 / (1.0 + costs[0])
    return out


@dataclass(frozen=True)
class MappingConfig:
    """Parameters of automatic mapping.

    theta: the dissimilarity above which a new node opens, in [0, 1); delta_d: metres of
    odometric travel between fingerprints (15 cm in the paper); delta_t: seconds, an
    alternative trigger (None: distance only); reference: what f_i is compared with,
    ``"node"`` (the last mapped place: the first ``anchor`` fingerprints of the open node,
    the best match of them) or ``"previous"`` (f_{i−1} literally); debounce: how many
    consecutive fingerprints must exceed θ before the node is closed, so that one noisy
    reading does not open a node; min_members: the fewest fingerprints of a node;
    max_extent: metres from the node's first reading (odometric positions; metres of
    travel when no positions are given) beyond which a node is closed whatever θ says
    (None: no limit).  The limit is ours, not the thesis's: along a long featureless
    corridor the fingerprints change too little for θ, and one node of 50 m has a mean
    fingerprint that shows one end of it only; 3 m keeps every place small enough for its
    mean (measured on the office: 22 nodes, success 66 % without it; 53 nodes, 95 % with
    it, on paths of a calibration seed).  Measured in space, a room the robot enters,
    crosses to its centre and leaves is one node (in travel, 2 or 3 nodes per office).

    Why ``"node"`` by default: two readings 15 cm apart differ mostly by extraction noise
    (median GA* 0.6 on the office exploration, dissimilarity 0.38, 95th percentile 0.69),
    so comparing consecutive readings detects noise spikes and never a gradual change,
    while the dissimilarity to the node's first readings grows with the distance travelled
    and crosses θ when the place has really changed.
    """

    theta: float = DEFAULT_THETA
    delta_d: float = 0.15
    delta_t: float | None = None
    reference: str = "node"
    anchor: int = 3
    debounce: int = 2
    min_members: int = 2
    max_extent: float | None = 3.0

    def __post_init__(self) -> None:
        if not 0.0 <= self.theta < 1.0:
            raise DomainError(f"MappingConfig.theta = {self.theta!r}: must lie in [0, 1)")
        if self.delta_d < 0 or (self.delta_d == 0 and self.delta_t is None):
            raise DomainError("MappingConfig needs delta_d > 0 metres or a delta_t")
        if self.delta_t is not None and not self.delta_t > 0:
            raise DomainError(f"MappingConfig.delta_t = {self.delta_t!r}: must be > 0 s")
        if self.reference not in ("node", "previous"):
            raise DomainError(f"MappingConfig.reference = {self.reference!r}: must be "
                              "'node' or 'previous'")
        for name in ("anchor", "debounce", "min_members"):
            if int(getattr(self, name)) < 1:
                raise DomainError(f"MappingConfig.{name} must be at least 1")
        if self.max_extent is not None and not self.max_extent > 0:
            raise DomainError("MappingConfig.max_extent must be > 0 metres or None")


class Segmenter:
    """The node-opening test of §6.3.1.2 run one fingerprint at a time (mutable state).

    ``push(fp)`` returns how many of the latest readings open a new node, ``fp`` included
    (0: ``fp`` joins the open node).  With ``debounce`` d, the node opens when d readings
    in a row exceed θ and starts at the first of them, so the answer is then d (1 for the
    very first reading).  ``last`` is the dissimilarity of the last reading pushed.
    """

    def __init__(self, cost: CostModel, config: MappingConfig) -> None:
        self.cost, self.config = cost, config
        self.node: list[Fingerprint] = []
        self.pending: list[Fingerprint] = []
        self.previous: Fingerprint | None = None
        self.last = 0.0
        self.origin: tuple[float, float] | None = None  # where the open node began
        self.pending_origin: tuple[float, float] | None = None

    def dissimilarity(self, fp: Fingerprint) -> float:
        """1 − P(fp | reference) against the reference of the open node (see MappingConfig)."""
        if self.config.reference == "previous":
            refs = [self.previous]
        else:
            refs = self.node[: self.config.anchor]
        costs, _ = best_rotation(fp, refs, self.cost)
        return float(1.0 - 1.0 / (1.0 + costs.min()))

    def push(self, fp: Fingerprint, position: Sequence[float] | None = None) -> int:
        """Push the next reading (and its odometric position (x, y) metres, which lets
        ``max_extent`` measure the place in space rather than in travel)."""
        xy = None if position is None else (float(position[0]), float(position[1]))
        if not self.node:
            self.node, self.previous, self.last, self.origin = [fp], fp, 0.0, xy
            return 1
        self.last = self.dissimilarity(fp)
        self.previous = fp
        if self.full(xy):
            self.node, self.pending, self.origin = [fp], [], xy
            return 1
        if self.last <= self.config.theta:
            self.node += [*self.pending, fp]
            self.pending = []
            return 0
        if not self.pending:
            self.pending_origin = xy
        self.pending.append(fp)
        if (len(self.pending) >= self.config.debounce
                and len(self.node) >= self.config.min_members):
            opened, self.node, self.pending = len(self.pending), self.pending, []
            self.origin = self.pending_origin
            return opened
        return 0

    def full(self, position: tuple[float, float] | None = None) -> bool:
        """Whether the open node spans ``max_extent`` metres: from its first reading to
        ``position`` when both positions are known, else in travel (Δd per reading)."""
        limit = self.config.max_extent
        if limit is None:
            return False
        if position is not None and self.origin is not None:
            return math.dist(position, self.origin) >= limit
        return (len(self.node) + len(self.pending)) * self.config.delta_d >= limit

    def restart(self, members: Sequence[Fingerprint],
                origin: Sequence[float] | None = None) -> None:
        """Continue as if ``members`` were the open node, the first of them taken at
        ``origin`` (x, y metres; after a loop closure)."""
        self.node = list(members)
        self.pending = []
        self.previous = self.node[-1] if self.node else None
        self.origin = None if origin is None else (float(origin[0]), float(origin[1]))


def segment_nodes(
    fingerprints: Sequence[Fingerprint], cost: CostModel, config: MappingConfig = MappingConfig(),
    odometry: np.ndarray | None = None,
) -> np.ndarray:
    """The index of the first fingerprint of every node (0 first), by :class:`Segmenter`;
    with ``odometry`` ((T, 3) poses) ``max_extent`` is measured in space."""
    segmenter = Segmenter(cost, config)
    starts = []
    for i, fp in enumerate(fingerprints):
        opened = segmenter.push(fp, None if odometry is None else odometry[i, :2])
        if opened:
            starts.append(i - opened + 1)
    return np.array(starts, dtype=np.int64)


def node_from_readings(
    node_id: int,
    fps: Sequence[Fingerprint],
    odometry: np.ndarray,
    cost: CostModel,
    true_poses: np.ndarray | None = None,
    labels: Sequence[str | None] | None = None,
) -> tuple[MapNode, int]:
    """The node of a run of readings: its mean fingerprint and counts
    (:func:`mean_fingerprint`), pose = (mean odometric position, the medoid's heading, in
    whose frame the mean's bearings are), the same for the true poses, the most frequent
    label.  Returns the node and the medoid's index in the run."""
    mean, counts, medoid = mean_fingerprint(fps, cost)
    # the mean's bearings are in the medoid's frame: the node's heading is the medoid's
    pose = (*odometry[:, :2].mean(axis=0), odometry[medoid, 2])
    true_pose = None
    if true_poses is not None:
        true_pose = (*true_poses[:, :2].mean(axis=0), true_poses[medoid, 2])
    label = None
    if labels is not None:
        named = [lab for lab in labels if lab is not None]
        # ties go to the label seen first (a set would order them by string hash)
        label = max(dict.fromkeys(named), key=named.count) if named else None
    node = MapNode(node_id, mean, tuple(fps), counts, len(fps), pose, true_pose, label)
    return node, medoid


def build_map(
    fingerprints: Sequence[Fingerprint],
    odometry: np.ndarray,
    cost: CostModel,
    config: MappingConfig = MappingConfig(),
    *,
    true_poses: np.ndarray | None = None,
    labels: Sequence[str | None] | None = None,
    name: str = "map",
) -> tuple[TopologicalMap, np.ndarray]:
    """The topological map of one drive (thesis §6.3.1.2), built off-line as in the paper.

    ``fingerprints[i]`` was taken at odometric pose ``odometry[i]`` (x, y metres, θ
    radians), already sampled every Δd (:func:`sample_indices`).  Nodes are the runs that
    :func:`segment_nodes` cuts at θ; a node's pose is the mean position of its fingerprints
    with the heading of its medoid; consecutive nodes are joined by an edge with the
    displacement between their poses and the odometric path length between their medoids.
    ``true_poses`` and ``labels`` (ground truth, optional) are carried into the nodes for
    evaluation.  Returns the map and the node id of every fingerprint.
    """
    fingerprints = list(fingerprints)
    odometry = np.asarray(odometry, dtype=float)
    if len(fingerprints) == 0:
        raise DomainError("build_map: no fingerprints")
    if odometry.shape != (len(fingerprints), 3):
        raise DomainError(f"build_map: odometry must be ({len(fingerprints)}, 3) poses, got "
                          f"shape {odometry.shape}")
    if true_poses is not None:
        true_poses = np.asarray(true_poses, dtype=float)
    starts = segment_nodes(fingerprints, cost, config, odometry)
    stops = np.append(starts[1:], len(fingerprints))
    travelled = odometric_travel(odometry)
    topomap = TopologicalMap((), (), name, {"theta": config.theta, "delta_d": config.delta_d})
    assignment = np.empty(len(fingerprints), dtype=np.int64)
    previous: tuple[MapNode, float] | None = None
    for node_id, (a, b) in enumerate(zip(starts, stops, strict=True)):
        node, medoid = node_from_readings(
            node_id, fingerprints[a:b], odometry[a:b], cost,
            None if true_poses is None else true_poses[a:b],
            None if labels is None else labels[a:b],
        )
        topomap = topomap.add_node(node)
        assignment[a:b] = node_id
        at = travelled[a + medoid]
        if previous is not None:
            last, last_at = previous
            dx, dy, dtheta = relative_pose(last.pose, node.pose)
            length = max(at - last_at, math.hypot(dx, dy))
            topomap = topomap.add_edge(MapEdge(last.id, node.id, dx, dy, dtheta, length))
        previous = (node, at)
    return topomap, assignment


def join_places(topomap: TopologicalMap, assignment: np.ndarray, odometry: np.ndarray,
                radius: float = 0.75) -> TopologicalMap:
    """The map with an edge between every two nodes that the drive shows adjacent and no
    edge joins yet: two consecutive readings of theirs (a move the mapper did not record),
    or two readings within ``radius`` metres of each other in the map's odometric frame.

    The second case is one place mapped twice: a crossing entered from another corridor
    and backed out of is a revisit too short to close a loop, and is left as a dead-end
    copy of the crossing, which a robot driving through it could never leave towards the
    rest of the crossing.  ``assignment[t]`` is the node id of reading t, taken at
    ``odometry[t]`` (x, y metres, ...).  A new edge holds the displacement between the two
    node poses, its straight length, one traversal.
    """
    assignment = np.asarray(assignment, dtype=np.int64)
    xy = np.asarray(odometry, dtype=float)[:, :2]
    if xy.shape[0] != assignment.shape[0]:
        raise DomainError(f"join_places: {len(assignment)} node ids for {len(xy)} readings")
    if not radius >= 0:
        raise DomainError(f"join_places: radius {radius!r} must be >= 0 metres")
    pairs = {(int(a), int(b)) for a, b in itertools.pairwise(assignment)}
    if radius > 0:
        pairs |= {(int(assignment[i]), int(assignment[j]))
                  for i, j in cKDTree(xy).query_pairs(radius)}
    for a, b in sorted({(min(p), max(p)) for p in pairs if p[0] != p[1]}):
        if topomap.edge(a, b) is None:
            dx, dy, dtheta = relative_pose(topomap.node(a).pose, topomap.node(b).pose)
            topomap = topomap.add_edge(MapEdge(a, b, dx, dy, dtheta, math.hypot(dx, dy)))
    return topomap


# --------------------------------------------------------------------------- calibration


def calibrate_theta(
    fingerprints: Sequence[Fingerprint],
    true_changes: int,
    cost: CostModel,
    config: MappingConfig = MappingConfig(),
    candidates: Sequence[float] | None = None,
) -> float:
    """θ for which a calibration stretch gets as many nodes as its real structure.

    ``fingerprints`` were taken along a small part of the environment (the paper used
    5 m) that holds ``true_changes`` + 1 real places.  Among ``candidates`` (default 0.50,
    0.51, …, 0.95) the θ values giving the closest node count (``config`` otherwise, its
    ``max_extent`` off: θ alone is calibrated) form a set; its median is returned, the
    choice least sensitive to noise.
    """
    if true_changes < 0:
        raise DomainError("calibrate_theta: true_changes must be >= 0")
    grid = (np.round(np.arange(0.50, 0.951, 0.01), 2) if candidates is None
            else np.asarray(candidates, dtype=float))
    errors = np.array([
        abs(len(segment_nodes(fingerprints, cost,
                              replace(config, theta=float(t), max_extent=None)))
            - 1 - true_changes)
        for t in grid
    ])
    best = grid[errors == errors.min()]
    return float(best[len(best) // 2])
