"""Automatic topological mapping (thesis §6.3.1.2, §6.3.2), with any place model.

The robot takes a reading every Δd metres (15 cm) or Δt seconds, and its place model
(:mod:`fingerprint_slam.place.model`) describes it and compares it with the reference of
the place being mapped:

    prob_matching = P(f_i | f_ref) = exp(s(f_i, f_ref))
    dissimilarity(f_i, f_ref) = 1 − prob_matching

(for the thesis's fingerprints, s = −log(1 + GA*), GA* the global alignment with
uncertainty, best over the rotations of f_i).  When the dissimilarity exceeds θ, an
important change of the environment has happened: f_i opens a new node, and an edge
carrying the odometry displacement joins it to the previous node.  Every node thus gathers
a run of similar readings, which the place model summarises (for fingerprints, the mean
fingerprint with per-feature re-observation counts).

θ is calibrated, as the paper did, on a small part of a world (:func:`calibrate_theta`):
the value that makes the nodes of a 5 m stretch match its real structure.  The defaults
:data:`DEFAULT_THETA` and :data:`DEFAULT_THETA_LASER` (laser-only fingerprints) were
calibrated so on the first 5 m of the office exploration; the mission recalibrates on its
own first 5 m.

Nothing here looks inside a descriptor: the place model does.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any, NamedTuple

import numpy as np
from scipy.spatial import cKDTree

from bayesprog.errors import DomainError
from fingerprint_slam.place.model import PlaceModel
from fingerprint_slam.slam.relax import relax_map, resistance_distances
from fingerprint_slam.slam.topomap import MapEdge, MapNode, TopologicalMap, relative_pose

__all__ = [
    "DEFAULT_THETA",
    "DEFAULT_THETA_LASER",
    "MappingConfig",
    "Segmenter",
    "build_map",
    "calibrate_theta",
    "dissimilarities",
    "join_places",
    "node_from_readings",
    "odometric_travel",
    "odometry_edge",
    "sample_indices",
    "segment_nodes",
    "segment_push",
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


# --------------------------------------------------------------------------- segmentation


def dissimilarities(descriptors: Sequence[Any], model: PlaceModel) -> np.ndarray:
    """dissimilarity(f_i, f_{i−1}) = 1 − P(f_i | f_{i−1}) for i ≥ 1 (entry 0 is 0)."""
    out = np.zeros(len(descriptors))
    for i in range(1, len(descriptors)):
        out[i] = model.dissimilarity(descriptors[i], [descriptors[i - 1]])
    return out


@dataclass(frozen=True)
class MappingConfig:
    """Parameters of automatic mapping.

    theta: the dissimilarity above which a new node opens, in [0, 1); delta_d: metres of
    odometric travel between readings (15 cm in the paper); delta_t: seconds, an
    alternative trigger (None: distance only); reference: what f_i is compared with,
    ``"node"`` (the last mapped place: the first ``anchor`` readings of the open node,
    the best match of them) or ``"previous"`` (f_{i−1} literally); debounce: how many
    consecutive readings must exceed θ before the node is closed, so that one noisy
    reading does not open a node; min_members: the fewest readings of a node;
    max_extent: metres from the node's first reading (odometric positions; metres of
    travel when no positions are given) beyond which a node is closed whatever θ says
    (None: no limit).  The limit is ours, not the thesis's: along a long featureless
    corridor the readings change too little for θ, and one node of 50 m has a mean
    that shows one end of it only; 3 m keeps every place small enough for its mean.
    Measured in space, a room the robot enters, crosses to its centre and leaves is one
    node (in travel, 2 or 3 nodes per office).  join: an off-line map (:func:`build_map`)
    also joins the nodes whose readings come within this many metres of each other in the
    odometric frame (:func:`join_places`; None: consecutive nodes only, the thesis's).

    Why ``"node"`` by default: two readings 15 cm apart differ mostly by extraction noise,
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
    join: float | None = None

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
        if self.join is not None and not self.join >= 0:
            raise DomainError("MappingConfig.join must be >= 0 metres or None")


class Segmenter(NamedTuple):
    """The state of the node-opening test of §6.3.1.2, run one reading at a time
    (:func:`segment_push`): the readings of the open node, those over θ still being
    confirmed (``pending``), the last reading, the dissimilarity of the last one pushed
    (``last``) and where the open node (and the pending run) began, (x, y) metres."""

    node: tuple = ()
    pending: tuple = ()
    previous: Any = None
    last: float = 0.0
    origin: tuple[float, float] | None = None
    pending_origin: tuple[float, float] | None = None

    def restarted(self, members: Sequence[Any] = (),
                  origin: Sequence[float] | None = None) -> Segmenter:
        """The state as if ``members`` were the open node, the first of them taken at
        ``origin`` (x, y metres; after a loop closure)."""
        return Segmenter(tuple(members), (), members[-1] if members else None, self.last,
                         None if origin is None else (float(origin[0]), float(origin[1])),
                         None)


def _full(state: Segmenter, config: MappingConfig,
          position: tuple[float, float] | None) -> bool:
    """Whether the open node spans ``max_extent`` metres: from its first reading to
    ``position`` when both positions are known, else in travel (Δd per reading)."""
    limit = config.max_extent
    if limit is None:
        return False
    if position is not None and state.origin is not None:
        return math.dist(position, state.origin) >= limit
    return (len(state.node) + len(state.pending)) * config.delta_d >= limit


def segment_push(state: Segmenter, descriptor: Any, model: PlaceModel, config: MappingConfig,
                 position: Sequence[float] | None = None) -> tuple[Segmenter, int]:
    """Push the next reading (and its odometric position (x, y) metres, which lets
    ``max_extent`` measure the place in space rather than in travel).

    Returns the new state and how many of the latest readings open a new node,
    ``descriptor`` included (0: it joins the open node).  With ``debounce`` d, the node
    opens when d readings in a row exceed θ and starts at the first of them, so the answer
    is then d (1 for the very first reading).
    """
    xy = None if position is None else (float(position[0]), float(position[1]))
    if not state.node:
        return Segmenter((descriptor,), (), descriptor, 0.0, xy, None), 1
    refs = [state.previous] if config.reference == "previous" else state.node[: config.anchor]
    last = model.dissimilarity(descriptor, refs)
    state = state._replace(previous=descriptor, last=last)
    if _full(state, config, xy):
        return state._replace(node=(descriptor,), pending=(), origin=xy), 1
    if last <= config.theta:
        return state._replace(node=(*state.node, *state.pending, descriptor), pending=()), 0
    if not state.pending:
        state = state._replace(pending_origin=xy)
    state = state._replace(pending=(*state.pending, descriptor))
    if len(state.pending) >= config.debounce and len(state.node) >= config.min_members:
        return state._replace(node=state.pending, pending=(),
                              origin=state.pending_origin), len(state.pending)
    return state, 0


def segment_nodes(
    descriptors: Sequence[Any], model: PlaceModel, config: MappingConfig = MappingConfig(),
    odometry: np.ndarray | None = None,
) -> np.ndarray:
    """The index of the first reading of every node (0 first), by :func:`segment_push`;
    with ``odometry`` ((T, 3) poses) ``max_extent`` is measured in space."""
    state = Segmenter()
    starts = []
    for i, descriptor in enumerate(descriptors):
        state, opened = segment_push(state, descriptor, model, config,
                                     None if odometry is None else odometry[i, :2])
        if opened:
            starts.append(i - opened + 1)
    return np.array(starts, dtype=np.int64)


def node_from_readings(
    node_id: int,
    descriptors: Sequence[Any],
    odometry: np.ndarray,
    model: PlaceModel,
    true_poses: np.ndarray | None = None,
    labels: Sequence[str | None] | None = None,
) -> tuple[MapNode, int]:
    """The node of a run of readings: the place model's summary of them
    (:meth:`~fingerprint_slam.place.model.PlaceModel.summarize`), pose = (mean odometric
    position, the medoid's heading, in whose frame the summary is), the same for the true
    poses, the most frequent label.  Returns the node and the medoid's index in the run."""
    summary, counts, medoid = model.summarize(descriptors)
    # the summary is in the medoid's frame: the node's heading is the medoid's
    pose = (*odometry[:, :2].mean(axis=0), odometry[medoid, 2])
    true_pose = None
    if true_poses is not None:
        true_pose = (*true_poses[:, :2].mean(axis=0), true_poses[medoid, 2])
    label = None
    if labels is not None:
        named = [lab for lab in labels if lab is not None]
        # ties go to the label seen first (a set would order them by string hash)
        label = max(dict.fromkeys(named), key=named.count) if named else None
    node = MapNode(node_id, summary, tuple(descriptors), counts, len(descriptors), pose,
                   true_pose, label)
    return node, medoid


def build_map(
    descriptors: Sequence[Any],
    odometry: np.ndarray,
    model: PlaceModel,
    config: MappingConfig = MappingConfig(),
    *,
    true_poses: np.ndarray | None = None,
    labels: Sequence[str | None] | None = None,
    name: str = "map",
) -> tuple[TopologicalMap, np.ndarray]:
    """The topological map of one drive (thesis §6.3.1.2), built off-line as in the paper.

    ``descriptors[i]`` (the place model's, :func:`~fingerprint_slam.place.model.
    describe_all`) was taken at odometric pose ``odometry[i]`` (x, y metres, θ radians),
    already sampled every Δd (:func:`sample_indices`).  Nodes are the runs that
    :func:`segment_nodes` cuts at θ; a node's pose is the mean position of its readings
    with the heading of its medoid; consecutive nodes are joined by an edge with the
    displacement between their poses and the odometric path length between their medoids
    (and, with ``config.join``, the places the drive shows adjacent are joined).
    ``true_poses`` and ``labels`` (ground truth, optional) are carried into the nodes for
    evaluation.  Returns the map and the node id of every reading.
    """
    descriptors = list(descriptors)
    odometry = np.asarray(odometry, dtype=float)
    if len(descriptors) == 0:
        raise DomainError("build_map: no readings")
    if odometry.shape != (len(descriptors), 3):
        raise DomainError(f"build_map: odometry must be ({len(descriptors)}, 3) poses, got "
                          f"shape {odometry.shape}")
    if true_poses is not None:
        true_poses = np.asarray(true_poses, dtype=float)
    starts = segment_nodes(descriptors, model, config, odometry)
    stops = np.append(starts[1:], len(descriptors))
    travelled = odometric_travel(odometry)
    topomap = TopologicalMap((), (), name, {"theta": config.theta, "delta_d": config.delta_d,
                                            "place_model": model.name})
    assignment = np.empty(len(descriptors), dtype=np.int64)
    previous: tuple[MapNode, float] | None = None
    for node_id, (a, b) in enumerate(zip(starts, stops, strict=True)):
        node, medoid = node_from_readings(
            node_id, descriptors[a:b], odometry[a:b], model,
            None if true_poses is None else true_poses[a:b],
            None if labels is None else labels[a:b],
        )
        topomap = topomap.add_node(node)
        assignment[a:b] = node_id
        at = travelled[a + medoid]
        if previous is not None:
            topomap = topomap.add_edge(odometry_edge(previous[0], node, at - previous[1]))
        previous = (node, at)
    if config.join is not None:
        topomap = join_places(topomap, assignment, odometry, config.join)
    return topomap, assignment


def odometry_edge(a: MapNode, b: MapNode, travel: float,
                  displacement: Sequence[float] | None = None) -> MapEdge:
    """The edge from node ``a`` to node ``b``: b's pose in a's frame and the path length,
    the larger of ``travel`` (metres of odometric path between them) and the straight
    distance (an edge is never shorter than its displacement).

    ``displacement`` (x, y metres, map frame): the move from a's place to b's that the
    odometry measured on this traversal, in the place of the difference of the two node
    poses; give it when one of them was mapped a loop earlier, whose pose is that loop's
    odometric drift away from where the robot now finds it.  The edge's heading change
    stays that of the two poses, so that its reverse is seen from b's frame as before.
    """
    dx, dy, dtheta = relative_pose(a.pose, b.pose)
    if displacement is not None:
        c, s = math.cos(a.pose[2]), math.sin(a.pose[2])
        x, y = float(displacement[0]), float(displacement[1])
        dx, dy = c * x + s * y, -s * x + c * y
    return MapEdge(a.id, b.id, dx, dy, dtheta, max(travel, math.hypot(dx, dy)))


def join_places(topomap: TopologicalMap, assignment: np.ndarray, odometry: np.ndarray,
                radius: float = 0.75, drift: float = 0.0, relax: bool = False,
                trust: str = "travel") -> TopologicalMap:
    """The map with an edge between every two nodes that the drive shows adjacent and no
    edge joins yet: two consecutive readings of theirs (a move the mapper did not record),
    or two readings within ``radius`` metres of each other whose dead reckoning is trusted
    to that radius (``drift`` the odometric error per metre travelled, as
    :class:`~fingerprint_slam.slam.loop_state.LoopConfig`'s; 0: every pair):

    * ``trust = "travel"``: in the drive's odometric frame, ``drift`` × the metres
      travelled between the two readings at most ``radius``;
    * ``trust = "resistance"`` (needs ``relax``): each node's readings that mapped it
      (its first run of consecutive readings, whose odometry its pose came from) moved
      with its relaxed position, and ``drift`` × the effective resistance between the two
      nodes (:func:`~fingerprint_slam.slam.relax.resistance_distances`, metres) at most
      ``radius``: after a loop is closed its two ends are as sure of each other as the
      shorter way round says.  The relaxation keeps the headings as mapped, so a loop's
      heading drift stays in the relaxed positions.

    The second case is one place mapped twice: a crossing entered from another corridor
    and backed out of is a revisit too short to close a loop, and is left as a dead-end
    copy of the crossing, which a robot driving through it could never leave towards the
    rest of the crossing.  Two readings a long drive apart are as close in odometry by the
    drift as often as by the place: an edge between them would join places the robot never
    moved between.  ``assignment[t]`` is the node id of reading t, taken at
    ``odometry[t]`` (x, y metres, ...).  A new edge holds the displacement between the two
    node poses, its straight length, one traversal.  ``relax``: the node positions are
    relaxed over the map's edges (:func:`~fingerprint_slam.slam.relax.relax_map`; the
    returned map keeps them), after the joins for ``trust = "travel"`` (a join between
    readings close in travel is a local move, measured by the raw poses) and before them
    for ``"resistance"`` (a join across a loop is measured between relaxed positions).
    """
    assignment = np.asarray(assignment, dtype=np.int64)
    xy = np.asarray(odometry, dtype=float)[:, :2]
    if xy.shape[0] != assignment.shape[0]:
        raise DomainError(f"join_places: {len(assignment)} node ids for {len(xy)} readings")
    if not radius >= 0:
        raise DomainError(f"join_places: radius {radius!r} must be >= 0 metres")
    if not drift >= 0:
        raise DomainError(f"join_places: drift {drift!r} must be >= 0 (metres per metre)")
    if trust not in ("travel", "resistance") or (trust == "resistance" and not relax):
        raise DomainError(f"join_places: trust {trust!r} must be 'travel' or, with relax, "
                          "'resistance'")
    pairs = {(int(a), int(b)) for a, b in itertools.pairwise(assignment)}
    if trust == "resistance":
        relaxed = relax_map(topomap)
        if radius > 0:
            pairs |= _relaxed_pairs(topomap, relaxed, assignment, xy, radius, drift)
        topomap = relaxed
    elif radius > 0:
        travel = odometric_travel(np.asarray(odometry, dtype=float))
        pairs |= {(int(assignment[i]), int(assignment[j]))
                  for i, j in cKDTree(xy).query_pairs(radius)
                  if drift * abs(travel[j] - travel[i]) <= radius}
    for a, b in sorted({(min(p), max(p)) for p in pairs if p[0] != p[1]}):
        if topomap.edge(a, b) is None:
            topomap = topomap.add_edge(odometry_edge(topomap.node(a), topomap.node(b), 0.0))
    # a join trusted by the travel between its readings is a local move (its two nodes
    # were mapped close in travel): a measurement like the others, and so relaxed with them
    return relax_map(topomap) if relax and trust == "travel" else topomap


def _relaxed_pairs(topomap: TopologicalMap, relaxed: TopologicalMap, assignment: np.ndarray,
                   xy: np.ndarray, radius: float, drift: float) -> set[tuple[int, int]]:
    """The node pairs (ids) whose mapping readings lie within ``radius`` of each other
    once moved with their nodes from ``topomap``'s positions to ``relaxed``'s, trusted by
    the effective resistance between the two nodes (:func:`join_places`' ``trust =
    "resistance"``)."""
    index = np.array([topomap.index(a) for a in assignment], dtype=np.int64)
    run = np.cumsum(np.r_[True, index[1:] != index[:-1]]) - 1  # runs of one node
    nodes, at = np.unique(index, return_index=True)  # each node's first reading
    first = np.full(len(topomap), -1)
    first[nodes] = run[at]
    mapped = np.flatnonzero(run == first[index])
    shift = relaxed.poses()[:, :2] - topomap.poses()[:, :2]
    moved = xy[mapped] + shift[index[mapped]]
    close = {(int(index[mapped[i]]), int(index[mapped[j]]))
             for i, j in cKDTree(moved).query_pairs(radius)}
    close = sorted({(min(p), max(p)) for p in close if p[0] != p[1]})
    if not close:
        return set()
    separation = resistance_distances(topomap, close)
    ids = topomap.ids
    return {(ids[a], ids[b]) for (a, b), r in zip(close, separation, strict=True)
            if drift == 0 or drift * r <= radius}


# --------------------------------------------------------------------------- calibration


def calibrate_theta(
    descriptors: Sequence[Any],
    true_changes: int,
    model: PlaceModel,
    config: MappingConfig = MappingConfig(),
    candidates: Sequence[float] | None = None,
) -> float:
    """θ for which a calibration stretch gets as many nodes as its real structure.

    ``descriptors`` were taken along a small part of the environment (the paper used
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
        abs(len(segment_nodes(descriptors, model,
                              replace(config, theta=float(t), max_extent=None)))
            - 1 - true_changes)
        for t in grid
    ])
    best = grid[errors == errors.min()]
    return float(best[len(best) // 2])
