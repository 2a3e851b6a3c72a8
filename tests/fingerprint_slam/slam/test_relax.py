"""Relaxation of node positions over the measured edges, and the joins it makes trusted."""

from __future__ import annotations

import math

import networkx as nx
import numpy as np
import pytest

from bayesprog.errors import DomainError
from fingerprint_slam.slam.loop_state import LoopConfig
from fingerprint_slam.slam.mapping import join_places
from fingerprint_slam.slam.relax import (
    edge_vectors,
    relax_map,
    relaxed_positions,
    resistance_distances,
)
from fingerprint_slam.slam.topomap import MapEdge, MapNode, TopologicalMap


def _map(raw: np.ndarray, moves: list[tuple[int, int, float, float]], headings=None,
         true: np.ndarray | None = None) -> TopologicalMap:
    """Nodes at ``raw`` (N, 2) odometric positions and edges (a, b, x, y): the move a → b
    measured in the map frame, stored in a's frame."""
    headings = np.zeros(len(raw)) if headings is None else np.asarray(headings)
    nodes = tuple(MapNode(k, f"place-{k}", pose=(*map(float, raw[k]), float(headings[k])),
                          true_pose=None if true is None else (*map(float, true[k]), 0.0))
                  for k in range(len(raw)))
    edges = []
    for a, b, x, y in moves:
        c, s = math.cos(headings[a]), math.sin(headings[a])
        edges.append(MapEdge(a, b, c * x + s * y, -s * x + c * y, 0.0, math.hypot(x, y)))
    return TopologicalMap(nodes, tuple(edges))


def _least_squares_oracle(topomap: TopologicalMap) -> np.ndarray:
    """The weighted least-squares positions by a dense design matrix, node 0 held."""
    pairs, vectors, lengths = edge_vectors(topomap)
    n = len(topomap)
    design = np.zeros((len(pairs), n - 1))
    for k, (a, b) in enumerate(pairs):
        if b:
            design[k, b - 1] += 1.0
        if a:
            design[k, a - 1] -= 1.0
    held = topomap.poses()[0, :2]
    target = vectors.copy()
    target += np.outer(pairs[:, 0] == 0, held) - np.outer(pairs[:, 1] == 0, held)
    scale = 1.0 / np.sqrt(lengths)
    free = np.linalg.lstsq(design * scale[:, None], target * scale[:, None], rcond=None)[0]
    return np.vstack([held, free])


def test_a_loops_misclosure_is_spread_as_weighted_least_squares():
    rng = np.random.default_rng(3)
    # a 10 m square of 8 nodes and a diagonal, measured with noise; raw poses drifted
    true = np.array([[0, 0], [5, 0], [10, 0], [10, 5], [10, 10], [5, 10], [0, 10], [0, 5]],
                    dtype=float)
    raw = true + np.cumsum(rng.normal(0, 0.3, true.shape), axis=0)
    pairs = [(k, (k + 1) % 8) for k in range(8)] + [(1, 5)]
    moves = [(a, b, *(true[b] - true[a] + rng.normal(0, 0.1, 2))) for a, b in pairs]
    topomap = _map(raw, moves, headings=rng.uniform(-math.pi, math.pi, 8))
    np.testing.assert_allclose(relaxed_positions(topomap), _least_squares_oracle(topomap),
                               atol=1e-9)
    relaxed = relax_map(topomap)
    assert relaxed.poses()[0, :2].tolist() == raw[0].tolist()  # the gauge
    np.testing.assert_array_equal(relaxed.poses()[:, 2], topomap.poses()[:, 2])
    assert relaxed.edges == topomap.edges
    # closer to the truth (in the frame the held node sets) than the raw odometry
    true = true + raw[0] - true[0]
    error = np.linalg.norm(relaxed.poses()[:, :2] - true, axis=1).max()
    assert error < 0.3 < np.linalg.norm(raw - true, axis=1).max()


def test_a_map_whose_edges_agree_with_its_poses_stays_put():
    raw = np.array([[0.0, 0.0], [2.0, 0.5], [4.0, -1.0], [3.0, 3.0]])
    moves = [(0, 1, 2.0, 0.5), (1, 2, 2.0, -1.5), (2, 3, -1.0, 4.0), (3, 0, -3.0, -3.0)]
    np.testing.assert_allclose(relaxed_positions(_map(raw, moves, [0.3, 1.0, -2.0, 0.0])),
                               raw, atol=1e-12)


def test_each_part_of_a_disconnected_map_keeps_its_first_node():
    raw = np.array([[0.0, 0.0], [1.0, 0.0], [5.0, 5.0], [7.0, 5.0]])
    topomap = _map(raw, [(0, 1, 2.0, 0.0), (2, 3, 1.0, 0.0)])
    np.testing.assert_allclose(relaxed_positions(topomap),
                               [[0, 0], [2, 0], [5, 5], [6, 5]], atol=1e-12)
    assert resistance_distances(topomap, [(0, 2), (1, 1)]).tolist() == [math.inf, 0.0]


def test_resistance_is_networkx_resistance_distance_with_lengths_as_resistances():
    rng = np.random.default_rng(0)
    graph = nx.connected_watts_strogatz_graph(12, 4, 0.3, seed=1)
    xy = rng.uniform(0, 20, (12, 2))
    moves = [(a, b, *(xy[b] - xy[a])) for a, b in graph.edges]
    topomap = _map(xy, moves)
    for a, b, x, y in moves:
        graph[a][b]["length"] = math.hypot(x, y)
    pairs = [(0, 5), (3, 11), (7, 2), (4, 4)]
    expected = [nx.resistance_distance(graph, a, b, weight="length", invert_weight=True)
                if a != b else 0.0 for a, b in pairs]
    np.testing.assert_allclose(resistance_distances(topomap, pairs), expected, rtol=1e-9)
    # in series the lengths add; a chain's resistance is its travel
    chain = _map(np.array([[0.0, 0], [2, 0], [5, 0]]), [(0, 1, 2.0, 0.0), (1, 2, 3.0, 0.0)])
    assert resistance_distances(chain, [(0, 2)])[0] == pytest.approx(5.0)


def _square_drive():
    """A 10 m square of 16 nodes driven once, the loop closed at node 0, the robot on
    through node 1 (tracked) and at node 2's place mapping node 16 instead.  Odometry
    drifts 2 m along x over the loop; each node holds 5 readings, edges are measured
    locally (no drift over their few metres)."""
    s = np.linspace(0, 40, 17)[:-1]
    side = np.minimum(s // 10, 3)
    along = s - 10 * side
    corners = np.array([[0, 0], [10, 0], [10, 10], [0, 10]], dtype=float)
    heading = np.array([[1, 0], [0, 1], [-1, 0], [0, -1]], dtype=float)
    true = corners[side.astype(int)] + along[:, None] * heading[side.astype(int)]
    drive = [*range(16), 0, 1, 16]
    travel = 2.5 * np.arange(len(drive))
    true_at = np.vstack([true, true[2]])[drive]
    odometry_at = true_at + np.outer(travel / 40.0, [2.0, 0.0])
    raw = np.vstack([odometry_at[:16], odometry_at[-1]])
    moves = [(k, k + 1, *(true[k + 1] - true[k])) for k in range(15)]
    moves += [(15, 0, *(true[0] - true[15])), (1, 16, *(true[2] - true[1]))]
    topomap = _map(raw, moves, true=np.vstack([true, true[2]]))
    offsets = np.linspace(-0.3, 0.3, 5)
    direction = np.vstack([heading[side.astype(int)], heading[[0]]])[drive]
    xy = np.concatenate([p + offsets[:, None] * d for p, d in
                         zip(odometry_at, direction, strict=True)])
    assignment = np.repeat(drive, 5)
    odometry = np.column_stack([xy, np.zeros(len(xy))])
    return topomap, assignment, odometry


def test_relaxation_joins_a_place_mapped_twice_across_a_closed_loop():
    topomap, assignment, odometry = _square_drive()
    raw_joined = join_places(topomap, assignment, odometry, 0.75, 0.03)
    assert raw_joined.edge(16, 2) is None  # 2 m apart in odometry
    joined = join_places(topomap, assignment, odometry, 0.75, 0.03, relax=True,
                         trust="resistance")
    assert joined.edge(16, 2) is not None
    # no other new edge: the relaxed square has no two other places within 0.75 m
    assert len(joined.edges) == len(topomap.edges) + 1
    # the map keeps the relaxed positions, nearer the truth than the raw odometry
    error = np.linalg.norm(joined.poses()[:, :2] - joined.true_poses()[:, :2], axis=1)
    raw_error = np.linalg.norm(topomap.poses()[:, :2] - topomap.true_poses()[:, :2], axis=1)
    assert error.max() < 0.1 < 1.5 < raw_error.max()
    # the new edge is the relaxed displacement: node 2's place seen from node 16's
    edge = joined.edge(16, 2)
    assert math.hypot(edge.dx, edge.dy) < 0.1


def test_relaxed_joins_trust_the_resistance_not_the_travel():
    topomap, assignment, odometry = _square_drive()
    # R(16, 2) is under 5 m (through node 1 and along the loop both ways): trusted at
    # 3 % drift and 0.75 m, not at 30 % drift, where neither rule joins
    r = resistance_distances(topomap, [(topomap.index(16), topomap.index(2))])[0]
    assert 2.0 < r < 5.0
    untrusted = join_places(topomap, assignment, odometry, 0.75, 0.3, relax=True,
                            trust="resistance")
    assert untrusted.edge(16, 2) is None


def test_relaxing_with_the_travel_rule_moves_the_nodes_not_the_joins():
    topomap, assignment, odometry = _square_drive()
    raw = join_places(topomap, assignment, odometry, 0.75, 0.03)
    relaxed = join_places(topomap, assignment, odometry, 0.75, 0.03, relax=True)
    assert relaxed.edges == raw.edges  # the joins measured by the raw poses
    np.testing.assert_allclose(relaxed.poses()[:, :2], relaxed_positions(raw))


def test_resistance_trust_relaxes_the_map_even_without_proximity_joins():
    topomap, assignment, odometry = _square_drive()
    consecutive = join_places(topomap, assignment, odometry, 0.0, 0.03, relax=True,
                              trust="resistance")
    assert consecutive.edge(16, 2) is None  # radius 0: consecutive readings only
    np.testing.assert_allclose(consecutive.poses()[:, :2], relaxed_positions(topomap))


def test_resistance_trust_needs_the_relaxation():
    topomap, assignment, odometry = _square_drive()
    with pytest.raises(DomainError, match="trust"):
        join_places(topomap, assignment, odometry, 0.75, 0.03, trust="resistance")
    with pytest.raises(DomainError, match=r"LoopConfig\.relax"):
        LoopConfig(relax=True)
