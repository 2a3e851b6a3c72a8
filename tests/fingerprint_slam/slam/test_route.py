"""Route-consistency localization (paper 003): categories, edge weights, routes, AEL."""

from __future__ import annotations

import itertools
import math

import networkx as nx
import numpy as np
import pytest

from bayesprog.errors import DomainError
from fingerprint_slam.fingerprint import Feature, Fingerprint, wrap_angle
from fingerprint_slam.place import FingerprintModel
from fingerprint_slam.place.fingerprint_model import place_category
from fingerprint_slam.slam.mapping import MappingConfig
from fingerprint_slam.slam.route import (
    ObservedNode,
    RouteConfig,
    RouteEvidence,
    ael,
    edge_weights,
    map_moves,
    route_end_weights,
    route_evidence,
    route_localize,
    shortfalls,
    turn_compatible,
)
from fingerprint_slam.slam.route_fit import (
    RouteFitConfig,
    ael_by_order,
    fit_route,
    validation_ael,
    validation_misses,
)
from fingerprint_slam.slam.topomap import MapEdge, MapNode, TopologicalMap
from tests.fingerprint_slam.slam.factories import chain_map, noisy_copy

MODEL = FingerprintModel()


def _place(*degrees: float) -> Fingerprint:
    return Fingerprint.from_features([Feature("c", math.radians(d), 0.9, "laser")
                                      for d in degrees])


@pytest.mark.parametrize(("degrees", "category"), [
    ((-100, -80, 80, 100), "corridor"),  # walls left and right: open ahead and behind
    ((-30, 30, 60, 120, 150, 180, -150, -120, -90, -60), "L"),  # open ahead and left
    ((-150, -120, -90, -60, -30, 30, 60, 90, 120, 150, 180), "end"),  # open ahead only
    ((-60, 60, 180), "T"),  # three openings of 120°
    ((45, 135, -45, -135), "cross"),
])
def test_place_category_from_open_directions(degrees, category):
    assert place_category(_place(*degrees)) == category


def test_edge_weight_follows_eq_1_to_4():
    topomap = chain_map(np.random.default_rng(0), n=3)
    moves = map_moves(topomap)
    config = RouteConfig(gamma=0.5, k1=0.7, k2=0.8)
    match = (np.array([0.5, 0.2, 0.1]), np.array([0.1, 0.4, 0.3]))
    cats = ["corridor", "end", "corridor"]
    w = edge_weights(moves, match, ("corridor", "corridor"), cats, 1.6, config)
    # 0 -> 1 (a 2 m edge): both categories? from agrees, to differs: K1
    expected = 0.5 * (0.7 * math.exp(-0.5 * abs(1.6 - 2.0)) + math.sqrt(0.5 * 0.4))
    assert w[0, 1] == pytest.approx(expected)
    # staying on node 2: a move of length 0, both categories agree
    assert w[2, 2] == pytest.approx(0.5 * (math.exp(-0.5 * 1.6) + math.sqrt(0.1 * 0.3)))
    assert w[0, 2] == 0.0  # not adjacent
    sharper = edge_weights(moves, match, ("corridor", "corridor"), cats, 1.6,
                           RouteConfig(gamma=0.5, k1=0.7, k2=0.8, gamma_objects=3.0))
    assert sharper[0, 1] == pytest.approx(
        0.5 * (0.7 * math.exp(-0.5 * 0.4) + (0.5 * 0.4) ** 1.5))  # γ₂ = 3


def test_turns_constrain_consecutive_moves_by_their_directions_of_travel():
    # an L: 0 -> 1 eastwards, 1 -> 2 northwards (node 1's heading points west: mapped
    # while driving back, which must not matter)
    nodes = [MapNode(k, _place(0), (), None, 1, pose, pose, None) for k, pose in
             enumerate([(0.0, 0.0, 0.0), (2.0, 0.0, math.pi), (2.0, 2.0, math.pi / 2)])]
    edges = (MapEdge(0, 1, 2.0, 0.0, math.pi, 2.0), MapEdge(1, 2, 0.0, -2.0, -math.pi / 2, 2.0))
    _, _, direction = map_moves(TopologicalMap(tuple(nodes), edges, "L"))
    assert direction[0, 1] == pytest.approx(0.0)
    assert direction[1, 2] == pytest.approx(math.pi / 2)
    assert abs(direction[1, 0]) == pytest.approx(math.pi)
    left = turn_compatible(direction, math.pi / 2, math.radians(45))
    straight = turn_compatible(direction, 0.0, math.radians(45))
    assert left[0, 1, 2] and not straight[0, 1, 2]
    assert straight[1, 1, 2] and left[1, 1, 2]  # a stay has no direction
    assert not straight[2, 1, 0] and not left[2, 1, 0]  # 2 -> 1 -> 0 turns right


def _random_map(rng: np.random.Generator, n: int) -> TopologicalMap:
    """n nodes at random poses, joined by a random spanning tree and a few more edges."""
    poses = [(float(x), float(y), float(h)) for x, y, h in
             zip(rng.uniform(0, 10, n), rng.uniform(0, 10, n), rng.uniform(-3, 3, n),
                 strict=True)]
    nodes = [MapNode(k, _place(0), (), None, 1, p, p, None) for k, p in enumerate(poses)]
    pairs = {(int(rng.integers(k)), k) for k in range(1, n)}
    pairs |= {tuple(sorted(map(int, rng.choice(n, 2, replace=False)))) for _ in range(n // 2)}
    edges = []
    for a, b in sorted(pairs):
        (xa, ya, ha), (xb, yb, hb) = poses[a], poses[b]
        c, s_ = math.cos(ha), math.sin(ha)
        dx, dy = c * (xb - xa) + s_ * (yb - ya), -s_ * (xb - xa) + c * (yb - ya)
        edges.append(MapEdge(a, b, dx, dy, hb - ha, math.hypot(dx, dy) * rng.uniform(1, 1.3)))
    return TopologicalMap(tuple(nodes), tuple(edges), "random")


@pytest.mark.parametrize("reach", [1, 2, 3])
def test_moves_within_reach_are_the_shortest_paths_of_at_most_reach_edges(reach):
    rng = np.random.default_rng(reach)
    topomap = _random_map(rng, 9)
    adjacent, length, direction = map_moves(topomap, reach)
    graph = topomap.graph
    xy = topomap.poses()[:, :2]
    for u, v in itertools.product(range(len(topomap)), repeat=2):
        a, b = topomap.ids[u], topomap.ids[v]
        # brute force: every simple path of at most `reach` edges
        paths = list(nx.all_simple_paths(graph, a, b, cutoff=reach)) if u != v else []
        assert adjacent[u, v] == (u == v or bool(paths))
        if u == v or not paths:
            assert length[u, v] == 0.0 and np.isnan(direction[u, v])
            continue
        costs = [sum(topomap.edge(p, q).length for p, q in itertools.pairwise(path))
                 for path in paths]
        assert length[u, v] == pytest.approx(min(costs))
        # the net displacement of consistent poses is the straight line between them
        dx, dy = xy[v] - xy[u]
        assert abs(wrap_angle(direction[u, v] - math.atan2(dy, dx))) < 1e-9
    edges, edge_length, _ = map_moves(topomap, 1)
    assert (adjacent >= edges).all()  # a longer reach only adds moves, or shortens them
    assert (length[edges] <= edge_length[edges] + 1e-12).all()


def test_evidence_match_is_the_calibrated_likelihood_relative_to_the_best_node():
    rng = np.random.default_rng(5)
    topomap = chain_map(rng, n=4, members=6, spacing=1.5)
    fps = [noisy_copy(topomap.nodes[k].mean, rng, drop=0.05) for k in (0, 0, 0, 3, 3, 3)]
    odometry = np.column_stack([0.5 * np.arange(6), np.zeros(6), np.zeros(6)])
    model = MODEL.with_sharpness(3.0)
    evidence = route_evidence(topomap, fps, odometry, model, MappingConfig(theta=0.55))
    views = model.views(topomap, 0)
    for node, match in zip(evidence.nodes, evidence.match, strict=True):
        mean = np.mean([model.scores(views, fps[t]) for t in range(node.start, node.stop)],
                       axis=0)
        np.testing.assert_allclose(match, np.exp(3.0 * (mean - mean.max())))
        assert match.max() == pytest.approx(1.0)


def test_routes_localize_a_drive_along_a_chain():
    rng = np.random.default_rng(1)
    topomap = chain_map(rng, n=6, members=10, spacing=1.5)
    path = [k for k in range(6) for _ in range(10)]
    fps = [noisy_copy(topomap.nodes[k].mean, rng, drop=0.05) for k in path]
    x = 0.15 * np.arange(len(fps))
    odometry = np.column_stack([x, np.zeros_like(x), np.zeros_like(x)])
    result = route_localize(topomap, fps, odometry, MODEL, mapping=MappingConfig(theta=0.55))
    truth = np.array([path[n.middle] for n in result.nodes[1:]])
    assert len(result.nodes) == 6
    assert np.mean(result.estimate == truth) >= 0.8
    assert result.estimate[-1] == 5


def test_ael_sums_the_shortfalls_of_the_normalised_real_weight():
    scores = np.array([[0.5, 0.25, 0.1], [0.2, 0.4, 0.1], [0.3, 0.3, 0.0]])
    # w_norm = 2 (discriminating), 0.5 (an error: contributes 0.5), 1 (ambiguous: 0)
    assert ael(scores, np.array([0, 0, 1])) == pytest.approx(0.5)
    assert ael(scores, np.array([0, 1, 0])) == pytest.approx(0.0)


def _brute_force_end_weights(history, previous, alpha, compatible):
    n = history[0].shape[0]
    best = np.zeros(n)
    for route in itertools.product(range(n), repeat=len(history) + 1):
        w = math.prod(m[a, b] for m, a, b in zip(history, route, route[1:], strict=False))
        if not all(c[route[j], route[j + 1], route[j + 2]] for j, c in enumerate(compatible)):
            w = 0.0
        if previous is not None and route[-2] != previous:
            w *= alpha
        best[route[-1]] = max(best[route[-1]], w)
    return best


@pytest.mark.parametrize("order", [1, 2, 3])
@pytest.mark.parametrize("previous", [None, 2])
def test_order_k_max_product_equals_brute_force_over_all_routes(order, previous):
    rng = np.random.default_rng(order)
    n = 5
    adjacent = rng.random((n, n)) < 0.6  # a sparse map: absent moves weigh 0
    history = [np.where(adjacent, rng.random((n, n)), 0.0) for _ in range(order)]
    compatible = [rng.random((n, n, n)) < 0.7 for _ in range(order - 1)]
    got = route_end_weights(history, previous, 0.9, compatible)
    np.testing.assert_allclose(got, _brute_force_end_weights(history, previous, 0.9,
                                                             compatible))
    unconstrained = route_end_weights(history, previous, 0.9)
    np.testing.assert_allclose(unconstrained, _brute_force_end_weights(
        history, previous, 0.9, [np.ones((n, n, n), dtype=bool)] * (order - 1)))


def test_continuity_penalty_scales_routes_that_leave_the_previous_estimate():
    w = np.array([[0.0, 0.5, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.5]])
    # two equal routes: 0 -> 1 and 2 -> 2; the previous estimate was node 2
    ends = route_end_weights([w], previous=2, alpha=0.9)
    assert ends[2] == pytest.approx(0.5)
    assert ends[1] == pytest.approx(0.9 * 0.5)  # does not continue from node 2
    assert int(np.argmax(ends)) == 2
    # no previous estimate, or α = 1: no penalty
    np.testing.assert_allclose(route_end_weights([w]), [0.0, 0.5, 0.5])
    np.testing.assert_allclose(route_end_weights([w], previous=2, alpha=1.0), [0.0, 0.5, 0.5])


def test_ael_per_eq_6_by_hand():
    scores = np.array([[0.2, 0.8, 0.4], [0.9, 0.3, 0.3], [0.6, 0.6, 0.1], [0.1, 0.4, 0.5]])
    truth = np.array([0, 0, 0, 1])
    # w_norm: 0.2/0.8 = 0.25 (error 0.75), 3 (no error), 1 (ambiguous: 0), 0.4/0.5 (0.2)
    assert ael(scores, truth) == pytest.approx(0.75 + 0.2)
    # the terms one by one: an error is an edge with a positive term, a tie is none
    np.testing.assert_allclose(shortfalls(scores, truth), [0.75, 0.0, 0.0, 0.2])


def test_shortfalls_are_zero_where_no_other_state_has_weight():
    scores = np.array([[0.0, 0.0, 0.3], [0.0, 0.0, 0.0]])
    # the true state alone weighs: discriminating; nothing weighs at all: no shortfall
    np.testing.assert_array_equal(shortfalls(scores, np.array([2, 0])), [0.0, 0.0])


def _synthetic_evidence(rng, truth, n, lookalike):
    """Evidence on a ring of n nodes where node k looks like node lookalike[k]."""
    adjacent, _, _ = map_moves(chain_map(rng, n=n, loop=True))
    # 2 m edges; no directions: the turns do not constrain (the look-alikes are the test)
    moves = (adjacent, np.where(np.eye(n, dtype=bool), 0.0, 2.0), np.full((n, n), np.nan))
    match = np.full((len(truth), n), 0.2)
    for i, t in enumerate(truth):
        match[i, lookalike[t]] = rng.uniform(0.75, 0.85)
        match[i, t] = rng.uniform(0.75, 0.85)
    nodes = tuple(ObservedNode(i, i + 1, i, 2.0 * i, 0.0) for i in range(len(truth)))
    return RouteEvidence(nodes, match, ("corridor",) * len(truth), ("corridor",) * n,
                         moves, np.full(len(truth) - 1, 2.0), np.zeros(len(truth) - 2))


def test_fit_returns_the_ael_minimiser_of_the_grid():
    rng = np.random.default_rng(3)
    n = 6
    lookalike = [3, 4, 5, 0, 1, 2]
    evidence, truths = [], []
    for start in (0, 2):
        truth = np.array([(start + i) % n for i in range(6)])
        evidence.append(_synthetic_evidence(rng, truth, n, lookalike))
        truths.append(truth)
    grid = RouteFitConfig(gamma=(0.0, 0.3), gamma_objects=(0.5, 2.0, 6.0), k1=(0.5, 1.0),
                          k2=(0.8,))
    fit = fit_route(evidence, truths, RouteConfig(), grid)
    points = grid.points(RouteConfig())
    keys = [(validation_misses(evidence, truths, c), validation_ael(evidence, truths, c))
            for c in points]
    best = min(range(len(points)), key=lambda i: keys[i])  # the first of equals
    assert fit.config == points[best]
    assert (fit.misses, fit.ael) == pytest.approx(keys[best])
    assert fit.edges == 10
    assert len(set(keys)) > 1  # the grid matters: the test can fail


def test_misses_count_ties_that_ael_forgives():
    rng = np.random.default_rng(4)
    truth = np.array([(2 + i) % 8 for i in range(6)])
    evidence = [_synthetic_evidence(rng, truth, 8, LOOKALIKE)]
    # γ₂ so large that every place-model term vanishes: all weights tie at the node term
    flat = RouteConfig(gamma=0.0, k1=1.0, k2=1.0, gamma_objects=1e4)
    assert validation_ael(evidence, [truth], flat) == pytest.approx(0.0, abs=1e-9)
    assert validation_misses(evidence, [truth], flat) == 5
    assert validation_misses(evidence, [truth], RouteConfig(gamma_objects=2.0)) < 5


#: 8 places in a row or a ring, X B C D Y B C D: every place but X and Y has a look-alike
#: four places away, so that one edge (B C, C D) is ambiguous, while every route of three
#: edges holds X or Y (the paper's corridors with discriminative objects)
LOOKS = (0, 1, 2, 3, 4, 1, 2, 3)
LOOKALIKE = (0, 5, 6, 7, 4, 1, 2, 3)


def test_higher_order_routes_lower_the_ael_on_a_ring_of_look_alikes():
    """One edge cannot tell a place from its look-alike, three consecutive edges can (paper
    003, Fig. 11), measured on W (α = 1).  With α = 0.9 this ring shows no decrease: the
    look-alikes match within ±5 %, so the 10 % continuity penalty keeps a wrong estimate
    made before a distinctive place entered the window (the mission reports both)."""
    n = 8
    totals = {1: 0.0, 3: 0.0}
    for seed in range(20):
        rng = np.random.default_rng(seed)
        truth = np.array([(seed + i) % n for i in range(10)])
        evidence = _synthetic_evidence(rng, truth, n, LOOKALIKE)
        for k, v in ael_by_order(evidence, truth, RouteConfig(alpha=1.0), (1, 3)).items():
            totals[k] += v
    assert totals[1] > 0.3
    assert totals[3] < 0.5 * totals[1]


@pytest.mark.parametrize("field", ["order", "reach"])
@pytest.mark.parametrize("value", [0, True, 1.5])
def test_route_config_names_a_bad_count(field, value):
    with pytest.raises(DomainError, match=f"RouteConfig.{field}"):
        RouteConfig(**{field: value})
