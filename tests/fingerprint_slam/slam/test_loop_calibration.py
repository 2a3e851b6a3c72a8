"""Loop closing's reference score, calibrated on an exploration: the equal-error threshold,
the samples it is taken between, and the mission's use of it."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from bayesprog.errors import DomainError
from fingerprint_slam.place import FingerprintModel
from fingerprint_slam.slam.loop_calibration import (
    calibrate_reference,
    consecutive_scores,
    elsewhere_scores,
    equal_error_threshold,
)
from fingerprint_slam.slam.topomap import MapNode, TopologicalMap
from tests.fingerprint_slam.slam.factories import noisy_copy, random_fingerprint

MODEL = FingerprintModel()


def test_the_threshold_misclassifies_both_samples_equally_often():
    same = np.array([-0.5, -0.6, -0.7, -1.5])
    other = np.array([-2.0, -1.8, -1.6, -0.55])
    # at −0.7: one same-place score under it (−1.5), one elsewhere score over it (−0.55)
    assert equal_error_threshold(same, other) == -0.7
    # apart samples: the lowest same-place score, where neither is misclassified
    assert equal_error_threshold([-0.2, -0.4], [-3.0, -2.0]) == -0.4


def test_the_threshold_moves_with_the_scores():
    rng = np.random.default_rng(0)
    same, other = rng.normal(-1.0, 0.3, 400), rng.normal(-2.0, 0.3, 300)
    r = equal_error_threshold(same, other)
    assert equal_error_threshold(same + 0.25, other + 0.25) == pytest.approx(r + 0.25)
    # two normals of one spread: the threshold lies halfway between their means
    assert r == pytest.approx(-1.5, abs=0.08)
    missed, accepted = np.mean(same < r), np.mean(other >= r)
    assert abs(missed - accepted) <= 1.0 / 300


@pytest.mark.parametrize(("same", "other", "match"), [
    ([], [-1.0], "both kinds"), ([-1.0], [], "both kinds"), ([np.nan], [-1.0], "finite")])
def test_bad_samples_are_refused(same, other, match):
    with pytest.raises(DomainError, match=match):
        equal_error_threshold(same, other)


def test_consecutive_scores_are_each_reading_against_the_one_before():
    rng = np.random.default_rng(1)
    base = random_fingerprint(rng)
    readings = [base, base, noisy_copy(base, rng), random_fingerprint(rng)]
    scores = consecutive_scores(readings, MODEL)
    assert scores.shape == (3,) and scores[0] == pytest.approx(0.0)  # GA* 0: log 1
    for t in range(1, 4):
        node = MapNode(0, readings[t - 1], (readings[t - 1],))
        views = MODEL.views(TopologicalMap((node,), (), "one"), 0)
        assert scores[t - 1] == pytest.approx(float(MODEL.scores(views, readings[t])[0]))


def test_a_node_elsewhere_is_near_in_travel_and_apart_in_odometry():
    # a robot on a line, 1 m per reading; nodes 10, 20, 30 hold readings (0, 1), (2, 3), (4,)
    xy = np.column_stack([np.arange(5.0), np.zeros(5), np.zeros(5)])
    travelled = np.arange(5.0)
    assignment = np.array([10, 10, 20, 20, 30])
    scores = -np.arange(15.0).reshape(5, 3) / 10
    best = elsewhere_scores(scores, assignment, [10, 20, 30], xy, travelled, window_m=2.0,
                            apart_m=1.5)
    brute = []
    for t in range(5):
        near = [i for i in range(5) if abs(travelled[i] - travelled[t]) <= 2.0]
        close = {assignment[i] for i in near if abs(xy[i, 0] - xy[t, 0]) <= 1.5}
        nodes = sorted({assignment[i] for i in near} - close)
        if nodes:
            brute.append(max(scores[t, [10, 20, 30].index(n)] for n in nodes))
    np.testing.assert_allclose(best, brute)
    assert best[0] == scores[0, 1]  # reading 0: node 20 (2 m away) is elsewhere
    with pytest.raises(DomainError, match="readings"):
        elsewhere_scores(scores[:4], assignment, [10, 20, 30], xy, travelled, 2.0, 1.5)


def test_without_a_node_elsewhere_the_reference_is_the_models():
    rng = np.random.default_rng(2)
    readings = [random_fingerprint(rng) for _ in range(3)]
    xy = np.zeros((3, 3))
    r = calibrate_reference(readings, xy, np.zeros(3), MODEL, np.zeros((3, 1)),
                            np.zeros(3, int), [0])
    assert r == MODEL.reference_score


def test_the_reference_separates_revisits_from_other_places():
    # places of 4 readings each, 1 m apart; a reading of a place is a noisy copy of it
    rng = np.random.default_rng(3)
    places = [random_fingerprint(rng, 12, 16) for _ in range(6)]
    readings = [noisy_copy(places[k], rng) for k in range(6) for _ in range(4)]
    assignment = np.repeat(np.arange(6), 4)
    xy = np.column_stack([np.arange(24.0), np.zeros(24), np.zeros(24)])
    nodes = tuple(MapNode(k, places[k], ()) for k in range(6))
    views = MODEL.views(TopologicalMap(nodes, (), "line"), 0)
    scores = np.stack([MODEL.scores(views, d) for d in readings])
    r = calibrate_reference(readings, xy, xy[:, 0], MODEL, scores, assignment, range(6),
                            window_m=30.0, apart_m=3.0)
    same = consecutive_scores(readings, MODEL)[np.diff(assignment) == 0]
    other = elsewhere_scores(scores, assignment, range(6), xy, xy[:, 0], 30.0, 3.0)
    assert np.mean(same >= r) >= 0.8 and np.mean(other < r) >= 0.8
    assert r <= 0.0


def test_the_mission_calibrates_the_reference_unless_told_not_to():
    from fingerprint_slam.mission import MissionConfig, calibrate
    from fingerprint_slam.mission.config import CalibrationConfig
    from fingerprint_slam.sim.drive import Drive

    rng = np.random.default_rng(4)
    places = [random_fingerprint(rng, 12, 16) for _ in range(5)]
    readings = tuple(noisy_copy(places[k], rng) for k in range(5) for _ in range(12))
    n = len(readings)
    x = 0.15 * np.arange(n)
    poses = np.column_stack([x, np.zeros(n), np.zeros(n)])
    explored = Drive(poses, poses, ("a",) * n, readings)
    config = MissionConfig(quick=True)
    reference = calibrate(explored, MODEL, config)[2]
    assert reference is not None and reference <= 0.0 and reference != MODEL.reference_score
    fixed = replace(config, calibration=CalibrationConfig(reference=False),
                    slam=replace(config.slam,
                                 loops=replace(config.slam.loops, reference_score=-0.5)))
    assert calibrate(explored, MODEL, fixed)[2] == -0.5
