"""The topological map: validation, immutability, edges, merging (loop closing)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from bayesprog.errors import DataError
from fingerprint_slam.slam.topomap import MapEdge, MapNode, TopologicalMap, relative_pose
from tests.fingerprint_slam.slam.factories import chain_map, random_fingerprint


@pytest.fixture
def chain():
    return chain_map(np.random.default_rng(0), n=4)


def test_views_and_graph(chain):
    assert len(chain) == 4 and chain.ids == (0, 1, 2, 3)
    assert chain.neighbours(1) == (0, 2)
    assert chain.hops(0, 3) == 3
    assert chain.graph.number_of_edges() == 3
    assert chain.edge(1, 0).dx == pytest.approx(-2.0)
    assert chain.edge(0, 2) is None
    np.testing.assert_allclose(chain.poses()[:, 0], [0, 2, 4, 6])
    assert chain.next_id == 4


def test_operations_return_new_maps_and_leave_the_old_one(chain):
    node = MapNode(9, random_fingerprint(np.random.default_rng(1)))
    bigger = chain.add_node(node).add_edge(MapEdge(3, 9, 1.0, 0.0, 0.0, 1.0))
    assert len(chain) == 4 and len(chain.edges) == 3
    assert len(bigger) == 5 and bigger.neighbours(9) == (3,)
    assert len(bigger.remove_node(3).edges) == 2


def test_travelling_an_edge_again_averages_it(chain):
    again = chain.add_edge(MapEdge(1, 0, -3.0, 0.0, 0.0, 3.5))
    edge = again.edge(0, 1)
    assert edge.traversals == 2
    # the reversed move of (−3, 0) from 1 is (+3, 0) from 0: mean of 2 and 3
    assert edge.dx == pytest.approx(2.5) and edge.length == pytest.approx(2.75)


def test_merge_folds_a_duplicate_node_and_rewires_its_edges(chain):
    # a duplicate of node 1 reached from node 3 (a loop back): merging re-attaches 3 -> 1
    dup = MapNode(7, chain.node(1).mean, pose=(2.1, 0.0, 0.0))
    looped = chain.add_node(dup).add_edge(MapEdge(3, 7, -3.9, 0.0, 0.0, 3.9))
    merged = looped.merge(1, 7)
    assert 7 not in merged and len(merged) == 4
    assert set(merged.neighbours(1)) == {0, 2, 3}
    with pytest.raises(DataError, match="into itself"):
        merged.merge(1, 1)


def test_merge_keeps_the_map_direction_of_an_edge_mapped_the_other_way(chain):
    # node 1 mapped again (as 7) by a robot heading the other way, which then turned off
    # to a side room 3 m north of it: the room is north of node 1 after the merge too
    dup = MapNode(7, chain.node(1).mean, pose=(2.0, 0.0, math.pi))
    room = MapNode(9, random_fingerprint(np.random.default_rng(2)), pose=(2.0, 3.0, math.pi / 2))
    dx, dy, dtheta = relative_pose(dup.pose, room.pose)
    looped = chain.add_node(dup).add_node(room).add_edge(MapEdge(7, 9, dx, dy, dtheta, 3.0))
    edge = looped.merge(1, 7).edge(1, 9)
    assert (edge.dx, edge.dy) == pytest.approx((0.0, 3.0))
    assert edge.dtheta == pytest.approx(math.pi / 2)
    assert relative_pose(chain.node(1).pose, room.pose) == pytest.approx(
        (edge.dx, edge.dy, edge.dtheta))


@pytest.mark.parametrize(
    ("build", "message"),
    [
        (lambda m: TopologicalMap((*m.nodes, m.nodes[0])), "repeats the id 0"),
        (lambda m: TopologicalMap(m.nodes, (*m.edges, MapEdge(0, 8, 1, 0, 0, 1))),
         "refers to node 8"),
        (lambda m: TopologicalMap(m.nodes, (*m.edges, MapEdge(1, 0, 1, 0, 0, 1))),
         "repeats the edge 1 - 0"),
        (lambda m: MapEdge(0, 1, 3.0, 4.0, 0.0, 4.0), "shorter than the displacement"),
        (lambda m: MapEdge(2, 2, 0, 0, 0, 0), "two different nodes"),
        (lambda m: replace(m.nodes[0], counts=(1,)), "counts for the"),
        (lambda m: replace(m.nodes[0], pose=(0.0, math.nan, 0.0)), "not finite"),
    ],
)
def test_invalid_maps_raise_naming_the_culprit(chain, build, message):
    with pytest.raises(DataError, match=message):
        build(chain)


def test_stability_is_counts_over_views(chain):
    node = replace(chain.nodes[0], counts=(2,) * len(chain.nodes[0].mean), views=4)
    np.testing.assert_allclose(node.stability, 0.5)


@settings(max_examples=50, deadline=None)
@given(a=st.tuples(*[st.floats(-50, 50)] * 2, st.floats(-math.pi, math.pi)),
       b=st.tuples(*[st.floats(-50, 50)] * 2, st.floats(-math.pi, math.pi)))
def test_an_edge_and_its_reverse_compose_to_the_identity(a, b):
    dx, dy, dth = relative_pose(a, b)
    edge = MapEdge(0, 1, dx, dy, dth, math.hypot(dx, dy) + 1e-6)
    back = edge.reversed()
    # b's frame, moved by the reverse displacement, lands on a
    c, s = math.cos(b[2]), math.sin(b[2])
    x = b[0] + c * back.dx - s * back.dy
    y = b[1] + s * back.dx + c * back.dy
    assert x == pytest.approx(a[0], abs=1e-7) and y == pytest.approx(a[1], abs=1e-7)
    assert math.cos(back.dtheta + edge.dtheta) == pytest.approx(1.0)
