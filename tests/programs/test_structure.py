"""The Fig. 5.7 program against a direct computation, its incremental learning, and the
one-line swap of its sensor model for a histogram."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import norm

import bayesprog as bp
from fingerprint_slam.vocabulary import DOORS, STRUCTURES
from programs.structure import bin_ranges, observation_names, structure


def _training(rng, states, per_state=25, n=8):
    """Maximum ranges (metres) per sector: a state-specific profile plus noise."""
    profiles = rng.uniform(1.0, 8.0, (len(states), n))
    labels = np.repeat(np.arange(len(states)), per_state)
    ranges = profiles[labels] + rng.normal(0.0, 0.3, (len(labels), n))
    return labels, ranges


def _columns(states, labels, ranges):
    data = {"State": [states[i] for i in labels]}
    data.update({name: ranges[:, j] for j, name in enumerate(observation_names(ranges.shape[1]))})
    return data


def test_posterior_equals_brute_force_with_eq_5_23_5_24() -> None:
    rng = np.random.default_rng(0)
    labels, ranges = _training(rng, STRUCTURES)
    program = structure(STRUCTURES).identify(_columns(STRUCTURES, labels, ranges))
    question = program.ask("State", known=observation_names())
    # eq. 5.23–5.24: μ = Σ O / n, σ² = Σ O² / n − μ²
    mu = np.stack([ranges[labels == s].mean(axis=0) for s in range(len(STRUCTURES))])
    sd = np.sqrt(np.stack([(ranges[labels == s] ** 2).mean(axis=0) for s in
                           range(len(STRUCTURES))]) - mu**2)
    for row in (0, 30, 170):
        obs = ranges[row] + 0.2
        d = question({name: obs[j] for j, name in enumerate(observation_names())})
        log_post = norm.logpdf(obs[None, :], mu, sd).sum(axis=1)
        expected = np.exp(log_post - log_post.max())
        np.testing.assert_allclose(d.probs, expected / expected.sum(), rtol=1e-7, atol=1e-12)


def test_incremental_update_equals_learning_on_everything() -> None:
    rng = np.random.default_rng(1)
    labels, ranges = _training(rng, DOORS, per_state=20)
    half = len(labels) // 2
    order = rng.permutation(len(labels))
    first, second = order[:half], order[half:]
    learned_once = structure(DOORS).identify(_columns(DOORS, labels, ranges))
    learned_twice = structure(DOORS).identify(
        _columns(DOORS, labels[first], ranges[first])
    ).update(_columns(DOORS, labels[second], ranges[second]))
    obs = {name: ranges[3, j] for j, name in enumerate(observation_names())}
    a = learned_once.ask("State", known=observation_names())(obs).probs
    b = learned_twice.ask("State", known=observation_names())(obs).probs
    np.testing.assert_allclose(a, b, rtol=1e-9)


def test_gaussian_swapped_for_a_learned_histogram_still_answers() -> None:
    rng = np.random.default_rng(2)
    labels, ranges = _training(rng, STRUCTURES)
    edges = np.arange(0.5, 8.5, 0.5)
    histogram = structure(STRUCTURES, sensor_model=bp.Table(alpha=1.0), range_bins=edges)
    binned = bin_ranges(ranges, edges)
    program = histogram.identify(_columns(STRUCTURES, labels, binned))
    question = program.ask("State", known=observation_names())
    right = 0
    for row in range(0, len(labels), 5):
        d = question({name: int(binned[row, j]) for j, name in enumerate(observation_names())})
        assert d.probs.sum() == pytest.approx(1.0)
        right += d.argmax() == STRUCTURES[labels[row]]
    assert right / len(range(0, len(labels), 5)) > 0.9


def test_decomposition_reads_like_fig_5_7() -> None:
    text = structure(DOORS, n=3).decomposition_string()
    assert text == "P(State O1 O2 O3) = P(State) P(O1 | State) P(O2 | State) P(O3 | State)"
