"""Relaxation of a topological map's node positions over its measured edges.

Every edge of a map built by :func:`~fingerprint_slam.slam.loops.map_with_loops` holds the
move the odometry measured between its two places on one traversal: a few metres of dead
reckoning.  Node poses are the raw odometry of the reading that mapped them, so two nodes
mapped a loop apart are that loop's drift apart, although the loop-closing edge measured
where one lies from the other.  The relaxed positions p (N, 2) minimise

    Σ_e ‖(p_b − p_a) − v_e‖² / ℓ_e

over the map's edges e = (a, b): v_e the edge's displacement in the map frame (its
(dx, dy) turned by a's heading), ℓ_e its path length in metres.  Odometric error is taken
as a random walk along the path, its variance growing with the metres travelled, so that
a loop's misclosure is spread over its edges in proportion to their lengths (the least-
squares estimate of a linear Gaussian pose graph with fixed headings).  The first node of
each connected part stays where it is: the frame's gauge.  Headings are left as mapped
(an edge's measured turn is that of the two raw headings), which makes the problem linear
and leaves the edges, expressed in their source's frame, as they are.

The same weights give the uncertainty of a relaxed relative position: the effective
resistance R(a, b) between two nodes of the graph whose edge resistances are the lengths
(:func:`resistance_distances`; metres).  It is the travel along the one path between them
in a tree, and less where loops join them several ways; ``drift`` × R(a, b) is then the
dead-reckoning error that :func:`~fingerprint_slam.slam.mapping.join_places` trusts, as
``drift`` × the travel between two readings is without relaxation.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import replace

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components
from scipy.sparse.linalg import splu

from bayesprog.errors import DomainError
from fingerprint_slam.slam.topomap import TopologicalMap

__all__ = ["edge_vectors", "relax_map", "relaxed_positions", "resistance_distances"]

# an edge measured as no travel still constrains its two places: the shortest length that
# weighs it (metres)
_MIN_LENGTH = 1e-3


def edge_vectors(topomap: TopologicalMap) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The map's edges as a pose graph: (E, 2) state indices (source, target), (E, 2)
    displacements source → target in the map frame (metres, the edge's (dx, dy) turned by
    the source's heading) and (E,) path lengths (metres, at least a millimetre)."""
    pairs = np.array([(topomap.index(e.source), topomap.index(e.target))
                      for e in topomap.edges], dtype=np.int64).reshape(-1, 2)
    heading = topomap.poses()[pairs[:, 0], 2] if len(pairs) else np.zeros(0)
    local = np.array([(e.dx, e.dy) for e in topomap.edges], dtype=float).reshape(-1, 2)
    c, s = np.cos(heading), np.sin(heading)
    vectors = np.column_stack([c * local[:, 0] - s * local[:, 1],
                               s * local[:, 0] + c * local[:, 1]])
    lengths = np.maximum([e.length for e in topomap.edges], _MIN_LENGTH).reshape(-1)
    return pairs, vectors, lengths


def _laplacian(n: int, pairs: np.ndarray, weights: np.ndarray) -> sp.csc_matrix:
    a, b = pairs[:, 0], pairs[:, 1]
    rows = np.concatenate([a, b, a, b])
    cols = np.concatenate([a, b, b, a])
    data = np.concatenate([weights, weights, -weights, -weights])
    return sp.csc_matrix((data, (rows, cols)), shape=(n, n))


def _grounded(topomap: TopologicalMap):
    """The weighted Laplacian with each connected part's first node held (its row and
    column replaced by the identity), factorised; the part labels; the pose graph."""
    n = len(topomap)
    pairs, vectors, lengths = edge_vectors(topomap)
    laplacian = _laplacian(n, pairs, 1.0 / lengths)
    _, part = connected_components(laplacian != 0, directed=False) if n else (0, np.zeros(0))
    part = np.asarray(part, dtype=np.int64)
    anchors = np.unique(part, return_index=True)[1]
    keep = np.ones(n)
    keep[anchors] = 0.0
    hold = sp.diags(keep)
    grounded = (hold @ laplacian @ hold + sp.diags(1.0 - keep)).tocsc()
    return splu(grounded), part, anchors, pairs, vectors, lengths


def relaxed_positions(topomap: TopologicalMap) -> np.ndarray:
    """(N, 2) node positions (metres, map frame) minimising Σ_e ‖p_b − p_a − v_e‖² / ℓ_e
    over the map's edges (module doc), each connected part's first node held at its pose.
    A map whose edges agree with its poses (no loop misclosure) is returned as it is."""
    if len(topomap) == 0:
        return np.zeros((0, 2))
    raw = topomap.poses()[:, :2]
    lu, _, anchors, pairs, vectors, lengths = _grounded(topomap)
    # normal equations L p = Σ_e w_e (e_b − e_a) v_e, the held nodes' rows replaced by
    # their positions, the other rows corrected for the held nodes' known terms
    rhs = np.zeros_like(raw)
    weighted = vectors / lengths[:, None]
    np.add.at(rhs, pairs[:, 1], weighted)
    np.add.at(rhs, pairs[:, 0], -weighted)
    held = np.zeros(len(topomap), dtype=bool)
    held[anchors] = True
    a, b = pairs[:, 0], pairs[:, 1]
    weights = (1.0 / lengths)[:, None]
    np.add.at(rhs, b, np.where(held[a][:, None], weights * raw[a], 0.0))
    np.add.at(rhs, a, np.where(held[b][:, None], weights * raw[b], 0.0))
    rhs[anchors] = raw[anchors]  # a held node's row is the identity
    positions = lu.solve(rhs)
    if not np.all(np.isfinite(positions)):
        raise DomainError(f"relaxed_positions: map {topomap.name!r} gives non-finite "
                          "positions")
    return positions


def relax_map(topomap: TopologicalMap) -> TopologicalMap:
    """The map with its node positions relaxed (:func:`relaxed_positions`), headings and
    edges as they are."""
    positions = relaxed_positions(topomap)
    nodes = tuple(replace(node, pose=(float(x), float(y), node.pose[2]))
                  for node, (x, y) in zip(topomap.nodes, positions, strict=True))
    return replace(topomap, nodes=nodes)


def resistance_distances(topomap: TopologicalMap, pairs: Iterable[tuple[int, int]]
                         ) -> np.ndarray:
    """(P,) the effective resistance (metres) between the nodes of each pair of state
    indices in the graph of the map's edges, resistances their path lengths: how far the
    relaxed relative position of the two may be off, in metres of dead reckoning (module
    doc).  0 for a node with itself, inf for two nodes no edges join."""
    pairs = np.asarray(list(pairs), dtype=np.int64).reshape(-1, 2)
    out = np.zeros(len(pairs))
    if not len(pairs):
        return out
    lu, part, anchors, *_ = _grounded(topomap)
    held = np.zeros(len(topomap), dtype=bool)
    held[anchors] = True
    for k, (a, b) in enumerate(pairs):
        if a == b:
            continue
        if part[a] != part[b]:
            out[k] = math.inf
            continue
        # with one node of the part held at potential 0, a unit current in at a and out at
        # b (none at a held node: its row is the identity) gives R = φ_a − φ_b
        current = np.zeros(len(topomap))
        current[a] += 0.0 if held[a] else 1.0
        current[b] -= 0.0 if held[b] else 1.0
        potential = lu.solve(current)
        out[k] = float(potential[a] - potential[b])
    return out
