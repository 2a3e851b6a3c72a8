"""The laser-submap place model behind the seam: real scans described, matched against a
map of their own log, kept in a map file."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from bayesprog.errors import DataError, DomainError
from fingerprint_slam.io.mapfile import MapFileError, load_map, save_map
from fingerprint_slam.mission.logs import log_drive
from fingerprint_slam.place import PlaceModel, resolve_place_model
from fingerprint_slam.place.laser_model import LaserReading, LaserSubmapModel
from fingerprint_slam.place.laser_submap import retrieve
from fingerprint_slam.place.submap_match import match_grid, match_slack
from fingerprint_slam.slam import MappingConfig, build_map
from tests.conftest import shared_path

MAPPING = MappingConfig(theta=0.999)


@pytest.fixture(scope="module")
def intel():
    """The first part of the Intel lab log, described twice (two odometry noises)."""
    path = shared_path("carmen/intel-corrected.log.gz")
    model = LaserSubmapModel()
    first = log_drive(path, model, stop=0.15, seed=0)
    again = log_drive(path, model, stop=0.15, seed=1)
    return model, first, again


def test_the_model_is_a_place_model_chosen_by_name():
    model = resolve_place_model("laser-submap", {"length_m": 3.0, "exemplars": 2})
    assert isinstance(model, PlaceModel) and model.submap.length_m == 3.0
    assert model.exemplars == 2
    with pytest.raises(DomainError, match="unknown option 'lenght_m'"):
        resolve_place_model("laser-submap", {"lenght_m": 3.0})


def test_a_reading_is_its_submap_and_matches_its_own_place_best(intel):
    model, first, again = intel
    reading = first.descriptors[40]
    assert isinstance(reading, LaserReading) and reading.can_query
    assert reading.stored.image.shape == (model.submap.rings, model.submap.sectors)
    assert reading.queries.shape[0] == len(model.submap.query_offsets_m)
    assert reading.owner.shape[0] == reading.points.shape[0] and reading.origins.shape[1] == 2
    topomap, assignment = build_map(first.descriptors, first.odometry, model, MAPPING,
                                    true_poses=first.true_poses)
    assert len(topomap) >= 5 and all(n.counts is None for n in topomap.nodes)
    views = model.views(topomap)
    steps = range(20, len(again), 7)
    best = [int(np.argmax(model.scores(views, again.descriptors[t]))) for t in steps]
    own = [topomap.index(int(assignment[t])) for t in steps]
    near = [abs(b - o) <= 1 for b, o in zip(best, own, strict=True)]
    assert np.mean(near) >= 0.9  # its own node, or the next one across a boundary
    scores = model.scores(views, again.descriptors[60])
    assert scores.shape == (len(topomap),) and scores.max() <= 0.0
    assert scores.min() == model.floor_score  # nodes not verified: the floor
    matched = list(model.matches(views, again.descriptors[60]))
    assert matched and all(score <= 0 for _, score, _ in matched)


def test_a_loop_closure_query_verifies_its_own_number_of_candidates(intel):
    """``matches`` verifies the ``loop_top_k`` best views by descriptor, localization's
    ``scores`` the ``top_k``; in the order of their support, each scored by its support
    less ``slack_weight`` × its slack (the plain verification score without it)."""
    model, first, again = intel
    views = model.views(build_map(first.descriptors, first.odometry, model, MAPPING)[0], 0)
    assert views.owner.size > 6
    reading = again.descriptors[60]
    plain = LaserSubmapModel(submap=replace(model.submap, top_k=6, slack_weight=0.0,
                                            recent_m=0.0))
    _, verified = plain.view_scores(views, reading)
    support = dict(zip(verified.index.tolist(), verified.support.tolist(), strict=True))
    narrow = replace(plain, submap=replace(plain.submap, top_k=2, loop_top_k=6))
    assert narrow.view_scores(views, reading)[1].index.size == 2
    matched = list(narrow.matches(views, reading))
    assert 2 < len(matched) <= 6
    assert [j for j, _, _ in matched] == [j for j in verified.index if support[j] > 0]
    for j, score, _ in matched:
        assert score == pytest.approx(verified.scores[verified.index.tolist().index(j)])
    slacked = replace(narrow, submap=replace(narrow.submap, slack_weight=0.5))
    for (j, score, pose), (j0, score0, _) in zip(slacked.matches(views, reading), matched,
                                                strict=True):
        slack = match_slack(match_grid(reading.points, model.submap, reading.origins,
                                       reading.owner), views.bank.points[j], pose,
                            model.submap)
        assert j == j0 and 0.0 <= slack <= 1.0
        confidence = max(support[j] - 0.5 * slack, 0.0)
        assert score == pytest.approx(-(1.0 - confidence) / model.submap.match_scale)
        assert score <= score0 + 1e-12


def test_the_recent_scans_add_the_views_they_retrieve_best(intel):
    """With ``recent_m`` > 0 a reading also carries the polar images of its last
    ``recent_m`` metres of scans, and verification takes the ``top_k`` best views by the
    full images and those of the ``recent_top_k`` best by the recent images."""
    model, first, again = intel
    views = model.views(build_map(first.descriptors, first.odometry, model, MAPPING)[0])
    config = model.submap
    assert config.recent_m > 0 and config.recent_top_k >= 1
    off = replace(model, submap=replace(config, recent_m=0.0))
    added = 0
    for reading in again.descriptors[20::15]:
        assert reading.recent.shape == reading.queries.shape
        full, _, _ = retrieve(reading.queries, views.bank, config)
        recent, _, _ = retrieve(reading.recent, views.bank,
                                replace(config, top_k=config.recent_top_k))
        expected = set(full.tolist()) | set(recent.tolist())
        verified = model.view_scores(views, reading)[1].index  # in the order of support
        assert verified.size == len(expected) and set(verified.tolist()) == expected
        added += len(expected) - full.size
        assert sorted(off.view_scores(views, reading)[1].index.tolist()) == sorted(full)
    assert added > 0  # the recent images do retrieve views of their own


def test_the_position_term_by_hand():
    """max(s − ½ |t|² / σ², floor), t the matched view's (dx, dy); σ = 0 leaves s."""
    scores = np.array([-1.0, -2.0, -9.5])
    poses = np.array([[0.3, 0.4, 0.2], [0.0, 0.0, 1.0], [1.0, 1.0, 0.0]])
    model = LaserSubmapModel(position_sigma_m=0.5)
    assert model.floor_score == -10.0
    assert model.placed_scores(scores, poses) == pytest.approx([-1.5, -2.0, -10.0])
    off = LaserSubmapModel(position_sigma_m=0.0)
    assert off.placed_scores(scores, poses) == pytest.approx(scores)
    with pytest.raises(DomainError, match="position_sigma_m"):
        LaserSubmapModel(position_sigma_m=-0.1)


def test_a_node_scores_its_best_view_placed_where_the_match_puts_it(intel):
    """A node's score is the best of its verified views' scores less the position term of
    each match; the nodes the term picks are as near the robot as those without it, or
    nearer (the truth of the map's and the query's readings)."""
    model, first, again = intel
    assert model.position_sigma_m > 0
    topomap, assignment = build_map(first.descriptors, first.odometry, model, MAPPING,
                                    true_poses=first.true_poses)
    views = model.views(topomap)
    off = replace(model, position_sigma_m=0.0)
    xy = [first.true_poses[assignment == node.id, :2] for node in topomap.nodes]
    near = {0.0: [], model.position_sigma_m: []}
    for t in range(0, len(again), 2):
        reading = again.descriptors[t]
        _, verified = off.view_scores(views, reading)
        expected = np.full(len(topomap), model.floor_score)
        np.maximum.at(expected, views.owner[verified.index],
                      model.placed_scores(verified.scores, verified.poses))
        scores = model.scores(views, reading)
        assert scores == pytest.approx(expected)
        assert np.all(scores <= off.scores(views, reading) + 1e-12)
        for m, s in ((off, off.scores(views, reading)), (model, scores)):
            gap = np.hypot(*(xy[int(np.argmax(s))] - again.true_poses[t, :2]).T).min()
            near[m.position_sigma_m].append(gap)
    plain, placed = (np.array(v) for v in near.values())
    assert np.all(placed <= 1.0)
    assert np.sum(placed <= 0.5) >= np.sum(plain <= 0.5)


def test_a_laser_map_survives_its_file(intel, tmp_path):
    model, first, _ = intel
    topomap, _ = build_map(first.descriptors[:80], first.odometry[:80], model, MAPPING,
                           true_poses=first.true_poses[:80])
    path = save_map(topomap.with_meta(place_model="laser-submap", place_options={}),
                    tmp_path / "laser.json")
    loaded = load_map(path)
    assert len(loaded) == len(topomap) and loaded.edges == topomap.edges
    for a, b in zip(loaded.nodes, topomap.nodes, strict=True):
        np.testing.assert_array_equal(a.mean.stored.image, b.mean.stored.image)
        np.testing.assert_allclose(a.mean.stored.points, b.mean.stored.points, atol=0.01)
        assert len(a.members) == len(b.members)
    assert not loaded.nodes[0].mean.can_query  # a map's readings are references only
    with pytest.raises(DomainError, match="cannot be matched as a query"):
        model.scores(model.views(topomap), loaded.nodes[0].mean)
    text = path.read_text().replace('"base64": "', '"base64": "!', 1)
    (tmp_path / "damaged.json").write_text(text)
    with pytest.raises(MapFileError, match=r"nodes\[0\]\.mean\.image: the base64 text"):
        load_map(tmp_path / "damaged.json")
    with pytest.raises(DataError, match="expected"):
        model.from_json({"image": 3}, "here")
