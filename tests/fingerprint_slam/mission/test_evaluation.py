"""Strict and lenient scores of a localization drive, and where the strict errors lie."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import norm

from bayesprog.errors import DomainError
from fingerprint_slam.mission.evaluation import (
    node_regions,
    path_scores,
    place_model_local,
    score_loops,
    strict_ceiling,
    strict_error_causes,
    truth_sets,
)
from fingerprint_slam.slam.loop_state import MAPPING, TRACKING, LoopEvent, SlamResult
from tests.fingerprint_slam.slam.factories import chain_map


class _Drive:
    def __init__(self, xy):
        self.true_poses = np.column_stack([xy, np.zeros(len(xy))])


def _record():
    """A drive along the x axis over a chain of 3 nodes (0 on x < 1.5, 1 on 1.5–3.5,
    2 beyond), the belief one step late at each boundary and once far off."""
    topomap = chain_map(np.random.default_rng(6), n=3)
    member_xy = np.array([[x, 0.0] for x in (0.0, 1.0, 2.0, 3.0, 4.0, 5.0)])
    member_node = np.array([0, 0, 1, 1, 2, 2])
    xy = np.array([[x, 0.1] for x in np.arange(0.0, 5.01, 0.25)])
    truth = node_regions(topomap, member_xy, member_node, xy)
    best = truth.copy()
    for t in range(1, len(truth)):
        if truth[t] != truth[t - 1]:
            best[t] = truth[t - 1]  # one step late
    best[2] = 2  # at x = 0.5, the far node
    # the place model as a metric oracle: minus the distance to the node's nearest reading
    gap = np.hypot(*(xy[:, None, :] - member_xy[None, :, :]).transpose(2, 0, 1))
    scores = -np.stack([gap[:, member_node == k].min(axis=1) for k in range(3)], axis=1)
    rec = {"best": best, "truth": truth, "ga_best": truth.copy(), "scores": scores,
           "entropy": np.zeros(len(truth)), "updates": 0, "drive": _Drive(xy),
           "places": truth_sets(topomap, member_xy, member_node, xy, 0.75)}
    return topomap, member_xy, member_node, rec


def test_the_truth_is_the_region_of_the_nearest_mapping_reading():
    rec = _record()[3]
    assert rec["truth"].tolist() == [0] * 7 + [1] * 8 + [2] * 6  # boundaries at 1.5, 3.5 m


def test_strict_success_counts_the_true_node_only_and_lenient_more():
    rec = _record()[3]
    score = path_scores(rec, (), confident=1.0, recovery=5)
    assert score["counted"] == 21
    assert score["correct"] == 21 - 3  # two late steps, one far off
    assert score["correct_lenient"] == 21 - 1  # the late steps lie within 0.75 m
    assert score["ga_correct"] == score["ga_correct_lenient"] == 21
    # a kidnapping is recovered strictly only when the true node is found
    rec["best"][10:15] = 0
    score = path_scores(rec, (10,), confident=1.0, recovery=5)
    assert score["recovered"] == [False] and score["counted"] == 16


def test_strict_errors_are_sorted_by_cause():
    topomap, member_xy, member_node, rec = _record()
    counted = np.ones(len(rec["best"]), dtype=bool)
    causes = strict_error_causes(rec, topomap, member_xy, member_node, counted)
    assert causes["errors"] == 3
    assert causes["lag"] == 2 and causes["early"] == 0
    assert causes["neighbour"] == 2 and causes["lenient"] == 2
    # the late steps are the first of their node's run, the far one 2 steps into node 0's
    assert causes["since_boundary"] == [2, 0, 1, 0]
    margins = sorted(causes["margin_m"])
    assert margins[1] < 0.55  # a step (0.25 m) across a boundary midway between readings
    assert margins[2] > 2.9  # the far node
    # no mapping travel: no pass told apart; in one pass: none; node 0's readings taken
    # on a later pass (20 m of travel on): the late step into node 1 names a node that
    # holds the place from another pass, the far error is not within 0.5 m
    assert causes["two_passes"] == 0
    one_pass = strict_error_causes(rec, topomap, member_xy, member_node, counted,
                                   member_xy[:, 0])
    assert one_pass["two_passes"] == 0
    later = strict_error_causes(rec, topomap, member_xy, member_node, counted,
                                np.array([20.0, 21.0, 2.0, 3.0, 4.0, 5.0]))
    assert later["two_passes"] == 1


def test_the_place_model_local_resolution_counts_the_true_node_above_its_neighbours():
    topomap, member_xy, member_node, rec = _record()
    counted = np.ones(len(rec["best"]), dtype=bool)
    # above its neighbours everywhere but on the two boundaries (x = 1.5 and 3.5 m: a tie)
    assert place_model_local(rec["scores"], rec["truth"], topomap, counted) == 21 - 2
    rec["scores"][10] = np.nan  # a step without a reading is not right
    counted[:3] = False
    assert place_model_local(rec["scores"], rec["truth"], topomap, counted) == 18 - 2 - 1
    # a node neighbour that scores above the true node takes the step
    rec["scores"][12, 2] = 0.5
    assert strict_error_causes(rec, topomap, member_xy, member_node,
                               counted)["place_model_local"] == 18 - 2 - 2


def _revisit(assigned: int, events=(), mode: int = TRACKING):
    """Nine readings 1 m apart on the x axis in nodes 0, 1, 2 (three each), then three
    more back over the first three (the episode (9, 12)), assigned to ``assigned``."""
    xy = np.array([[float(x), 0.0] for x in [*range(9), 0, 1, 2]])
    assignment = np.array([0, 0, 0, 1, 1, 1, 2, 2, 2, assigned, assigned, assigned])
    modes = np.array([MAPPING] * 9 + [mode] * 3)
    result = SlamResult(chain_map(np.random.default_rng(0), n=3), assignment, tuple(events),
                        modes, np.zeros(12), np.zeros(12))
    return score_loops(result, _Drive(xy), [(9, 12)])


def test_a_revisit_is_detected_by_a_loop_closed_during_it_or_followed_on_the_map():
    assert _revisit(0, [LoopEvent(10, 9, (), 0)])["detected_by"] == ["closed"]
    # a loop closed before the episode, the robot then on the old nodes all through it
    followed = _revisit(0, [LoopEvent(8, 7, (), 0)])
    assert followed["detected_by"] == ["followed"] and followed["detected"] == [True]
    # followed on the wrong nodes (node 1's readings lie 3 m away), or mapped anew
    assert _revisit(1, [LoopEvent(8, 7, (), 1)])["detected"] == [False]
    assert _revisit(0, mode=MAPPING)["detected"] == [False]
    # a false merge during the episode detects nothing
    false = _revisit(2, [LoopEvent(10, 9, (), 2)], mode=MAPPING)
    assert false["detected"] == [False] and false["false"] == [{"step": 10, "into": 2}]


def test_the_strict_ceiling_is_the_chance_that_an_error_of_sigma_stays_in_the_region():
    # collinear readings: node regions are strips with boundaries at x = 1.5 and 3.5 m, so
    # a position at x keeps its region with probability Phi(gap to the boundaries / sigma)
    topomap, member_xy, member_node, _ = _record()
    xy = np.array([[0.4, 0.1], [1.4, 0.1], [2.5, -0.2], [3.45, 0.0]])
    sigma = 0.1
    low, high = np.array([-np.inf, -np.inf, 1.5, 1.5]), np.array([1.5, 1.5, 3.5, 3.5])
    keep = norm.cdf((high - xy[:, 0]) / sigma) - norm.cdf((low - xy[:, 0]) / sigma)
    got = strict_ceiling(topomap, member_xy, member_node, xy, [0.0, sigma],
                         np.random.default_rng(0), repeats=4000)
    assert got[0] == 1.0
    assert got[1] == pytest.approx(keep.mean(), abs=0.01)
    assert strict_ceiling(topomap, member_xy, member_node, np.zeros((0, 2)), [0.1],
                          np.random.default_rng(0)) == [1.0]
    with pytest.raises(DomainError, match="sigma"):
        strict_ceiling(topomap, member_xy, member_node, xy, [-0.1], np.random.default_rng(0))
