"""The cost model: Fig. 4.9 costs, hue distances, uncertainty and sensor weights."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from bayesprog.errors import DomainError
from fingerprint_slam import CostModel, Feature, Fingerprint
from fingerprint_slam.cost import SYMBOL_INDEX
from fingerprint_slam.fingerprint import SYMBOLS


def sub(model: CostModel, x: str, y: str) -> float:
    return model.matrix()[SYMBOL_INDEX[x], SYMBOL_INDEX[y]]


def test_plain_model_is_fig_4_9():
    model = CostModel.plain(gap=0.6, mismatch=1.0)
    m = model.matrix()
    assert m.shape == (20, 20)
    np.testing.assert_array_equal(m, 1.0 - np.eye(20))
    np.testing.assert_array_equal(model.occlusion_costs(), np.full(20, 0.6))
    assert not model.uncertainty
    assert model.symmetric


def test_hue_aware_costs_follow_the_circular_hue_distance():
    model = CostModel.hue_aware()
    assert sub(model, "A", "B") == 0.125  # red / orange: one step of 22.5°
    assert sub(model, "A", "K") == 0.75  # red / dark blue: six steps
    assert sub(model, "A", "I") == 1.0  # opposite hues: the full mismatch
    assert sub(model, "A", "P") == 0.125  # across the wrap of the hue circle
    assert sub(model, "A", "B") < sub(model, "A", "K")
    assert sub(model, "f", "c") == sub(model, "f", "v") == 0.5
    assert sub(model, "f", "c") < sub(model, "f", "A") == 1.0
    assert sub(model, "c", "v") == sub(model, "n", "c") == sub(model, "A", "v") == 1.0
    assert model.symmetric


@pytest.mark.parametrize("model", [CostModel.plain(), CostModel.hue_aware()])
def test_symbol_costs_are_a_metric_on_the_alphabet_with_epsilon(model):
    # a metric cost on A ∪ {ε} makes GA a metric on strings (checked in the alignment tests)
    m, g = model.matrix(), model.occlusion_costs()
    n = len(SYMBOLS)
    d = np.zeros((n + 1, n + 1))
    d[:n, :n], d[:n, n], d[n, :n] = m, g, g
    for i, j, k in itertools.product(range(n + 1), repeat=3):
        assert d[i, k] <= d[i, j] + d[j, k] + 1e-12


def _information(u: float) -> float:
    return math.log(1 - min(u, 0.99)) / math.log(0.01)


def test_uncertainty_weights_occlusions_not_substitutions():
    model = CostModel.with_uncertainty(laser=1.0, camera=0.8)
    corner = Feature("c", 0.0, 1.0, "laser")
    doubtful_corner = Feature("c", 0.0, 0.7, "laser")
    edge = Feature("v", 0.0, 1.0, "camera")
    red = Feature("A", 0.0, 0.9, "camera")
    orange = Feature("B", 0.0, 0.5, "camera")
    # a missing certain feature costs more than a missing doubtful one
    assert model.occlusion_cost(corner) == pytest.approx(0.6)
    assert model.occlusion_cost(doubtful_corner) == pytest.approx(0.6 * _information(0.7))
    assert model.occlusion_cost(doubtful_corner) < model.occlusion_cost(corner)
    # laser features weigh more than camera ones
    assert model.occlusion_cost(edge) == pytest.approx(0.48)
    assert model.occlusion_cost(edge) < model.occlusion_cost(corner)
    # substitution: M[x, y], not discounted by the certainties
    assert model.substitution_cost(corner, edge) == pytest.approx(1.0)
    assert model.substitution_cost(red, orange) == pytest.approx(0.125)
    assert model.substitution_cost(red, red) == 0.0


def test_plain_model_ignores_uncertainty():
    model = CostModel.plain()
    doubtful = Feature("v", 0.0, 0.61, "camera")
    assert model.weight(doubtful) == 1.0
    assert model.occlusion_cost(doubtful) == 0.6


def test_encode_gives_the_per_position_cost_arrays():
    model = CostModel.with_uncertainty()
    fp = Fingerprint.from_string("cvA", uncertainties=[0.9, 0.7, 1.0])
    enc = model.encode(fp)
    np.testing.assert_array_equal(enc.codes, [SYMBOL_INDEX[s] for s in "cvA"])
    np.testing.assert_allclose(enc.weight, [1.0, 1.0, 1.0])
    expected = [_information(0.9), 0.8 * _information(0.7), 0.8 * _information(1.0)]
    np.testing.assert_allclose(enc.gap, 0.6 * np.array(expected))
    assert int(enc.length) == 3
    padded = enc.padded(5)
    assert padded.codes.shape == (5,) and int(padded.length) == 3
    with pytest.raises(DomainError, match="pad"):
        enc.padded(2)


def test_cost_model_is_a_hashable_frozen_spec():
    assert hash(CostModel.plain()) == hash(CostModel.plain())
    assert CostModel.plain() != CostModel.plain(gap=0.5)


def test_cost_model_validation_names_the_field():
    plain = CostModel.plain()
    rows = [list(r) for r in plain.substitution]
    rows[SYMBOL_INDEX["c"]][SYMBOL_INDEX["A"]] = -1.0
    with pytest.raises(DomainError, match=r"substitution\['c'\]\['A'\]"):
        CostModel(tuple(map(tuple, rows)), plain.occlusion)
    with pytest.raises(DomainError, match="20×20"):
        CostModel(plain.substitution[:3], plain.occlusion)
    with pytest.raises(DomainError, match=r"occlusion\['v'\]"):
        CostModel(plain.substitution, (float("nan"), *plain.occlusion[1:]))
    with pytest.raises(DomainError, match="sensor_weights"):
        CostModel(plain.substitution, plain.occlusion, True, (("laser", 1.0),))
    with pytest.raises(DomainError, match=r"sensor_weights\['camera'\]"):
        CostModel.with_uncertainty(camera=1.5)
    with pytest.raises(DomainError, match="not a Fingerprint"):
        plain.encode("cvA")
