"""P(Fp | loc) = 1 / (GA + 1) (Fig. 4.14) as an engine term, and the map-building match."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from Bio import Align
from Bio.Align import substitution_matrices

import bayesprog as bp
from fingerprint_slam import CostModel, Fingerprint
from fingerprint_slam.alignment import best_rotation
from fingerprint_slam.fingerprint import SYMBOLS
from fingerprint_slam.likelihood import (
    alignment_likelihood,
    alignment_log_likelihood,
    dissimilarity,
    fingerprint_encoder,
    matching_probability,
)

REFS = ("cvfnAB", "vvcc", "ABCDn", "cIfvnvcvfnvvncvnncvBnvBccE", "nnnnc", "fvAc")
MODEL = CostModel.with_uncertainty()


def references():
    return [Fingerprint.from_string(s) for s in REFS]


def observation(text: str, seed: int) -> Fingerprint:
    rng = np.random.default_rng(seed)
    return Fingerprint.from_string(text, uncertainties=rng.uniform(0.6, 0.99, len(text)))


def direct_log_likelihood(observed: Fingerprint) -> np.ndarray:
    """−log(1 + best-rotation GA) against every reference, by the numba kernel."""
    costs, _ = best_rotation(observed, references(), MODEL, backend="numba")
    return -np.log1p(costs)


BACKENDS = ["numba", "jax"]


@pytest.mark.parametrize("backend", BACKENDS)
def test_log_likelihood_function_equals_the_direct_computation_for_any_loc_shape(backend):
    fn = jax.jit(alignment_log_likelihood(references(), MODEL, backend=backend))
    observed = observation("fnABcv", 0)
    encoded = fingerprint_encoder(MODEL)(observed)
    expected = direct_log_likelihood(observed)
    loc = jnp.arange(len(REFS))
    np.testing.assert_allclose(fn(encoded, loc), expected, rtol=0, atol=1e-12)
    np.testing.assert_allclose(fn(encoded, loc[:, None])[:, 0], expected, rtol=0, atol=1e-12)
    np.testing.assert_allclose(fn(encoded, jnp.array([3, 0])), expected[[3, 0]], atol=1e-12)


@pytest.mark.parametrize("backend", BACKENDS)
def test_log_likelihood_vmaps_over_padded_observations_of_different_lengths(backend):
    fn = alignment_log_likelihood(references(), MODEL, backend=backend)
    encode = fingerprint_encoder(MODEL, size=12)
    observed = [observation(t, k) for k, t in enumerate(("fnABcv", "c", "vvccABn", "nnnnnnnnnncA"))]
    batch = jax.tree.map(lambda *xs: np.stack(xs), *(encode(o) for o in observed))
    out = jax.jit(jax.vmap(fn, in_axes=(0, None)))(batch, jnp.arange(len(REFS)))
    expected = np.stack([direct_log_likelihood(o) for o in observed])
    np.testing.assert_allclose(out, expected, rtol=0, atol=1e-12)


def test_numba_callback_keeps_the_axes_of_nested_batches():
    fn = alignment_log_likelihood(references(), MODEL, backend="numba")
    encode = fingerprint_encoder(MODEL, size=12)
    observed = [observation(t, k) for k, t in enumerate(("fnABcv", "c", "vvccABn", "nnnnnnnnnncA"))]
    grid = jax.tree.map(
        lambda *xs: np.stack(xs).reshape(2, 2, *xs[0].shape), *map(encode, observed)
    )
    nested = jax.vmap(jax.vmap(fn, in_axes=(0, None)), in_axes=(0, None))
    out = nested(grid, jnp.arange(len(REFS)))
    expected = np.stack([direct_log_likelihood(o) for o in observed]).reshape(2, 2, -1)
    np.testing.assert_allclose(out, expected, rtol=0, atol=1e-12)


def fusion_program(backend):
    loc = bp.Discrete("Loc", [f"place-{k}" for k in range(len(REFS))])
    fp = bp.Observation("Fp", encode=fingerprint_encoder(MODEL, size=30))
    term = alignment_likelihood(references(), MODEL, backend=backend)
    return bp.Program(
        [loc, fp], [bp.P(loc, form=bp.Uniform()), bp.P(fp, given=loc, form=term)]
    ), loc


@pytest.mark.parametrize("backend", BACKENDS)
def test_engine_posterior_over_locations_is_normalised_one_over_ga_plus_one(backend):
    program, loc = fusion_program(backend)
    question = program.ask(searched=loc, known="Fp")
    for seed, text in enumerate(("fnABcv", "ccvv", "BnvBccEcIfvnvcvfnvvncvnncv")):
        observed = observation(text, seed)
        likelihood = np.exp(direct_log_likelihood(observed))  # 1 / (GA + 1)
        answer = question({"Fp": observed})
        np.testing.assert_allclose(answer.probs, likelihood / likelihood.sum(), atol=1e-12)
    observed = [observation(t, k) for k, t in enumerate(("fnABcv", "ccvv", "nnnnc"))]
    batch = question.batch({"Fp": observed})
    for row, o in zip(batch.probs, observed, strict=True):
        likelihood = np.exp(direct_log_likelihood(o))
        np.testing.assert_allclose(row, likelihood / likelihood.sum(), atol=1e-12)


def test_matching_probability_and_dissimilarity():
    model = CostModel.plain()
    place = Fingerprint.from_string("cIfvnvcvfnvvncvnncvBnvBccE")
    # the same place seen after turning: a perfect match whatever the heading
    assert matching_probability(place.rotate(1.234), place, model) == pytest.approx(1.0)
    assert dissimilarity(place.rotate(1.234), place, model) == pytest.approx(0.0, abs=1e-12)
    # Fig. 4.9's strings, best over rotations, against Biopython
    alphabet = "".join(SYMBOLS)
    aligner = Align.PairwiseAligner(
        mode="global",
        substitution_matrix=substitution_matrices.Array(alphabet, 2, data=-model.matrix()),
        open_gap_score=-0.6,
        extend_gap_score=-0.6,
    )
    a, b = "AvcD", "vvc"
    best = min(-aligner.score(a[k:] + a[:k], b) for k in range(len(a)))
    new, previous = Fingerprint.from_string(a), Fingerprint.from_string(b)
    for backend in ("numba", "jax"):
        p = matching_probability(new, previous, model, backend=backend)
        assert p == pytest.approx(1.0 / (1.0 + best), abs=1e-12)
        assert dissimilarity(new, previous, model, backend=backend) == pytest.approx(1.0 - p)
