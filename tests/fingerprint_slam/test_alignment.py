"""Global alignment against Biopython and brute force, both backends (thesis §4.3.2)."""

from __future__ import annotations

import math

import jax
import numpy as np
import pytest
from Bio import Align
from Bio.Align import substitution_matrices

from bayesprog.errors import DomainError
from fingerprint_slam import CostModel, Fingerprint
from fingerprint_slam.alignment import (
    best_rotation,
    best_rotation_arrays,
    encode_references,
    global_alignment,
    heading_offset,
    top_k,
)
from fingerprint_slam.fingerprint import SYMBOLS

ALPHABET = "".join(SYMBOLS)
BACKENDS = ["numba", "jax"]


def biopython_cost(model: CostModel):
    """GA(a, b) by Biopython's PairwiseAligner: global, linear gaps, cost = −score."""
    matrix = substitution_matrices.Array(alphabet=ALPHABET, dims=2, data=-model.matrix())
    gap = float(model.occlusion[0])
    assert all(g == gap for g in model.occlusion)  # Biopython takes one gap score
    aligner = Align.PairwiseAligner(
        mode="global", substitution_matrix=matrix, open_gap_score=-gap, extend_gap_score=-gap
    )
    return lambda a, b: -aligner.score(a, b)


def random_string(rng, low: int, high: int) -> str:
    return "".join(rng.choice(list(ALPHABET), int(rng.integers(low, high + 1))))


@pytest.mark.parametrize("backend", BACKENDS)
def test_fig_4_9_example_costs_1_6(backend):
    # Fig. 4.9 aligns "abcd" with "bbc": a/b 1 + b/b 0 + c/c 0 + d/ε 0.6; any four and three
    # symbols with the same pattern of equalities play a, b, c, d
    a, b = Fingerprint.from_string("AvcD"), Fingerprint.from_string("vvc")
    cost = CostModel.plain(gap=0.6, mismatch=1.0)
    assert global_alignment(a, b, cost, backend=backend) == pytest.approx(1.6, abs=1e-12)


def test_fig_4_9_alignment_for_display():
    a, b = Fingerprint.from_string("AvcD"), Fingerprint.from_string("vvc")
    alignment = global_alignment(a, b, CostModel.plain(), return_alignment=True)
    assert alignment.cost == pytest.approx(1.6)
    assert alignment.pairs == ((0, 0), (1, 1), (2, 2), (3, None))
    assert str(alignment).splitlines()[:2] == ["AvcD", "vvc-"]


@pytest.mark.parametrize(
    "model", [CostModel.plain(), CostModel.hue_aware()], ids=["plain", "hue_aware"]
)
def test_global_alignment_equals_biopython_on_1000_random_pairs(model):
    rng = np.random.default_rng(4)
    oracle = biopython_cost(model)
    pairs = [(random_string(rng, 1, 40), random_string(rng, 1, 40)) for _ in range(1000)]
    ours = [
        global_alignment(Fingerprint.from_string(a), Fingerprint.from_string(b), model)
        for a, b in pairs
    ]
    np.testing.assert_allclose(ours, [oracle(a, b) for a, b in pairs], rtol=0, atol=1e-9)


@pytest.mark.parametrize(
    "model", [CostModel.plain(), CostModel.hue_aware()], ids=["plain", "hue_aware"]
)
def test_jax_kernel_equals_biopython_on_1000_random_pairs_padded(model):
    # 20 observed strings × 50 references, all padded to 40 positions: one compilation
    rng = np.random.default_rng(5)
    oracle = biopython_cost(model)
    run = jax.jit(best_rotation_arrays, static_argnames="n_rotations")
    for _ in range(20):
        a = random_string(rng, 1, 40)
        refs = [random_string(rng, 1, 40) for _ in range(50)]
        observed = model.encode(Fingerprint.from_string(a)).padded(40)
        encoded = encode_references([Fingerprint.from_string(b) for b in refs], model, length=40)
        costs, _ = run(observed, encoded, model.matrix(), n_rotations=1)
        np.testing.assert_allclose(costs, [oracle(a, b) for b in refs], rtol=0, atol=1e-9)


@pytest.mark.parametrize("backend", BACKENDS)
def test_best_rotation_equals_brute_force_over_rotations_on_1000_cases(backend):
    rng = np.random.default_rng(6)
    model = CostModel.hue_aware()
    oracle = biopython_cost(model)
    for _ in range(50):
        a = random_string(rng, 1, 15)
        refs = [random_string(rng, 1, 15) for _ in range(20)]
        # padded to one size, so that JAX compiles once
        observed = model.encode(Fingerprint.from_string(a)).padded(15)
        encoded = encode_references([Fingerprint.from_string(b) for b in refs], model, length=15)
        costs, shifts = best_rotation(observed, encoded, model, backend=backend)
        for b, c, r in zip(refs, costs, shifts, strict=True):
            per_rotation = [oracle(a[k:] + a[:k], b) for k in range(len(a))]
            assert c == pytest.approx(min(per_rotation), abs=1e-9)
            assert 0 <= r < len(a) and per_rotation[r] == pytest.approx(c, abs=1e-9)


def test_backends_agree_with_uncertainty_and_ragged_references():
    rng = np.random.default_rng(7)
    model = CostModel.with_uncertainty()
    sensors = ("laser", "camera", "both", "none")

    def random_fp(low, high):
        text = random_string(rng, low, high)
        return Fingerprint.from_string(
            text,
            uncertainties=rng.uniform(0.0, 1.0, len(text)),
            sensors=[sensors[i] for i in rng.integers(0, 4, len(text))],
        )

    for _ in range(5):
        observed = random_fp(1, 30)
        refs = [random_fp(1, 45) for _ in range(70)]
        c_numba, s_numba = best_rotation(observed, refs, model, backend="numba")
        padded = model.encode(observed).padded(30)
        encoded = encode_references(refs, model, length=45)
        c_jax, s_jax = best_rotation(padded, encoded, model, backend="jax")
        np.testing.assert_allclose(c_numba, c_jax, rtol=0, atol=1e-9)
        assert c_numba.dtype == np.float64 and s_numba.dtype == np.int64
        # the rotation each backend reports reaches the minimum
        for ref, c, r in zip(refs, c_numba, s_jax, strict=True):
            assert global_alignment(observed.roll(r), ref, model) == pytest.approx(c, abs=1e-9)


@pytest.mark.parametrize("backend", BACKENDS)
def test_padding_references_and_observation_never_changes_a_cost(backend):
    rng = np.random.default_rng(8)
    model = CostModel.with_uncertainty()
    observed = Fingerprint.from_string(random_string(rng, 3, 12))
    refs = [Fingerprint.from_string(random_string(rng, 1, 12)) for _ in range(30)]
    tight = encode_references(refs, model)
    loose = encode_references(refs, model, length=25)
    # garbage in the padding must not leak into any cost
    padding = np.arange(25)[None, :] >= loose.length[:, None]
    loose.codes[padding] = 7
    loose.weight[padding] = 1e6
    loose.gap[padding] = -3.0
    c_tight, s_tight = best_rotation(observed, tight, model, backend=backend)
    c_loose, s_loose = best_rotation(observed, loose, model, backend=backend)
    c_pad_obs, _ = best_rotation(model.encode(observed).padded(20), tight, model, backend=backend)
    np.testing.assert_array_equal(c_tight, c_loose)
    np.testing.assert_array_equal(s_tight, s_loose)
    np.testing.assert_allclose(c_pad_obs, c_tight, rtol=0, atol=1e-12)


def test_jax_path_works_without_x64():
    rng = np.random.default_rng(9)
    model = CostModel.hue_aware()
    oracle = biopython_cost(model)
    a = random_string(rng, 5, 20)
    refs = [random_string(rng, 1, 20) for _ in range(10)]
    with jax.enable_x64(False):
        costs, _ = best_rotation_arrays(
            model.encode(Fingerprint.from_string(a)),
            encode_references([Fingerprint.from_string(b) for b in refs], model),
            model.matrix(),
        )
        assert costs.dtype == np.float32
    expected = [min(oracle(a[k:] + a[:k], b) for k in range(len(a))) for b in refs]
    np.testing.assert_allclose(np.asarray(costs), expected, rtol=0, atol=1e-4)


@pytest.mark.parametrize("backend", BACKENDS)
def test_top_k_is_exact_with_pruning_and_ties(backend):
    rng = np.random.default_rng(10)
    model = CostModel.plain()
    base = random_string(rng, 30, 30)
    refs = [Fingerprint.from_string(random_string(rng, 20, 40)) for _ in range(400)]
    # near copies of the observation (rotated, a few symbols changed) and exact duplicates,
    # so that the lower bound prunes and costs tie
    for position in rng.choice(400, 12, replace=False):
        text = list(base[7:] + base[:7])
        for k in rng.choice(len(text), int(rng.integers(0, 4)), replace=False):
            text[k] = rng.choice(list(ALPHABET))
        refs[position] = Fingerprint.from_string("".join(text))
    refs[17] = refs[300] = refs[301] = Fingerprint.from_string(base[3:] + base[:3])
    observed = Fingerprint.from_string(base)
    costs, _ = best_rotation(observed, refs, model, backend="numba")
    for k in (1, 3, 5, 20):
        expected = sorted(range(len(refs)), key=lambda r: (costs[r], r))[:k]
        for prune in (True, False):
            ranking = top_k(observed, refs, k, model, backend=backend, prune=prune)
            assert list(ranking.index) == expected
            np.testing.assert_allclose(ranking.cost, costs[expected], rtol=0, atol=1e-9)
    best = top_k(observed, refs, 3, model, backend=backend)
    assert best.index[0] == 17 and np.all(best.cost == 0.0)
    assert global_alignment(observed.roll(int(best.shift[0])), refs[17], model) == 0.0


@pytest.mark.parametrize("shift", [0, 5, 11])
def test_heading_offset_recovers_the_turn_of_the_robot(shift):
    reference = Fingerprint.from_string("cvfnABCDEKv")
    turn = 0.3 + shift * 2 * math.pi / 11
    observed = reference.rotate(turn)  # the same place seen with another heading
    model = CostModel.plain()
    costs, shifts = best_rotation(observed, [reference], model)
    assert costs[0] == 0.0
    offset = heading_offset(observed, reference, int(shifts[0]), model)
    assert abs(math.remainder(offset + turn, 2 * math.pi)) < 1e-9
    assert observed.rotate(offset).symbols == reference.symbols


def test_bad_arguments_are_refused_with_the_field_named():
    model = CostModel.plain()
    fp = Fingerprint.from_string("cvA")
    with pytest.raises(DomainError, match="backend 'gpu'"):
        best_rotation(fp, [fp], model, backend="gpu")
    with pytest.raises(DomainError, match="no reference"):
        best_rotation(fp, [], model)
    with pytest.raises(DomainError, match="one Fingerprint"):
        best_rotation(fp, fp, model)
    with pytest.raises(DomainError, match="k = 4"):
        top_k(fp, [fp, fp], 4, model)
    with pytest.raises(DomainError, match="shorter"):
        encode_references([fp], model, length=2)
