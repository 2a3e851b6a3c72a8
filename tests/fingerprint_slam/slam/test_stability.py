"""Feature-stability memory (paper 004): correspondences, votes, long-term memory."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from bayesprog.errors import DomainError
from fingerprint_slam.cost import CostModel
from fingerprint_slam.fingerprint import Feature, Fingerprint
from fingerprint_slam.place.stability import (
    LTM_THRESHOLD,
    correspondence,
    long_term_fingerprint,
    long_term_map,
    vote,
)
from fingerprint_slam.slam.topomap import MapNode, TopologicalMap
from tests.fingerprint_slam.slam.factories import random_fingerprint

PLAIN = CostModel.plain()
MEAN = Fingerprint((Feature("c", -2.5, 0.9, "laser"), Feature("v", -1.0, 0.8, "camera"),
                    Feature("A", 0.3, 0.7, "camera"), Feature("n", 1.6, 0.9, "none")))


def test_correspondence_finds_reobserved_unseen_and_new_features():
    # the robot turned by 0.7 rad; the red patch is hidden and a yellow one appeared
    seen = Fingerprint((Feature("c", -2.5, 0.9, "laser"), Feature("v", -1.0, 0.8, "camera"),
                        Feature("C", 0.9, 0.8, "camera"),
                        Feature("n", 1.6, 0.9, "none"))).rotate(-0.7)
    found = correspondence(MEAN, seen, PLAIN)
    matched = {MEAN.features[k].symbol: seen.features[j].symbol for k, j in found.pairs}
    assert matched == {"c": "c", "v": "v", "n": "n"}
    assert [MEAN.features[k].symbol for k in found.unseen] == ["A"]
    assert [seen.features[j].symbol for j in found.new] == ["C"]
    assert found.offset == pytest.approx(0.7, abs=1e-9)
    assert found.cost == pytest.approx(1.0)  # one substitution A -> C


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10_000), turn=st.floats(-math.pi, math.pi))
def test_a_turned_copy_reobserves_every_feature_at_the_turn(seed, turn):
    fp = random_fingerprint(np.random.default_rng(seed))
    found = correspondence(fp, fp.rotate(turn), CostModel.with_uncertainty())
    assert len(found.pairs) == len(fp) and not found.unseen and not found.new
    assert math.cos(found.offset - (-turn)) == pytest.approx(1.0, abs=1e-9)


def test_votes_make_the_stability_histogram():
    node = MapNode(0, MEAN, (MEAN,), (1, 1, 1, 1), 1)
    hidden = Fingerprint(tuple(f for f in MEAN.features if f.symbol != "A"))
    for view in (MEAN, hidden, hidden, MEAN):
        node = vote(node, correspondence(node.mean, view, PLAIN))
    assert node.views == 5 and node.counts == (5, 5, 3, 5)
    np.testing.assert_allclose(node.stability, [1, 1, 0.6, 1])
    # at 0.6 the patch is still long-term memory; one more miss makes it short-term
    assert str(long_term_fingerprint(node)) == "cvAn"
    node = vote(node, correspondence(node.mean, hidden, PLAIN))
    assert str(long_term_fingerprint(node)) == "cvn" and LTM_THRESHOLD == 0.6


def test_long_term_map_keeps_structure_and_the_most_stable_feature():
    weak = MapNode(1, MEAN, (MEAN,), (1, 0, 2, 0), 10)
    strong = MapNode(2, MEAN, (MEAN,), (9, 9, 1, 8), 10)
    ltm = long_term_map(TopologicalMap((weak, strong)))
    assert [str(n.mean) for n in ltm.nodes] == ["A", "cvn"]
    assert ltm.nodes[1].counts == (9, 9, 8) and ltm.meta["ltm_threshold"] == 0.6
    with pytest.raises(DomainError, match="threshold"):
        long_term_fingerprint(weak, 1.5)
