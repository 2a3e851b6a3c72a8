"""Route-consistency localization on a topological map, after Lafuente-Arroyo et al. (003).

Instead of a belief updated at every reading, the robot segments its drive into observed
nodes (with the mapper's own test, :func:`~fingerprint_slam.slam.mapping.segment_push`) and
scores, after every observed edge, the routes of the map that could have produced the
last k edges.  The weight of map edge u → v for observed edge i (eq. 1–4 of the paper,
with fingerprints in the place of detected objects):

    w_i(u, v) = ½ [ f_i · exp(−γ₁ |d_i − d'_uv|) + sqrt(P(fp_i | u) · P(fp_{i+1} | v)) ]

* f_i = 1 when the categories of both end nodes agree with those observed, K₁ when one
  differs, K₂ when both (eq. 3); categories come from the place model (for fingerprints
  the open directions: end, corridor, L, T, cross, the laser-signature classes of the
  paper; a model without categories gives f_i = 1);
* d_i the odometric length of the observed edge, d'_uv the map edge's length (metres);
  staying on one node (u = v) is a move of length 0;
* P(fp | u) = exp(s(fp, u)), the place model's match of the end nodes with the node's
  summary (for fingerprints 1 / (1 + GA*(fp, fp_u)));
* an entry is 0 unless u and v are adjacent (or equal) in the map and the observed turn
  agrees with the map's within ``turn_tolerance`` (the adjacency and encoder constraints).

A route's weight is the product over its last k edges (the order-k matrix W_{1..k}); the
location is the end node of the heaviest route, and routes that do not continue the
previous estimate are multiplied by α < 1 (the paper's temporal consistency, α = 0.9).
The products are max-product chains of N × N matrices, so order 3 on a 100-node map costs
three matrix "multiplications".  :func:`ael` is the paper's accumulated error of
localization (eq. 6).
"""

from __future__ import annotations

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
    "RouteResult",
    "ael",
    "edge_weights",
    "map_moves",
    "observed_nodes",
    "route_localize",
]

class ObservedNode(NamedTuple):
    """A place the robot detected on its route: readings ``start..stop-1``, its middle
    reading ``middle``, the travel there (metres) and the odometric heading (radians)."""

    start: int
    stop: int
    middle: int
    travel: float
    heading: float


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
        out.append(ObservedNode(int(a), int(b), mid, float(travel[mid]), float(odometry[mid, 2])))
    return out


@dataclass(frozen=True)
class RouteConfig:
    """Parameters of route-consistency localization: γ₁ (1/metre), K₁, K₂ (category
    penalties), the order k (edges per route), α (temporal consistency), the turn
    tolerance (radians) of the encoder constraint."""

    gamma: float = 0.5
    k1: float = 0.7
    k2: float = 0.8
    order: int = 3
    alpha: float = 0.9
    turn_tolerance: float = math.radians(60.0)

    def __post_init__(self) -> None:
        if self.order < 1:
            raise DomainError("RouteConfig.order must be at least 1")
        for name in ("k1", "k2", "alpha"):
            if not 0 < getattr(self, name) <= 1:
                raise DomainError(f"RouteConfig.{name} must lie in (0, 1]")
        if self.gamma < 0 or self.turn_tolerance < 0:
            raise DomainError("RouteConfig.gamma and turn_tolerance must be >= 0")


def map_moves(topomap: TopologicalMap) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Adjacency (self-loops included), edge lengths (m) and turns (rad) between states."""
    n = len(topomap)
    adjacent = np.eye(n, dtype=bool)
    length = np.zeros((n, n))
    turn = np.zeros((n, n))
    for e in topomap.edges:
        a, b = topomap.index(e.source), topomap.index(e.target)
        adjacent[a, b] = adjacent[b, a] = True
        length[a, b] = length[b, a] = e.length
        turn[a, b], turn[b, a] = e.dtheta, -e.dtheta
    return adjacent, length, turn


def edge_weights(
    moves: tuple[np.ndarray, np.ndarray, np.ndarray],
    match: tuple[np.ndarray, np.ndarray],
    categories: tuple[str | None, str | None],
    map_categories: Sequence[str | None],
    length: float,
    turn: float,
    config: RouteConfig = RouteConfig(),
) -> np.ndarray:
    """W_i[u, v]: the weight of every map move u → v for one observed edge (module doc).

    ``moves`` = (adjacency, lengths, turns) of the map's states (:func:`map_moves`);
    ``match`` = (P(fp_i | u) for all u, P(fp_{i+1} | v) for all v); ``categories`` the
    observed categories of the edge's two ends; ``length`` metres and ``turn`` radians of
    the observed edge.
    """
    adjacent, map_length, map_turn = moves
    cats = np.asarray(map_categories)
    agree_from = cats == categories[0]
    agree_to = cats == categories[1]
    both = agree_from[:, None] & agree_to[None, :]
    one = agree_from[:, None] ^ agree_to[None, :]
    f = np.where(both, 1.0, np.where(one, config.k1, config.k2))
    w_nodes = f * np.exp(-config.gamma * np.abs(length - map_length))
    w_objects = np.sqrt(np.outer(match[0], match[1]))
    turn_error = (turn - map_turn + math.pi) % (2 * math.pi) - math.pi
    turn_ok = np.abs(turn_error) <= config.turn_tolerance
    return np.where(adjacent & turn_ok, 0.5 * (w_nodes + w_objects), 0.0)


def _max_product(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return (a[:, :, None] * b[None, :, :]).max(axis=1)


class RouteResult(NamedTuple):
    """Per observed edge i (between observed nodes i and i+1): the estimated state index of
    node i+1, the best route weight ending at every state (E, N), and the observed nodes."""

    estimate: np.ndarray
    end_weights: np.ndarray
    nodes: tuple[ObservedNode, ...]


def route_localize(
    topomap: TopologicalMap,
    descriptors: Sequence[Any],
    odometry: np.ndarray,
    model: PlaceModel,
    config: RouteConfig = RouteConfig(),
    mapping: MappingConfig | None = None,
) -> RouteResult:
    """Route-consistency localization of a drive on ``topomap`` (see the module doc)."""
    nodes = observed_nodes(descriptors, odometry, model, mapping)
    if len(nodes) < 2:
        raise DomainError("route_localize: the drive holds fewer than two observed places")
    views = model.views(topomap, 0)
    map_categories = [model.category(m) for m in topomap.means]
    match = [np.exp(model.scores(views, descriptors[o.middle])) for o in nodes]
    cats = [model.category(descriptors[o.middle]) for o in nodes]
    moves = map_moves(topomap)
    adjacent = moves[0]
    history: list[np.ndarray] = []
    estimates, ends = [], []
    previous = None
    for i in range(len(nodes) - 1):
        a, b = nodes[i], nodes[i + 1]
        w = edge_weights(moves, (match[i], match[i + 1]), (cats[i], cats[i + 1]),
                         map_categories, b.travel - a.travel, wrap_angle(b.heading - a.heading),
                         config)
        history = [*history, w][-config.order :]
        chain = history[0]
        for m in history[1:]:
            chain = _max_product(chain, m)
        end = chain.max(axis=0)
        if previous is not None:
            end = np.where(adjacent[previous], end, config.alpha * end)
        previous = int(np.argmax(end))
        estimates.append(previous)
        ends.append(end)
    return RouteResult(np.array(estimates), np.array(ends), tuple(nodes))


def ael(scores: np.ndarray, truth: np.ndarray) -> float:
    """The accumulated error of localization (paper 003, eq. 6).

    ``scores`` (E, N): the weight of each state after each evaluated edge (route weights
    or beliefs); ``truth`` (E,): the true state.  With w_norm = score(true) / max over the
    other states, AEL = Σ (1 − w_norm) over the edges where w_norm < 1 (0 is perfect).
    """
    scores = np.asarray(scores, dtype=float)
    truth = np.asarray(truth, dtype=np.int64)
    real = scores[np.arange(len(truth)), truth]
    others = scores.copy()
    others[np.arange(len(truth)), truth] = -np.inf
    best_other = others.max(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        norm = np.where(best_other > 0, real / best_other, np.inf)
    return float(np.sum(np.where(norm < 1, 1.0 - norm, 0.0)))
