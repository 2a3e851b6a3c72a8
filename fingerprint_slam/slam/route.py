"""Route-consistency localization on a topological map, after Lafuente-Arroyo et al. (003).

Instead of a belief updated at every reading, the robot segments its drive into observed
nodes (with the mapper's own test, :func:`~fingerprint_slam.slam.mapping.segment_push`) and
scores, after every observed edge, the routes of the map that could have produced the
last k edges.  The weight of map edge u → v for observed edge i (eq. 1–4 of the paper,
with fingerprints in the place of detected objects):

    w_i(u, v) = ½ [ f_i · exp(−γ₁ |d_i − d'_uv|) + exp(−γ₂ (c_i(u) + c_{i+1}(v)) / 2) ]

* f_i = 1 when the categories of both end nodes agree with those observed, K₁ when one
  differs, K₂ when both (eq. 3); categories come from the place model (for fingerprints
  the open directions: end, corridor, L, T, cross, the laser-signature classes of the
  paper, "corridor" being its non-node; a model without categories gives f_i = 1);
* d_i the odometric length of the observed edge, d'_uv the map edge's length (metres);
  staying on one node (u = v) is a move of length 0;
* c(u) ≥ 0, the place model's discrepancy between the observed node's readings and node
  u: β (max_u' s̄(u') − s̄(u)), in nats of the calibrated observation term exp(β s), s̄ the
  scores s(fp, u) averaged over the node's readings (the paper likewise uses every
  detection along the edge).  It is 0 at the best-matching node, as the paper's object
  discrepancies are 0 for a perfect detection, so that the object term of the right move
  weighs as much as its node term; γ₂ weights it as the paper's γ₂, γ₃ weight the
  objects' position discrepancies (γ₂ = 1 gives sqrt(P(fp_i | u) P(fp_{i+1} | v)) with P
  the place model's likelihood relative to its best node).  The paper's K₃ (unmatched
  objects) has no separate knob: unmatched features are priced inside the place model;
* an entry is 0 unless u and v are adjacent (or equal) in the map (the adjacency
  constraint), or, with ``reach`` = h > 1, joined by a path of at most h map edges; d'_uv
  is then the shortest such path's length and its direction of travel that of its net
  displacement.  The paper detects the map's nodes and the route's with one detector, at
  junctions, ends and turns; here both are cut by the mapper's node-opening test, which on
  a new drive may pass two or three map nodes in one observed place, so that no move of
  one map edge is the real one (the default reach is 3).

The encoder constraint of the paper is on routes of two edges or more ("with a
first-order matrix it does not make sense to apply turn compatibility"): a route u → v → w
counts only when the turn the odometry measured between the two observed edges (their
directions of travel, from the observed nodes' odometric positions) agrees within
``turn_tolerance`` with the map's turn at v (the directions of travel u → v and v → w, from
the edges' displacements); a stay (u = v or v = w) has no direction and is not constrained.
Node headings are not used: a node's heading is the robot's when it was mapped, which at a
junction or a node passed both ways says nothing of the direction of travel.

A route's weight is the product over its last k edges (the order-k tensor W_{1..k}: W'_1,
W'_12, W'_123 for k = 1, 2, 3); the location is the end node of the heaviest route.  The
trajectory-continuity modification (W'): every route whose second-to-last node is not the
previous estimate is multiplied by α < 1 (paper: α = 0.9).  The tensors are never stored:
the heaviest route ending at each node is a max-product chain of N × N matrices
(:func:`route_end_weights`).  :func:`ael` is the paper's accumulated error of localization
(eq. 5–6), here of the node localized (the real weight is that of the heaviest route ending
at the true node); hyperparameters are fitted in :mod:`fingerprint_slam.slam.route_fit`.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from bayesprog.errors import DomainError
from fingerprint_slam.fingerprint import wrap_angle
from fingerprint_slam.place.model import PlaceModel
from fingerprint_slam.slam.mapping import MappingConfig, odometric_travel, segment_nodes
from fingerprint_slam.slam.topomap import TopologicalMap

__all__ = [
    "ObservedNode",
    "RouteConfig",
    "RouteEvidence",
    "RouteResult",
    "ael",
    "edge_weights",
    "map_moves",
    "observed_nodes",
    "route_end_weights",
    "route_evidence",
    "route_from_evidence",
    "route_localize",
    "shortfalls",
    "turn_compatible",
]

class ObservedNode(NamedTuple):
    """A place the robot detected on its route: readings ``start..stop-1``, its middle
    reading ``middle``, the travel there (metres), the odometric heading (radians) and
    position (x, y metres) there."""

    start: int
    stop: int
    middle: int
    travel: float
    heading: float
    x: float = 0.0
    y: float = 0.0


def observed_nodes(descriptors: Sequence[Any], odometry: np.ndarray, model: PlaceModel,
                   mapping: MappingConfig | None = None) -> list[ObservedNode]:
    """The drive cut into places by the mapper's node-opening test (same θ as mapping)."""
    odometry = np.asarray(odometry, dtype=float)
    starts = segment_nodes(descriptors, model, mapping or MappingConfig())
    stops = np.append(starts[1:], len(descriptors))
    travel = odometric_travel(odometry)
    out = []
    for a, b in zip(starts, stops, strict=True):
        mid = int((a + b - 1) // 2)
        out.append(ObservedNode(int(a), int(b), mid, float(travel[mid]), float(odometry[mid, 2]),
                                float(odometry[mid, 0]), float(odometry[mid, 1])))
    return out


@dataclass(frozen=True)
class RouteConfig:
    """Parameters of route-consistency localization (module doc).

    gamma: γ₁, per metre of edge-length discrepancy; gamma_objects: γ₂, per nat of
    place-model discrepancy (1: the geometric mean of the two match probabilities); k1,
    k2: the category penalties K₁ (one end differs), K₂ (both) in (0, 1] (paper's fit:
    0.7, 0.8); order: k, the edges per route (paper: 3); alpha: the continuity factor α
    (paper: 0.9; 1 switches it off); turn_tolerance: radians between the encoders' turn
    and the map's, between two consecutive edges, for a route to count as consistent
    (45°: half the spacing of the paper's turn classes 0, ±90°, 180°); reach: the most map
    edges one observed edge may span (1: the paper's adjacency constraint; a new drive's
    observed places, cut by the mapper's test, may join nodes a few map edges apart:
    module doc).  The mission refits gamma, gamma_objects, k1 and k2 on a validation
    drive (:mod:`~fingerprint_slam.slam.route_fit`).
    """

    gamma: float = 0.5
    k1: float = 0.7
    k2: float = 0.8
    order: int = 3
    alpha: float = 0.9
    turn_tolerance: float = math.radians(45.0)
    gamma_objects: float = 1.0
    reach: int = 3

    def __post_init__(self) -> None:
        for name in ("order", "reach"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise DomainError(f"RouteConfig.{name} = {value!r}: must be an integer >= 1")
        for name in ("k1", "k2", "alpha"):
            if not 0 < getattr(self, name) <= 1:
                raise DomainError(f"RouteConfig.{name} must lie in (0, 1]")
        for name in ("gamma", "gamma_objects", "turn_tolerance"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise DomainError(f"RouteConfig.{name} = {value!r}: must be finite and >= 0")


def map_moves(topomap: TopologicalMap, reach: int = 1
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The moves u → v one observed edge may make: (N, N) booleans (self-loops included),
    their lengths (m) and directions of travel (rad, map frame; NaN for a stay or no move).

    ``reach`` = 1: the map's edges, each direction from the edge's displacement in u's
    frame and u's heading.  ``reach`` = h: the pairs joined by a path of at most h edges,
    the shortest such path's length and the direction of its net displacement (the sum of
    its edges' displacement vectors).
    """
    n = len(topomap)
    length1 = np.full((n, n), np.inf)
    vector1 = np.zeros((n, n, 2))  # the edge's displacement in the map frame
    for e in topomap.edges:
        a, b = topomap.index(e.source), topomap.index(e.target)
        if a == b:
            continue
        length1[a, b] = length1[b, a] = e.length
        for u, edge in ((a, e), (b, e.reversed())):
            heading = topomap.nodes[u].pose[2] + math.atan2(edge.dy, edge.dx)
            # a node on top of its neighbour keeps the edge's bearing
            vector1[u, topomap.index(edge.target)] = max(edge.distance, 1e-9) * np.array(
                [math.cos(heading), math.sin(heading)])
    length = np.where(np.eye(n, dtype=bool), 0.0, length1)
    vector = vector1.copy()
    for _ in range(reach - 1):
        # one more edge: u -> v (at most h - 1 edges) -> w (one edge), the shortest
        through = length[:, :, None] + length1[None, :, :]
        via = through.argmin(axis=1)
        shorter = np.take_along_axis(through, via[:, None, :], axis=1)[:, 0, :] < length - 1e-12
        u, w = np.nonzero(shorter)
        vector[u, w] = vector[u, via[u, w]] + vector1[via[u, w], w]
        length[u, w] = through[u, via[u, w], w]
    adjacent = np.isfinite(length)
    moving = adjacent & ~np.eye(n, dtype=bool)
    direction = np.where(moving, np.arctan2(vector[..., 1], vector[..., 0]), np.nan)
    return adjacent, np.where(adjacent, length, 0.0), direction


def turn_compatible(direction: np.ndarray, turn: float, tolerance: float) -> np.ndarray:
    """(N, N, N) booleans: whether the route u → v → w agrees with the observed ``turn``
    (rad) between two consecutive observed edges, within ``tolerance`` (rad): the map's
    turn at v, direction[v, w] − direction[u, v], is within it, or one of the two moves
    is a stay (NaN direction: not constrained).  ``direction`` as from :func:`map_moves`."""
    map_turn = direction[None, :, :] - direction[:, :, None]
    error = np.abs((turn - map_turn + math.pi) % (2 * math.pi) - math.pi)
    return np.isnan(map_turn) | (error <= tolerance)


def edge_weights(
    moves: tuple[np.ndarray, np.ndarray, np.ndarray],
    match: tuple[np.ndarray, np.ndarray],
    categories: tuple[str | None, str | None],
    map_categories: Sequence[str | None],
    length: float,
    config: RouteConfig = RouteConfig(),
) -> np.ndarray:
    """W_i[u, v]: the weight of every map move u → v for one observed edge (module doc).

    ``moves`` = (adjacency, lengths, directions) of the map's states (:func:`map_moves`);
    ``match`` = (P(fp_i | u) = exp(−c_i(u)) for all u, the same of fp_{i+1} for all v),
    each (N,) in (0, 1]; ``categories`` the
    observed categories of the edge's two ends; ``length`` metres of the observed edge.
    """
    adjacent, map_length, _ = moves
    cats = np.asarray(map_categories)
    agree_from = cats == categories[0]
    agree_to = cats == categories[1]
    both = agree_from[:, None] & agree_to[None, :]
    one = agree_from[:, None] ^ agree_to[None, :]
    f = np.where(both, 1.0, np.where(one, config.k1, config.k2))
    w_nodes = f * np.exp(-config.gamma * np.abs(length - map_length))
    w_objects = np.outer(match[0], match[1]) ** (0.5 * config.gamma_objects)
    return np.where(adjacent, 0.5 * (w_nodes + w_objects), 0.0)


def route_end_weights(history: Sequence[np.ndarray], previous: int | None = None,
                      alpha: float = 1.0,
                      compatible: Sequence[np.ndarray] | None = None) -> np.ndarray:
    """(N,) the weight of the heaviest route over the edges of ``history`` ending at each
    node: max over (y_0 … y_k = v) of Π_i history[i][y_i, y_{i+1}], over the routes whose
    every two consecutive moves are ``compatible``, every route whose second-to-last node
    y_{k−1} is not ``previous`` multiplied by ``alpha`` (the continuity modification;
    ``previous`` None: none).

    Args:
        history: the k ≥ 1 edge-weight matrices (N, N) of the last k observed edges, oldest
            first.
        previous: the state index estimated after the edge before the last, or None.
        alpha: the continuity factor in (0, 1].
        compatible: k − 1 boolean (N, N, N) arrays, [j][u, v, w]: the moves u → v (edge j)
            and v → w (edge j + 1) agree with the encoders (:func:`turn_compatible`);
            None: every route is.
    Returns:
        (N,) the maximum of the order-k tensor W'_{1..k} over the routes ending at each node.
    """
    if not history:
        raise DomainError("route_end_weights: history holds no edge")
    if compatible is not None and len(compatible) != len(history) - 1:
        raise DomainError("route_end_weights: compatible needs one mask per pair of edges")
    # best[v, w]: the heaviest route so far whose last move is v -> w (pairs of states,
    # because the turn constraint links consecutive moves)
    best = np.asarray(history[0], dtype=float)
    for j, w in enumerate(history[1:]):
        step = best[:, :, None] * np.asarray(w, dtype=float)[None, :, :]
        if compatible is not None:
            step = np.where(compatible[j], step, 0.0)
        best = step.max(axis=0)
    if previous is not None:
        factor = np.full(best.shape[0], alpha)
        factor[previous] = 1.0
        best = factor[:, None] * best
    return best.max(axis=0)


class RouteResult(NamedTuple):
    """Per observed edge i (between observed nodes i and i+1): the estimated state index of
    node i+1, the best route weight ending at every state (E, N), and the observed nodes."""

    estimate: np.ndarray
    end_weights: np.ndarray
    nodes: tuple[ObservedNode, ...]


class RouteEvidence(NamedTuple):
    """What a drive tells route consistency, independent of the fitted hyperparameters:
    the observed nodes (P), the match exp(−c(u)) of each with every state (P, N; 1 at its
    best-matching state, module doc), the observed categories (P,), the map's (N,), the
    map's moves (:func:`map_moves`),
    each observed edge's odometric length (P − 1,) metres and the turn (P − 2,) radians
    between consecutive observed edges' directions of travel."""

    nodes: tuple[ObservedNode, ...]
    match: np.ndarray
    categories: tuple[str | None, ...]
    map_categories: tuple[str | None, ...]
    moves: tuple[np.ndarray, np.ndarray, np.ndarray]
    lengths: np.ndarray
    turns: np.ndarray

    def weights(self, i: int, config: RouteConfig) -> np.ndarray:
        """(N, N) W_i, the edge weights of observed edge i (:func:`edge_weights`)."""
        return edge_weights(self.moves, (self.match[i], self.match[i + 1]),
                            (self.categories[i], self.categories[i + 1]),
                            self.map_categories, float(self.lengths[i]), config)

    def compatible(self, i: int, config: RouteConfig) -> np.ndarray:
        """(N, N, N) the routes u → v → w over observed edges i, i + 1 that agree with the
        encoders' turn between them (:func:`turn_compatible`)."""
        return turn_compatible(self.moves[2], float(self.turns[i]), config.turn_tolerance)


def route_evidence(topomap: TopologicalMap, descriptors: Sequence[Any], odometry: np.ndarray,
                   model: PlaceModel, mapping: MappingConfig | None = None,
                   reach: int = RouteConfig.reach) -> RouteEvidence:
    """The drive's observed nodes and everything edge weights need of them (see
    :class:`RouteEvidence`), the moves spanning up to ``reach`` map edges (give the
    configuration's, :class:`RouteConfig`); DomainError when the drive holds fewer than two
    observed places."""
    nodes = observed_nodes(descriptors, odometry, model, mapping)
    if len(nodes) < 2:
        raise DomainError("route_localize: the drive holds fewer than two observed places")
    views = model.views(topomap, 0)
    # every reading of the observed node, as the paper uses every detection along an edge:
    # one reading is a coin toss between look-alikes that the node's other readings decide
    mean = np.stack([np.mean([model.scores(views, descriptors[t])
                              for t in range(o.start, o.stop)], axis=0) for o in nodes])
    match = np.exp(model.sharpness * (mean - mean.max(axis=1, keepdims=True)))
    lengths = np.array([b.travel - a.travel for a, b in itertools.pairwise(nodes)])
    heading = [math.atan2(b.y - a.y, b.x - a.x) for a, b in itertools.pairwise(nodes)]
    turns = np.array([wrap_angle(b - a) for a, b in itertools.pairwise(heading)])
    return RouteEvidence(tuple(nodes), match,
                         tuple(model.category(descriptors[o.middle]) for o in nodes),
                         tuple(model.category(m) for m in topomap.means),
                         map_moves(topomap, reach),
                         lengths, turns)


def route_from_evidence(evidence: RouteEvidence, config: RouteConfig = RouteConfig()
                        ) -> RouteResult:
    """Route-consistency localization over ``evidence``: after each observed edge, the end
    weights of the order-k tensor with the continuity modification and their argmax."""
    history: list[np.ndarray] = []
    compatible: list[np.ndarray] = []
    estimates, ends = [], []
    previous = None
    for i in range(len(evidence.lengths)):
        history = [*history, evidence.weights(i, config)][-config.order:]
        if i > 0 and config.order > 1:
            compatible = [*compatible, evidence.compatible(i - 1, config)][1 - config.order:]
        pairs = compatible[1 - len(history):] if len(history) > 1 else []
        end = route_end_weights(history, previous, config.alpha, pairs)
        previous = int(np.argmax(end))
        estimates.append(previous)
        ends.append(end)
    return RouteResult(np.array(estimates), np.array(ends), evidence.nodes)


def route_localize(
    topomap: TopologicalMap,
    descriptors: Sequence[Any],
    odometry: np.ndarray,
    model: PlaceModel,
    config: RouteConfig = RouteConfig(),
    mapping: MappingConfig | None = None,
) -> RouteResult:
    """Route-consistency localization of a drive on ``topomap`` (see the module doc)."""
    return route_from_evidence(route_evidence(topomap, descriptors, odometry, model, mapping,
                                              config.reach), config)


def shortfalls(scores: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """(E,) each evaluated edge's term of the AEL (paper 003, eq. 5–6): 1 − w_norm where
    w_norm < 1, else 0, with w_norm = score(true) / max over the other states.

    ``scores`` (E, N): the weight of each state after each evaluated edge (route weights
    or beliefs); ``truth`` (E,): the true state.  An edge with a positive term is a
    localization error; its size is how far the real weight falls short of the best other.
    """
    scores = np.asarray(scores, dtype=float)
    truth = np.asarray(truth, dtype=np.int64)
    real = scores[np.arange(len(truth)), truth]
    others = scores.copy()
    others[np.arange(len(truth)), truth] = -np.inf
    best_other = others.max(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        norm = np.where(best_other > 0, real / best_other, np.inf)
    return np.where(norm < 1, 1.0 - norm, 0.0)


def ael(scores: np.ndarray, truth: np.ndarray) -> float:
    """The accumulated error of localization (paper 003, eq. 6): the sum of
    :func:`shortfalls` (0 is perfect).

    ``scores`` (E, N): the weight of each state after each evaluated edge (route weights
    or beliefs); ``truth`` (E,): the true state.
    """
    return float(np.sum(shortfalls(scores, truth)))
