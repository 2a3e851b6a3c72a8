"""The fingerprint place model: its score, node views, the map update's feature rules, β."""

from __future__ import annotations

import numpy as np
import pytest

from bayesprog.errors import DomainError
from fingerprint_slam.alignment import best_rotation
from fingerprint_slam.cost import CostModel
from fingerprint_slam.fingerprint import Feature, Fingerprint
from fingerprint_slam.likelihood import log_match, match_probability
from fingerprint_slam.place import FingerprintModel, PlaceModel, calibrate_sharpness
from fingerprint_slam.place.fingerprint_model import NodeViews, node_views, update_node
from fingerprint_slam.slam.topomap import MapNode
from tests.fingerprint_slam.slam.factories import chain_map, noisy_copy

MODEL = FingerprintModel()
COST = MODEL.cost_model


def test_the_model_is_a_place_model_and_its_score_is_the_thesis_likelihood():
    assert isinstance(MODEL, PlaceModel)
    topomap = chain_map(np.random.default_rng(0), n=4, members=3)
    observed = noisy_copy(topomap.nodes[2].mean, np.random.default_rng(1))
    views = MODEL.views(topomap, 0)
    costs = best_rotation(observed, list(topomap.means), COST)[0]
    np.testing.assert_allclose(MODEL.scores(views, observed), -np.log1p(costs), rtol=1e-12)
    np.testing.assert_allclose(np.exp(MODEL.scores(views, observed)), 1 / (1 + costs))
    assert log_match(0.0) == 0.0 and match_probability(1.0) == 0.5
    d = MODEL.dissimilarity(observed, [topomap.nodes[2].mean, topomap.nodes[0].mean])
    assert d == pytest.approx(1 - 1 / (1 + min(costs[2], costs[0])))


def test_calibrated_sharpness_maximises_the_log_score():
    rng = np.random.default_rng(0)
    truth = rng.integers(0, 6, 300)
    costs = rng.uniform(2.0, 6.0, (300, 6))
    costs[np.arange(300), truth] = rng.uniform(0.0, 3.0, 300)
    beta = calibrate_sharpness(log_match(costs), truth)

    def score(b):
        log_os = -b * np.log1p(costs)
        log_os -= log_os.max(axis=1, keepdims=True)
        return np.mean(log_os[np.arange(300), truth] - np.log(np.exp(log_os).sum(axis=1)))

    grid = np.linspace(0.1, 50, 50_000)
    best = grid[np.argmax([score(b) for b in grid])]
    assert beta == pytest.approx(best, abs=2e-3)
    with pytest.raises(DomainError, match="finite"):
        calibrate_sharpness(np.full((2, 2), np.nan), np.zeros(2, int))


def _node(features, views=3):
    fp = Fingerprint(tuple(features))
    return MapNode(0, fp, (fp,), (views,) * len(fp), views)


def test_update_node_applies_the_rules_of_paper_001():
    node = _node([Feature("c", -2.0, 0.9, "laser"), Feature("v", 0.0, 0.8, "camera"),
                  Feature("E", 2.0, 0.22, "camera")])
    seen = Fingerprint((Feature("c", -2.0, 0.7, "laser"), Feature("A", 1.0, 0.9, "camera")))
    model = FingerprintModel(laser_weight=0.6, camera_weight=0.3, decay=0.05, delete_below=0.2)
    new = update_node(node, seen, CostModel.plain(), model)
    kinds = {f.symbol: f for f in new.mean.features}
    # re-observed laser corner: averaged with weight 0.6; its vote counted
    assert kinds["c"].uncertainty == pytest.approx(0.4 * 0.9 + 0.6 * 0.7)
    # the expected edge was not seen: it loses the decay
    assert kinds["v"].uncertainty == pytest.approx(0.75)
    # the new colour enters as averaged with an absent feature; E fell under 0.2: deleted
    assert kinds["A"].uncertainty == pytest.approx(0.3 * 0.9)
    assert "E" not in kinds and str(new.mean) == "cvA"
    assert new.views == 4 and new.counts == (4, 3, 1)
    assert node.views == 3  # the old node is untouched


def test_a_reading_far_from_the_node_does_not_update_it():
    topomap = chain_map(np.random.default_rng(2), n=2)
    far = topomap.nodes[1].mean
    assert FingerprintModel(max_cost=0.0).update(topomap.nodes[0], far) is None
    assert FingerprintModel(max_cost=1e9).update(topomap.nodes[0], far) is not None


def test_node_costs_are_the_best_over_the_mean_and_the_exemplars():
    rng = np.random.default_rng(11)
    topomap = chain_map(rng, n=4, members=6)
    observed = noisy_copy(topomap.nodes[1].members[4], rng)
    for exemplars in (0, 2, 6, 20):
        views = NodeViews.of(topomap, COST, exemplars)
        fps, owner = node_views(topomap, exemplars)
        expected = []
        for k, node in enumerate(topomap.nodes):
            picked = [f for f, o in zip(fps, owner, strict=True) if o == k]
            assert len(picked) == min(exemplars, len(node.members))
            assert all(any(f is m for m in node.members) for f in picked)
            expected.append(best_rotation(observed, [node.mean, *picked], COST)[0].min())
        np.testing.assert_allclose(views.costs(observed, COST), expected, rtol=1e-12)
        np.testing.assert_allclose(MODEL.scores(MODEL.views(topomap, exemplars), observed),
                                   -np.log1p(expected), rtol=1e-12)


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"exemplars": -1}, "exemplars"), ({"sharpness": 0.0}, "sharpness"),
    ({"cost": "nope"}, "cost"), ({"decay": 2.0}, "decay"), ({"max_views": 0}, "max_views")])
def test_bad_options_are_refused(kwargs, message):
    with pytest.raises(DomainError, match=message):
        FingerprintModel(**kwargs)


def test_exemplars_shrink_on_large_maps():
    model = FingerprintModel(exemplars=8, max_views=5000)
    assert model.exemplars_for(50) == 8 and model.exemplars_for(1000) == 4
