"""The real-log figures against values computed by hand on tiny synthetic logs."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from fingerprint_slam.mission.log_metrics import (
    false_merges,
    heading_difference,
    localizable,
    loop_closure_curve,
    node_is_right,
    recall_at_precision,
    success_after_convergence,
    true_matches,
)


def test_localizable_needs_a_mapped_reading_near_and_facing_the_same_way():
    mapped = np.array([[0.0, 0.0, 0.0], [5.0, 0.0, math.pi]])
    queries = np.array([[0.5, 0.5, 0.3],      # 0.71 m, 17°: localizable
                        [0.5, 0.0, math.pi],  # near, but driven the other way
                        [5.0, 0.9, 3.0],      # 0.9 m, 8°
                        [2.5, 0.0, 0.0]])     # 2.5 m from both
    assert localizable(queries, mapped, 1.0, math.radians(45)).tolist() == [
        True, False, True, False]
    assert heading_difference(math.pi - 0.1, -math.pi + 0.1) == pytest.approx(0.2)


def test_a_node_is_right_when_one_of_its_readings_is_within_the_radius():
    members = [np.array([[0.0, 0.0], [1.0, 0.0]]), np.array([[10.0, 0.0]])]
    truth = np.array([[1.8, 0.0], [1.8, 0.0], [9.5, 0.5]])
    assert node_is_right(np.array([0, 1, 1]), members, truth, 1.0).tolist() == [
        True, False, True]


def test_success_counts_the_localizable_steps_after_convergence():
    right = np.array([False, False, True, True, False, True])
    counted = np.array([True, True, True, False, True, True])
    entropy = np.array([3.0, 2.0, 0.5, 0.4, 0.3, 0.2])
    # converged at step 2; counted after: steps 2, 4, 5 → 2 right of 3
    assert success_after_convergence(right, counted, entropy, 1.0) == (pytest.approx(2 / 3), 2)
    share, start = success_after_convergence(right, counted, np.full(6, 9.0), 1.0)
    assert share is None and start == 6


def test_true_matches_are_earlier_readings_beyond_the_gap():
    # a 12 m line driven out and back: travel 0..24 m
    x = np.r_[np.arange(0.0, 12.0, 1.0), np.arange(12.0, 0.0, -1.0)]
    heading = np.r_[np.zeros(12), np.full(12, math.pi)]
    poses = np.column_stack([x, np.zeros_like(x), heading])
    travelled = np.arange(24.0)
    outwards = np.column_stack([x, np.zeros_like(x), np.zeros_like(x)])
    assert all(m.size == 0 for m in true_matches(poses, travelled, 10.0))  # other way round
    matches = true_matches(outwards, travelled, 10.0, 0.5)
    # reading 20 (x = 4) sees reading 4 (travel 4 < 20 − 10); reading 13 (x = 11) sees none
    assert matches[20].tolist() == [4] and matches[13].size == 0


def test_precision_recall_over_the_threshold():
    score = np.array([0.9, 0.8, 0.7, 0.6, -np.inf])
    correct = np.array([True, True, False, True, False])
    has_true = np.array([True, True, True, True, True])
    thresholds, precision, recall = loop_closure_curve(score, correct, has_true)
    assert thresholds.tolist() == [0.9, 0.8, 0.7, 0.6]
    np.testing.assert_allclose(precision, [1, 1, 2 / 3, 3 / 4])
    np.testing.assert_allclose(recall, [0.2, 0.4, 0.4, 0.6])
    assert recall_at_precision(precision, recall, 0.99) == pytest.approx(0.4)
    assert recall_at_precision(precision, recall, 0.7) == pytest.approx(0.6)
    # tied scores are one threshold
    t, p, r = loop_closure_curve(np.array([0.5, 0.5]), np.array([True, False]),
                                 np.array([True, True]))
    assert t.tolist() == [0.5] and p.tolist() == [0.5] and r.tolist() == [0.5]


def test_a_merge_of_readings_far_apart_is_false():
    true_xy = np.array([[0, 0], [1, 0], [2, 0], [30, 0], [0.5, 0], [1.5, 0]], float)
    assignment = np.array([0, 0, 1, 2, 0, 0])
    good = SimpleNamespace(step=5, start=4, into=0)
    bad = SimpleNamespace(step=3, start=3, into=1)  # the robot at x = 30, node 1 at x = 2
    found = false_merges([good, bad], assignment, true_xy, 2.0)
    assert [f["step"] for f in found] == [3] and found[0]["metres"] == pytest.approx(28.0)
