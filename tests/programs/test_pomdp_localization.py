"""The POMDP localization program against brute force, pomdp_py and Biopython.

The oracle is written from the paper's formula alone: T(s, d, s') from the map's edge list
in plain numpy, OS(o, s') = (1 / (1 + GA))^β with GA the best over rotations of Biopython's
global alignment (plain costs: match 0, mismatch 1, gap 0.6) against the node's mean and
each of the readings it was mapped from (all of them: the test nodes have fewer members
than the localizer's exemplars), and the belief update
SE'(s') ∝ OS(o, s') Σ_s T(s, d, s') SE(s), also by ``pomdp_py.update_histogram_belief``.
The engine's exact answer to P(S | SE D Fp) of the declarative program and the fast
filter of ``fingerprint_slam.localization`` must both agree with it.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import replace

import numpy as np
import pomdp_py
import pytest
from Bio import Align
from Bio.Align import substitution_matrices
from hypothesis import given, settings
from hypothesis import strategies as st

from fingerprint_slam.cost import CostModel
from fingerprint_slam.fingerprint import SYMBOLS
from fingerprint_slam.likelihood import fingerprint_encoder
from fingerprint_slam.localization import (
    Localizer,
    LocalizerConfig,
    node_motion,
    observation_term,
    transition_term,
)
from programs.pomdp_localization import pomdp_localization
from tests.fingerprint_slam.slam.factories import chain_map, noisy_copy

ALPHABET = "".join(SYMBOLS)
COST = CostModel.plain()


def biopython_best_rotation(observed: str, reference: str) -> float:
    matrix = substitution_matrices.Array(alphabet=ALPHABET, dims=2, data=-COST.matrix())
    aligner = Align.PairwiseAligner(mode="global", substitution_matrix=matrix,
                                    open_gap_score=-0.6, extend_gap_score=-0.6)
    return min(-aligner.score(observed[r:] + observed[:r], reference)
               for r in range(len(observed)))


def oracle_transition(topomap, distance: float, kidnap: float, delta_d: float,
                      min_extent: float) -> np.ndarray:
    """T[s, s'] from the definition: leave with 1 − exp(−d / ℓ_s) to a neighbour in
    proportion to traversals, else stay; mix with κ / N."""
    n = len(topomap)
    T = np.zeros((n, n))
    for s, node in enumerate(topomap.nodes):
        extent = max(min_extent, len(node.members) * delta_d)
        leave = 1.0 - math.exp(-distance / extent)
        weights = {}
        for e in topomap.edges:
            if node.id in (e.source, e.target):
                other = e.target if e.source == node.id else e.source
                weights[topomap.index(other)] = weights.get(topomap.index(other), 0) + e.traversals
        if weights:
            total = sum(weights.values())
            T[s, s] += 1.0 - leave
            for t, w in weights.items():
                T[s, t] += leave * w / total
        else:
            T[s, s] = 1.0
    return (1.0 - kidnap) * T + kidnap / n


def oracle_directed_transition(topomap, distance: float, kidnap: float, delta_d: float,
                               min_extent: float, phases: int, u_turn: float):
    """T[x, x'] over the states (node, node entered from, phase) from node_motion's
    definition: each phase left with 1 − exp(−d k / ℓ_s) to the next; the last one to a
    neighbour other than the one entered from in proportion to traversals, back with
    ``u_turn`` (a dead end: back); mixed with κ a(x'), a = 1 / N shared by a node's states."""
    n = len(topomap)
    nbrs, weight = {}, Counter()
    for e in topomap.edges:
        a, b = topomap.index(e.source), topomap.index(e.target)
        weight[a, b] += e.traversals
        weight[b, a] += e.traversals
    for s in range(n):
        nbrs[s] = sorted(t for (a, t) in weight if a == s)
    states = [(s, p, j) for s in range(n) for p in (nbrs[s] or [-1]) for j in range(phases)]
    index = {x: k for k, x in enumerate(states)}
    T = np.zeros((len(states), len(states)))
    for k, (s, came, j) in enumerate(states):
        extent = max(min_extent, len(topomap.nodes[s].members) * delta_d) / phases
        leave = 1.0 - math.exp(-distance / extent)
        T[k, k] += 1.0 - leave
        if j < phases - 1:
            T[k, index[s, came, j + 1]] += leave
            continue
        if not nbrs[s]:
            T[k, k] += leave
            continue
        if len(nbrs[s]) > 1:
            rest = sum(weight[s, t] for t in nbrs[s] if t != came)
            go = {t: u_turn if t == came else (1 - u_turn) * weight[s, t] / rest
                  for t in nbrs[s]}
        else:
            go = {nbrs[s][0]: 1.0}
        for t, w in go.items():
            T[k, index[t, s, 0]] += leave * w
    per_node = Counter(s for s, _, _ in states)
    arrival = np.array([1.0 / (n * per_node[s]) for s, _, _ in states])
    return (1.0 - kidnap) * T + kidnap * arrival, states, arrival


class ArrayTransition(pomdp_py.TransitionModel):
    def __init__(self, T):
        self.T = T

    def probability(self, next_state, state, action):
        return float(self.T[state, next_state])


class ArrayObservation(pomdp_py.ObservationModel):
    def __init__(self, os):
        self.os = os

    def probability(self, observation, next_state, action):
        return float(self.os[next_state])


@pytest.fixture(scope="module", params=[8, 0], ids=["exemplars", "mean-only"])
def setting(request):
    rng = np.random.default_rng(7)
    topomap = chain_map(rng, n=5, members=3, loop=True)
    config = LocalizerConfig(sharpness=2.0, kidnap=0.02, delta_d=0.15, min_extent=0.3,
                             exemplars=request.param)
    observed = noisy_copy(topomap.nodes[2].mean, rng, drop=0.2)
    belief = rng.dirichlet(np.ones(5))
    return topomap, config, observed, belief


def oracle_update(topomap, config, observed, belief, distance):
    T = oracle_transition(topomap, distance, config.kidnap, config.delta_d, config.min_extent)
    views = [[node.mean, *(node.members if config.exemplars else ())] for node in topomap.nodes]
    assert all(len(v) - 1 <= config.exemplars for v in views)
    ga = np.array([min(biopython_best_rotation(str(observed), str(f)) for f in v)
                   for v in views])
    os = (1.0 / (1.0 + ga)) ** config.sharpness
    post = os * (belief @ T)
    return post / post.sum(), T, os


def test_program_question_matches_the_brute_force_update(setting):
    topomap, config, observed, belief = setting
    expected, _, _ = oracle_update(topomap, config, observed, belief, 0.4)
    motion = node_motion(topomap, config.delta_d, config.kidnap, config.min_extent)
    program = pomdp_localization(topomap.ids, transition_term(motion),
                                 observation_term(topomap, COST, config.sharpness,
                                                  config.exemplars),
                                 fingerprint_encoder(COST))
    assert program.decomposition_string() == (
        "P(SE D S_prev S Fp) = P(SE) P(D) P(S_prev | SE) P(S | S_prev D) P(Fp | S)")
    answer = program.ask("S", known=["SE", "D", "Fp"])({"SE": belief, "D": 0.4, "Fp": observed})
    np.testing.assert_allclose(answer.probs, expected, rtol=1e-9, atol=1e-12)


def test_default_observation_term_answers_as_the_default_localizer(setting):
    topomap, config, observed, belief = setting
    config = replace(config, exemplars=LocalizerConfig().exemplars)
    motion = node_motion(topomap, config.delta_d, config.kidnap, config.min_extent)
    program = pomdp_localization(topomap.ids, transition_term(motion),
                                 observation_term(topomap, COST, config.sharpness),
                                 fingerprint_encoder(COST))
    answer = program.ask("S", known=["SE", "D", "Fp"])({"SE": belief, "D": 0.4, "Fp": observed})
    fast = Localizer(topomap, COST, config).step(belief, 0.4, observed)
    np.testing.assert_allclose(answer.probs, fast.belief, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("distance", [0.0, 0.15, 0.4, 3.0])
def test_fast_filter_step_matches_brute_force_and_pomdp_py(setting, distance):
    topomap, config, observed, belief = setting
    expected, T, os = oracle_update(topomap, config, observed, belief, distance)
    result = Localizer(topomap, COST, config).step(belief, distance, observed)
    np.testing.assert_allclose(result.belief, expected, rtol=1e-9, atol=1e-12)
    hist = pomdp_py.Histogram({s: float(belief[s]) for s in range(len(belief))})
    updated = pomdp_py.update_histogram_belief(hist, "move", "fp", ArrayObservation(os),
                                               ArrayTransition(T))
    np.testing.assert_allclose(result.belief, [updated[s] for s in range(len(belief))],
                               rtol=1e-9, atol=1e-12)
    entropy = -np.sum(expected * np.log(expected))
    assert result.entropy == pytest.approx(entropy, rel=1e-9)


def test_run_scan_equals_repeated_steps(setting):
    topomap, config, _, _ = setting
    rng = np.random.default_rng(3)
    fps = [noisy_copy(topomap.nodes[k].mean, rng) for k in (0, 1, 1, 2, 3, 4, 4, 0)]
    distances = [0.0, 1.0, 0.2, 1.5, 2.0, 1.0, 0.1, 2.0]
    localizer = Localizer(topomap, COST, config)
    run = localizer.run(distances, fps)
    belief = localizer.uniform()
    for t, (d, fp) in enumerate(zip(distances, fps, strict=True)):
        step = localizer.step(belief, d, fp)
        belief = step.belief
        np.testing.assert_allclose(run.beliefs[t], belief, rtol=1e-9, atol=1e-12)
        assert run.entropy[t] == pytest.approx(step.entropy, rel=1e-9, abs=1e-12)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), distance=st.floats(0.0, 20.0),
       kidnap=st.floats(0.0, 0.5), loop=st.booleans())
def test_transition_rows_are_distributions_with_the_kidnap_floor(seed, distance, kidnap, loop):
    topomap = chain_map(np.random.default_rng(seed), n=4, members=2, loop=loop)
    motion = node_motion(topomap, 0.15, kidnap, 0.3)
    T = motion.matrix(distance)
    np.testing.assert_allclose(T.sum(axis=1), 1.0, rtol=1e-12)
    assert np.all(T >= kidnap / 4 - 1e-15)
    np.testing.assert_allclose(T, oracle_transition(topomap, distance, kidnap, 0.15, 0.3),
                               rtol=1e-9, atol=1e-15)


@pytest.mark.parametrize("loop", [False, True], ids=["chain", "ring"])
@pytest.mark.parametrize("phases", [1, 3])
@pytest.mark.parametrize("distance", [0.0, 0.15, 2.0])
def test_directed_phased_transition_matches_its_definition(loop, phases, distance):
    topomap = chain_map(np.random.default_rng(2), n=4, members=5, loop=loop)
    motion = node_motion(topomap, 0.15, 0.03, 0.3, phases=phases, directed=True, u_turn=0.1)
    expected, states, arrival = oracle_directed_transition(topomap, distance, 0.03, 0.15, 0.3,
                                                           phases, 0.1)
    np.testing.assert_array_equal(np.asarray(motion.node), [s for s, _, _ in states])
    np.testing.assert_allclose(np.asarray(motion.arrival), arrival, rtol=1e-12)
    np.testing.assert_allclose(motion.matrix(distance), expected, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(motion.node_belief(arrival), np.full(4, 0.25), rtol=1e-12)


@pytest.mark.parametrize("distance", [0.15, 0.4, 3.0])
def test_directed_phased_filter_step_matches_brute_force(setting, distance):
    topomap, config, observed, _ = setting
    config = replace(config, phases=2, directed=True, u_turn=0.2)
    T, states, _ = oracle_directed_transition(topomap, distance, config.kidnap, config.delta_d,
                                              config.min_extent, 2, 0.2)
    _, _, os = oracle_update(topomap, config, observed, np.full(5, 0.2), distance)
    state = np.random.default_rng(4).dirichlet(np.ones(len(states)))
    post = os[[s for s, _, _ in states]] * (state @ T)
    post /= post.sum()
    nodes = np.bincount([s for s, _, _ in states], weights=post)
    result = Localizer(topomap, COST, config).step(state, distance, observed)
    np.testing.assert_allclose(result.state, post, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(result.belief, nodes, rtol=1e-9, atol=1e-12)
    assert result.best == int(np.argmax(nodes))
    assert result.entropy == pytest.approx(-np.sum(nodes * np.log(nodes)), rel=1e-9)


def test_program_over_motion_states_answers_as_the_phased_localizer(setting):
    topomap, config, observed, _ = setting
    config = replace(config, phases=2, directed=True, u_turn=0.2)
    localizer = Localizer(topomap, COST, config)
    motion = localizer.motion
    program = pomdp_localization(range(motion.num_states), transition_term(motion),
                                 observation_term(topomap, COST, config.sharpness,
                                                  config.exemplars, states=motion.node),
                                 fingerprint_encoder(COST))
    state = np.random.default_rng(9).dirichlet(np.ones(motion.num_states))
    answer = program.ask("S", known=["SE", "D", "Fp"])({"SE": state, "D": 0.4, "Fp": observed})
    fast = localizer.step(state, 0.4, observed)
    np.testing.assert_allclose(answer.probs, fast.state, rtol=1e-9, atol=1e-12)
