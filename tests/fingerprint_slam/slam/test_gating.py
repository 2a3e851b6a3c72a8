"""Belief-gated matching: the gated step against the full match and the engine's answer."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from bayesprog.errors import DomainError
from fingerprint_slam.place import FingerprintModel
from fingerprint_slam.place.fingerprint_model import fingerprint_keys
from fingerprint_slam.slam import (
    Localizer,
    LocalizerConfig,
    MotionConfig,
    ResetConfig,
    encoded_scores,
)
from fingerprint_slam.slam.gating import (
    GatingConfig,
    NodeIndex,
    belief_nodes,
    gated_scores,
    outside_mass,
    probe_strata,
)
from tests.fingerprint_slam.slam.factories import chain_map, noisy_copy

MODEL = FingerprintModel(sharpness=4.0, exemplars=2)
#: small sets, so that a 120-node map is gated
SMALL = GatingConfig(mass=1e-3, belief_nodes=6, candidates=4, spread_candidates=8,
                     max_candidates=32, probes=2)


def small_world(seed: int = 0, n: int = 120):
    rng = np.random.default_rng(seed)
    topomap = chain_map(rng, n=n, members=3, spacing=1.0)
    return topomap, rng


def localizers(topomap, gating=SMALL, reset=True, model=MODEL, exit_rate=None):
    config = LocalizerConfig(motion=MotionConfig(kidnap=0.01, exit_rate=exit_rate),
                             reset=ResetConfig() if reset else None, gating=gating)
    return (Localizer(topomap, model, config),
            Localizer(topomap, model, replace(config, gating=GatingConfig(exact=True))))


def drive(topomap, rng, start: int = 30, steps: int = 12):
    """(true node per step, readings, distances): one node a step along the chain."""
    true = np.arange(start, start + steps)
    readings = [noisy_copy(topomap.nodes[n].mean, rng) for n in true]
    return true, readings, [None] + [1.0] * (steps - 1)


def test_the_config_names_a_bad_setting():
    with pytest.raises(DomainError, match=r"GatingConfig\.mass"):
        GatingConfig(mass=1.5)
    with pytest.raises(DomainError, match=r"GatingConfig\.candidates"):
        GatingConfig(candidates=0)
    with pytest.raises(DomainError, match="spread_candidates"):
        GatingConfig(candidates=64, spread_candidates=8)
    with pytest.raises(DomainError, match=r"GatingConfig\.growth"):
        GatingConfig(growth=1)
    assert not GatingConfig().gates(1280) and GatingConfig().gates(1281)
    assert not GatingConfig(exact=True).gates(10 ** 6)


def test_keys_are_rotation_invariant_occlusion_costs_per_symbol():
    topomap, _ = small_world(n=3)
    fp = topomap.nodes[0].mean
    key = MODEL.key(fp)
    assert np.allclose(MODEL.key(fp.rotate(1.3)), key)
    # the oracle: a loop over the features
    expected = np.zeros_like(key)
    for f in fp.features:
        expected[list("vcfn" + "ABCDEFGHIJKLMNOP").index(f.symbol)] += \
            MODEL.cost_model.occlusion_cost(f)
    assert np.allclose(key, expected)
    e = MODEL.cost_model.encode(fp)
    padded = e.padded(len(fp) + 5)
    assert np.allclose(fingerprint_keys(padded.codes[None], padded.gap[None],
                                        np.array([len(fp)]))[0], key)


def test_the_index_ranks_nodes_by_their_nearest_view():
    rng = np.random.default_rng(3)
    keys = rng.normal(size=(300, 5))
    owner = np.repeat(np.arange(100), 3)
    index = NodeIndex(keys, owner, 100)
    query = rng.normal(size=5)
    # the oracle: each node's nearest view, sorted
    d = np.abs(keys - query).sum(axis=1)
    per_node = np.array([d[owner == k].min() for k in range(100)])
    expected = np.argsort(per_node, kind="stable")
    assert np.array_equal(index.ranked(query, 10), expected[:10])
    assert np.array_equal(index.ranked(query, 100), expected)
    with pytest.raises(DomainError, match="owners"):
        NodeIndex(keys, owner + 1, 100)
    with pytest.raises(DomainError, match="needs a view"):
        NodeIndex(keys, owner // 2, 100)


def test_fingerprint_scores_at_some_nodes_are_the_full_scores_there():
    topomap, rng = small_world(n=40)
    views = MODEL.views(topomap)
    fp = noisy_copy(topomap.nodes[7].mean, rng)
    full = MODEL.scores(views, fp)
    nodes = np.array([0, 3, 7, 8, 21, 39])
    assert np.array_equal(MODEL.scores_at(views, fp, nodes), full[nodes])
    assert np.array_equal(MODEL.scores_at(views, fp, np.arange(40)), full)


def test_unmatched_nodes_get_the_lowest_matched_score():
    out = gated_scores(6, np.array([1, 4]), np.array([-0.5, -2.0]))
    assert np.array_equal(out, [-2.0, -0.5, -2.0, -2.0, -2.0, -2.0])
    with pytest.raises(DomainError, match="gated_scores"):
        gated_scores(6, np.array([1, 4]), np.array([-0.5]))


def test_belief_nodes_keep_the_most_probable_above_the_mass():
    mass = np.array([0.5, 1e-5, 0.2, 0.1, 0.15, 0.05])
    config = replace(SMALL, belief_nodes=3, mass=1e-3)
    assert belief_nodes(mass, config).tolist() == [0, 2, 4]


def test_probes_cover_doubling_strata_of_the_unmatched_nodes():
    left = np.arange(100, 130)  # 30 unmatched nodes, nearest the key first
    probes, weights = probe_strata(left, 2)
    # strata [0, 2) [2, 6) [6, 14) [14, 30): two probes each, weighted by size / 2
    assert probes.tolist() == [100, 101, 102, 105, 106, 113, 114, 129]
    assert weights.tolist() == [1.0, 1.0, 2.0, 2.0, 4.0, 4.0, 8.0, 8.0]
    assert weights.sum() == len(left)
    assert probe_strata(left[:0], 2)[0].size == 0


def test_the_outside_mass_by_hand():
    mass = np.array([0.7, 0.1, 0.1, 0.05, 0.05])
    nodes = np.array([0, 3])          # matched; node 3 is a probe standing for 3 nodes
    log_lik = np.log(np.array([1.0, 0.2]))
    # inside: 0.7 · 1; outside: 3 × 0.05 · 0.2
    expected = 3 * 0.05 * 0.2 / (0.7 + 3 * 0.05 * 0.2)
    assert outside_mass(mass, nodes, log_lik, np.array([1]), np.array([3.0])) == \
        pytest.approx(expected)


@pytest.mark.parametrize("exit_rate", [None, 0.05], ids=["in-map", "unmapped-state"])
def test_a_gated_step_is_the_engines_answer_with_the_gated_scores(exit_rate):
    topomap, rng = small_world()
    gated, full = localizers(topomap, exit_rate=exit_rate)
    assert gated.index is not None and full.index is None
    true, readings, distances = drive(topomap, rng)
    belief = gated.uniform()
    for t, (fp, d) in enumerate(zip(readings, distances, strict=True)):
        res = gated.step(belief, d, fp, index=t)
        nodes = res.match.nodes
        assert nodes is not None and len(nodes) < len(topomap)
        everywhere = full.scores(fp)
        # the matched nodes carry their real scores, the others the lowest of them
        assert np.array_equal(res.scores[nodes], everywhere[nodes])
        assert np.all(np.delete(res.scores, nodes) == everywhere[nodes].min())
        # the posterior is the engine's filter step with these scores
        oracle = gated.filter.step(belief, d, encoded_scores(res.scores, MODEL, gated.motion),
                                   encoded=True)
        assert np.allclose(res.state, oracle, atol=1e-12)
        belief = res.state
    assert res.best == true[-1]


def test_a_map_no_larger_than_the_gated_set_is_matched_in_full():
    topomap, rng = small_world(n=12)
    gated, full = localizers(topomap)
    assert gated.index is None
    fp = noisy_copy(topomap.nodes[3].mean, rng)
    a, b = gated.step(gated.uniform(), None, fp), full.step(full.uniform(), None, fp)
    assert a.match.nodes is None and np.array_equal(a.state, b.state)


@settings(max_examples=8, deadline=None)
@given(seed=st.integers(0, 2 ** 16), reset=st.booleans())
def test_gated_and_full_beliefs_differ_at_most_by_the_unmatched_masses(seed, reset):
    # TV(full, gated) ≤ max(F_O, G_O): the two posteriors are proportional off O
    topomap, rng = small_world(seed)
    gated, full = localizers(topomap, reset=reset)
    _, readings, distances = drive(topomap, rng, start=int(rng.integers(0, 100)), steps=6)
    belief = gated.uniform()
    for fp, d in zip(readings, distances, strict=True):
        g = gated.step(belief, d, fp)
        f = full.step(belief, d, fp)  # the same prior: one step's error
        out = np.setdiff1d(np.arange(len(topomap)), g.match.nodes)
        tv = 0.5 * np.abs(g.belief - f.belief).sum()
        bound = max(f.belief[out].sum(), g.belief[out].sum())
        assert tv <= bound + 1e-12
        assert g.match.unmatched_mass == pytest.approx(g.belief[out].sum(), abs=1e-12)
        belief = g.state


def test_after_convergence_the_gated_belief_is_the_full_one():
    # the candidate search grows until the estimated mass left out is under the tolerance;
    # the kidnap floor κ a(n) OS(n) of the nodes left out is what it has to find, small
    # when a reading tells its place from the others (a sharp β here)
    topomap, rng = small_world(5)
    gated, full = localizers(topomap, gating=replace(SMALL, tolerance=1e-7, max_candidates=96),
                             model=MODEL.with_sharpness(12.0))
    true, readings, distances = drive(topomap, rng, steps=15)
    bg, bf = gated.uniform(), full.uniform()
    tvs = []
    for fp, d in zip(readings, distances, strict=True):
        g, f = gated.step(bg, d, fp), full.step(bf, d, fp)
        bg, bf = g.state, f.state
        tvs.append(0.5 * np.abs(g.belief - f.belief).sum())
        out = np.setdiff1d(np.arange(len(topomap)), g.match.nodes)
        assert 0 < out.size and g.best == f.best
    assert max(tvs[3:]) < 1e-6
    assert g.best == true[-1]
