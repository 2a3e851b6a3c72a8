"""Laws of global alignment, checked by hypothesis: identity, symmetry, rotation invariance,
the triangle inequality, bounds, padding, and brute-force enumeration of all alignments."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fingerprint_slam import CostModel, Fingerprint
from fingerprint_slam.alignment import best_rotation, encode_references, global_alignment, top_k
from fingerprint_slam.fingerprint import SENSORS, SYMBOLS

MODELS = {
    "plain": CostModel.plain(),
    "hue_aware": CostModel.hue_aware(),
    "uncertain": CostModel.with_uncertainty(),
}
METRIC_MODELS = ("plain", "hue_aware")  # symbol costs form a metric (see test_cost)
PAD = 12


@st.composite
def fingerprints(draw, max_size: int = PAD, certain: bool = False) -> Fingerprint:
    text = draw(st.text(alphabet="".join(SYMBOLS), min_size=1, max_size=max_size))
    n = len(text)
    u = None if certain else draw(st.lists(st.floats(0.0, 1.0), min_size=n, max_size=n))
    sensors = draw(st.lists(st.sampled_from(SENSORS), min_size=n, max_size=n))
    return Fingerprint.from_string(text, uncertainties=u, sensors=sensors)


def all_alignment_costs(a: Fingerprint, b: Fingerprint, model: CostModel, i=0, j=0):
    """The cost of every alignment of a[i:] with b[j:], enumerated one by one (no DP)."""
    fa, fb = a.features, b.features
    if i == len(fa) and j == len(fb):
        yield 0.0
        return
    if i < len(fa) and j < len(fb):
        here = model.substitution_cost(fa[i], fb[j])
        for rest in all_alignment_costs(a, b, model, i + 1, j + 1):
            yield here + rest
    if i < len(fa):
        here = model.occlusion_cost(fa[i])
        for rest in all_alignment_costs(a, b, model, i + 1, j):
            yield here + rest
    if j < len(fb):
        here = model.occlusion_cost(fb[j])
        for rest in all_alignment_costs(a, b, model, i, j + 1):
            yield here + rest


@pytest.mark.parametrize("name", list(MODELS))
@settings(max_examples=60, deadline=None)
@given(a=fingerprints(max_size=5), b=fingerprints(max_size=5))
def test_global_alignment_is_the_minimum_over_all_enumerated_alignments(name, a, b):
    model = MODELS[name]
    brute = min(all_alignment_costs(a, b, model))
    assert global_alignment(a, b, model) == pytest.approx(brute, abs=1e-12)
    shown = global_alignment(a, b, model, return_alignment=True)
    assert shown.cost == pytest.approx(brute, abs=1e-12)
    # the displayed alignment is a valid one of that cost
    cost = 0.0
    for i, j in shown.pairs:
        if i is None:
            cost += model.occlusion_cost(b.features[j])
        elif j is None:
            cost += model.occlusion_cost(a.features[i])
        else:
            cost += model.substitution_cost(a.features[i], b.features[j])
    assert cost == pytest.approx(brute, abs=1e-12)
    assert [i for i, _ in shown.pairs if i is not None] == list(range(len(a)))
    assert [j for _, j in shown.pairs if j is not None] == list(range(len(b)))


@pytest.mark.parametrize("name", list(MODELS))
@settings(max_examples=50, deadline=None)
@given(a=fingerprints(certain=True), k=st.integers(0, 20))
def test_a_certain_fingerprint_costs_nothing_against_itself_in_any_rotation(name, a, k):
    model = MODELS[name]
    assert global_alignment(a, a, model) == 0.0
    costs, shifts = best_rotation(a.roll(k), [a], model)
    assert costs[0] == 0.0
    assert str(a.roll(k).roll(int(shifts[0]))) == str(a)


@pytest.mark.parametrize("name", list(MODELS))
@settings(max_examples=50, deadline=None)
@given(a=fingerprints(), b=fingerprints())
def test_alignment_is_symmetric_for_symmetric_models(name, a, b):
    model = MODELS[name]
    assert model.symmetric
    assert global_alignment(a, b, model) == pytest.approx(global_alignment(b, a, model), abs=1e-12)


@pytest.mark.parametrize("name", METRIC_MODELS)
@settings(max_examples=50, deadline=None)
@given(a=fingerprints(), b=fingerprints(), c=fingerprints())
def test_plain_and_hue_aware_alignment_satisfy_the_triangle_inequality(name, a, b, c):
    model = MODELS[name]
    ab, bc, ac = (global_alignment(x, y, model) for x, y in ((a, b), (b, c), (a, c)))
    assert ac <= ab + bc + 1e-9


@pytest.mark.parametrize("name", list(MODELS))
@settings(max_examples=50, deadline=None)
@given(a=fingerprints(), b=fingerprints())
def test_alignment_lies_between_the_length_gap_and_deleting_everything(name, a, b):
    model = MODELS[name]
    cost = global_alignment(a, b, model)
    ea, eb = model.encode(a), model.encode(b)
    assert 0.0 <= cost <= ea.gap.sum() + eb.gap.sum() + 1e-12
    if not model.uncertainty:  # every feature beyond the shorter length is occluded
        assert cost >= abs(len(a) - len(b)) * 0.6 - 1e-12
    rotated, _ = best_rotation(a, [b], model)
    assert rotated[0] <= cost + 1e-12  # rotation 0 is one of the candidates


@pytest.mark.parametrize("name", list(MODELS))
@settings(max_examples=40, deadline=None)
@given(
    a=fingerprints(),
    refs=st.lists(fingerprints(), min_size=1, max_size=6),
    k=st.integers(0, 30),
)
def test_best_rotation_is_invariant_to_rotating_the_observation_and_is_brute_force(
    name, a, refs, k
):
    model = MODELS[name]
    costs, shifts = best_rotation(a, refs, model)
    rolled, _ = best_rotation(a.roll(k), refs, model)
    np.testing.assert_allclose(rolled, costs, rtol=0, atol=1e-12)
    for ref, c, r in zip(refs, costs, shifts, strict=True):
        each = [global_alignment(a.roll(s), ref, model) for s in range(len(a))]
        assert c == pytest.approx(min(each), abs=1e-12)
        assert each[r] == pytest.approx(c, abs=1e-12)


@settings(max_examples=25, deadline=None)
@given(
    a=fingerprints(),
    refs=st.lists(fingerprints(), min_size=1, max_size=8),
    extra=st.sampled_from([0, 5]),  # two padded sizes: two JAX compilations
)
def test_padding_never_changes_a_cost_and_backends_agree(a, refs, extra):
    model = MODELS["uncertain"]
    costs, _ = best_rotation(a, refs, model, backend="numba")
    refs_padded = refs + [refs[0]] * (8 - len(refs))  # one shape for JAX: 8 × PAD + 5
    encoded = encode_references(refs_padded, model, length=PAD + 5)
    for backend in ("numba", "jax"):
        padded, _ = best_rotation(model.encode(a).padded(PAD + extra), encoded, model,
                                  backend=backend)  # fmt: skip
        np.testing.assert_allclose(padded[: len(refs)], costs, rtol=0, atol=1e-9)


@settings(max_examples=25, deadline=None)
@given(
    a=fingerprints(),
    refs=st.lists(fingerprints(), min_size=1, max_size=40),
    k=st.integers(1, 6),
)
def test_top_k_with_the_lower_bound_equals_sorting_every_cost(a, refs, k):
    model = MODELS["hue_aware"]
    k = min(k, len(refs))
    costs, _ = best_rotation(a, refs, model)
    expected = sorted(range(len(refs)), key=lambda r: (costs[r], r))[:k]
    ranking = top_k(a, refs, k, model, prune=True)
    assert list(ranking.index) == expected
    np.testing.assert_array_equal(ranking.cost, costs[expected])
