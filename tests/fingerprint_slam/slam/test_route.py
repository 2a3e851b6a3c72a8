"""Route-consistency localization (paper 003): categories, edge weights, routes, AEL."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fingerprint_slam.fingerprint import Feature, Fingerprint
from fingerprint_slam.place import FingerprintModel
from fingerprint_slam.place.fingerprint_model import place_category
from fingerprint_slam.slam.mapping import MappingConfig
from fingerprint_slam.slam.route import (
    RouteConfig,
    ael,
    edge_weights,
    map_moves,
    route_localize,
)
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
    w = edge_weights(moves, match, ("corridor", "corridor"), cats, 1.6, 0.0, config)
    # 0 -> 1 (a 2 m edge): both categories? from agrees, to differs: K1
    expected = 0.5 * (0.7 * math.exp(-0.5 * abs(1.6 - 2.0)) + math.sqrt(0.5 * 0.4))
    assert w[0, 1] == pytest.approx(expected)
    # staying on node 2: a move of length 0, both categories agree
    assert w[2, 2] == pytest.approx(0.5 * (math.exp(-0.5 * 1.6) + math.sqrt(0.1 * 0.3)))
    assert w[0, 2] == 0.0  # not adjacent
    turned = edge_weights(moves, match, ("corridor", "corridor"), cats, 1.6, math.pi / 2, config)
    assert turned[0, 1] == 0.0  # the encoders say the robot turned, the map edge is straight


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
