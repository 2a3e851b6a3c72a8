"""Automatic mapping (thesis §6.3.1.2): sampling, node opening, mean fingerprint, θ."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bayesprog.errors import DomainError
from fingerprint_slam.alignment import best_rotation
from fingerprint_slam.cost import CostModel
from fingerprint_slam.fingerprint import Feature, Fingerprint
from fingerprint_slam.place import FingerprintModel, mean_fingerprint
from fingerprint_slam.slam.mapping import (
    MappingConfig,
    build_map,
    calibrate_theta,
    dissimilarities,
    join_places,
    sample_indices,
    segment_nodes,
)
from fingerprint_slam.slam.topomap import MapEdge, MapNode, TopologicalMap
from tests.fingerprint_slam.slam.factories import noisy_copy, random_fingerprint

MODEL = FingerprintModel()
COST = MODEL.cost_model


def test_sample_indices_every_delta_d_of_odometric_travel():
    x = np.array([0.0, 0.05, 0.1, 0.16, 0.2, 0.31, 0.5, 0.52])
    odometry = np.column_stack([x, np.zeros_like(x), np.zeros_like(x)])
    # travelled since the last sample: 0.16 at index 3, 0.15 at 5, 0.19 at 6
    assert sample_indices(odometry, 0.15).tolist() == [0, 3, 5, 6]
    stamps = np.arange(8.0)
    assert sample_indices(odometry, 10.0, stamps, delta_t=3.0).tolist() == [0, 3, 6]


def test_dissimilarity_is_one_minus_the_matching_probability():
    rng = np.random.default_rng(0)
    fps = [random_fingerprint(rng) for _ in range(3)]
    d = dissimilarities(fps, MODEL)
    ga = best_rotation(fps[2], [fps[1]], COST)[0][0]
    assert d[0] == 0.0 and d[2] == pytest.approx(1.0 - 1.0 / (1.0 + ga))


def test_mean_fingerprint_counts_reobservations_in_the_medoid_frame():
    base = Fingerprint((Feature("c", -2.0, 0.9, "laser"), Feature("v", -0.7, 0.8, "camera"),
                        Feature("A", 0.4, 0.7, "camera"), Feature("n", 1.5, 0.9, "none"),
                        Feature("E", 2.6, 0.6, "camera")))
    no_a = Fingerprint(tuple(f for f in base.features if f.symbol != "A"))
    members = [base, base.rotate(0.5), no_a, base.rotate(-1.0)]
    mean, counts, medoid = mean_fingerprint(members, CostModel.plain())
    assert medoid == 0 and str(mean) == "cvAnE"
    assert counts == (4, 4, 3, 4, 4)
    expected_u = [0.9, 0.8, 0.7 * 3 / 4, 0.9, 0.6]
    np.testing.assert_allclose(mean.uncertainties, expected_u, rtol=1e-12)
    np.testing.assert_allclose(mean.angles, base.angles, atol=1e-9)


def test_one_member_is_its_own_mean():
    fp = random_fingerprint(np.random.default_rng(1))
    assert mean_fingerprint([fp], COST) == (fp, (1,) * len(fp), 0)
    with pytest.raises(DomainError, match="at least one member"):
        mean_fingerprint([], COST)


def _three_places(rng, per=10):
    places = [random_fingerprint(rng, 14, 20) for _ in range(3)]
    fps = [noisy_copy(places[k], rng, drop=0.05, jitter=0.01) for k in range(3)
           for _ in range(per)]
    x = 0.15 * np.arange(len(fps))
    odometry = np.column_stack([x, np.zeros_like(x), np.zeros_like(x)])
    return fps, odometry


def test_a_node_opens_where_the_place_changes():
    fps, _ = _three_places(np.random.default_rng(2))
    # with debounce 2 the change is confirmed on the second reading past θ and the node
    # starts at the first
    for debounce in (1, 2, 3):
        config = MappingConfig(theta=0.55, debounce=debounce)
        assert segment_nodes(fps, MODEL, config).tolist() == [0, 10, 20]


def test_build_map_joins_consecutive_nodes_by_their_odometry():
    fps, odometry = _three_places(np.random.default_rng(2))
    topomap, assignment = build_map(fps, odometry, MODEL, MappingConfig(theta=0.55),
                                    true_poses=odometry, labels=["a"] * 10 + ["b"] * 20)
    assert len(topomap) == 3 and [len(n.members) for n in topomap.nodes] == [10, 10, 10]
    assert assignment.tolist() == [0] * 10 + [1] * 10 + [2] * 10
    assert [(e.source, e.target) for e in topomap.edges] == [(0, 1), (1, 2)]
    # node poses are their mean positions: 0.675, 2.175, 3.675 m
    assert topomap.edge(0, 1).dx == pytest.approx(1.5)
    assert topomap.edge(0, 1).length >= 1.5 - 1e-9
    assert [n.label for n in topomap.nodes] == ["a", "b", "b"]


def test_calibrated_theta_is_the_median_of_the_thetas_giving_the_true_structure():
    fps, _ = _three_places(np.random.default_rng(5), per=8)
    stretch = fps[:16]  # two real places: one change
    theta = calibrate_theta(stretch, 1, MODEL)
    grid = np.round(np.arange(0.50, 0.951, 0.01), 2)
    good = [t for t in grid if len(segment_nodes(stretch, MODEL, MappingConfig(theta=float(t))))
            == 2]
    assert good and theta == good[len(good) // 2]


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"theta": 1.0}, "theta"), ({"delta_d": 0.0}, "delta_d"), ({"reference": "x"}, "reference"),
    ({"debounce": 0}, "debounce")])
def test_bad_mapping_configs_are_refused(kwargs, message):
    with pytest.raises(DomainError, match=message):
        MappingConfig(**kwargs)


def test_build_map_checks_its_inputs():
    fp = random_fingerprint(np.random.default_rng(0))
    with pytest.raises(DomainError, match=r"\(2, 3\) poses"):
        build_map([fp, fp], np.zeros((3, 3)), MODEL)
    assert math.isfinite(build_map([fp], np.zeros((1, 3)), MODEL)[0].nodes[0].pose[0])


def test_max_extent_measures_a_place_in_space_when_positions_are_known():
    # one place seen for 40 readings (6 m of travel): in and out of a 3 m deep room stays
    # one node, the same readings along a straight 6 m corridor are cut every 3 m
    rng = np.random.default_rng(5)
    place = random_fingerprint(rng, 12, 16)
    fps = [noisy_copy(place, rng, drop=0.05, jitter=0.01) for _ in range(40)]
    config = MappingConfig(theta=0.95, max_extent=3.0)
    depth = 0.15 * np.concatenate([np.arange(20), np.arange(20)[::-1]])
    room = np.column_stack([depth, np.zeros(40), np.zeros(40)])
    corridor = np.column_stack([0.15 * np.arange(40), np.zeros(40), np.zeros(40)])
    assert segment_nodes(fps, MODEL, config, room).tolist() == [0]
    assert segment_nodes(fps, MODEL, config, corridor).tolist() == [0, 20]
    assert segment_nodes(fps, MODEL, config).tolist() == [0, 20]  # travel without positions


def test_join_places_links_a_place_mapped_twice_and_unrecorded_moves():
    rng = np.random.default_rng(3)
    fp = random_fingerprint(rng)
    nodes = [MapNode(k, fp, (fp,), None, 1, pose) for k, pose in
             enumerate([(0.0, 0.0, 0.0), (2.0, 0.0, 0.0), (4.0, 0.0, 0.0), (2.1, 0.2, 1.5),
                        (9.0, 0.0, 0.0)])]
    topomap = TopologicalMap(tuple(nodes), (MapEdge(0, 1, 2.0, 0.0, 0.0, 2.0),
                                            MapEdge(1, 2, 2.0, 0.0, 0.0, 2.0)), "m")
    # readings: 0 0 1 1 2 2 | node 3 over node 1's place | 2 then 4 (no edge recorded)
    xy = [(0, 0), (1, 0), (2, 0), (2.3, 0), (4, 0), (4.5, 0), (2.1, 0.2), (2.2, 0.3),
          (8.5, 0), (9, 0)]
    owner = np.array([0, 0, 1, 1, 2, 2, 3, 3, 2, 4])
    odometry = np.column_stack([np.asarray(xy, float), np.zeros(len(xy))])
    joined = join_places(topomap, owner, odometry, radius=0.75)
    added = {frozenset((e.source, e.target)) for e in joined.edges} - {
        frozenset((e.source, e.target)) for e in topomap.edges}
    # 3 lies on 1 (0.2 m away); 2→3 and 3→2 are moves of the drive; 2→4 too
    assert added == {frozenset((1, 3)), frozenset((2, 3)), frozenset((2, 4))}
    edge = joined.edge(1, 3)
    assert edge.traversals == 1 and edge.length == pytest.approx(math.hypot(0.1, 0.2))
    assert joined.edge(0, 1) == topomap.edge(0, 1)  # existing edges untouched
    # a radius of 0 joins only the moves
    moves = join_places(topomap, owner, odometry, radius=0.0)
    assert moves.edge(1, 3) is None and moves.edge(2, 4) is not None
    # node 3's readings come 4.6 m of travel or more after node 1's: at 5 % error per
    # metre the dead reckoning holds to 0.23 m and the place is joined; at 20 % (0.92 m of
    # drift) two readings 0.3 m apart say nothing, and only the moves are joined
    assert join_places(topomap, owner, odometry, 0.75, drift=0.05).edge(1, 3) is not None
    drifting = join_places(topomap, owner, odometry, 0.75, drift=0.2)
    assert drifting.edge(1, 3) is None and drifting.edge(2, 4) is not None
    with pytest.raises(DomainError, match="node ids for"):
        join_places(topomap, owner[:-1], odometry)
    with pytest.raises(DomainError, match="drift"):
        join_places(topomap, owner, odometry, drift=-0.1)
