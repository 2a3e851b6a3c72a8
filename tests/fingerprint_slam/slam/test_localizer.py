"""The localizer (the engine's filter of the POMDP program) and the entropy-gated update."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import bayesprog as bp
from bayesprog.errors import DomainError
from fingerprint_slam.mission.evaluation import truth_nodes
from fingerprint_slam.place import FingerprintModel
from fingerprint_slam.slam import (
    Localizer,
    LocalizerConfig,
    MotionConfig,
    ResetConfig,
    UpdateConfig,
    update_map,
)
from fingerprint_slam.slam.topomap import MapEdge, MapNode, TopologicalMap
from tests.fingerprint_slam.slam.factories import chain_map, noisy_copy, random_fingerprint

MODEL = FingerprintModel()


def test_the_localizer_runs_the_engine_filter_of_the_pomdp_program():
    topomap = chain_map(np.random.default_rng(0), n=4)
    localizer = Localizer(topomap, MODEL.with_sharpness(3.0),
                          LocalizerConfig(reset=ResetConfig(threshold=3.0)))
    program = localizer.program
    assert "P(S | S_prev D R)" in program.decomposition_string()
    assert isinstance(localizer.filter, bp.BayesFilter)
    assert localizer.filter.program is program and localizer.filter.reset is not None
    assert localizer.filter.transition is localizer.motion


def test_update_map_only_when_the_belief_is_confident():
    topomap = chain_map(np.random.default_rng(1), n=3)
    fp = noisy_copy(topomap.nodes[1].mean, np.random.default_rng(2))
    same, node = update_map(topomap, np.full(3, 1 / 3), fp, MODEL, UpdateConfig(confident=0.5))
    assert node is None and same is topomap
    updated, node = update_map(topomap, np.array([0.01, 0.98, 0.01]), fp, MODEL,
                               UpdateConfig(confident=0.5))
    assert node == 1 and updated.nodes[1].views == topomap.nodes[1].views + 1
    assert updated.nodes[0] == topomap.nodes[0]
    with pytest.raises(DomainError, match="3 entries"):
        update_map(topomap, np.ones(2) / 2, fp, MODEL)


def test_update_map_only_when_the_observation_agrees_with_the_belief():
    topomap = chain_map(np.random.default_rng(1), n=3)
    fp = noisy_copy(topomap.nodes[1].mean, np.random.default_rng(2))
    confident, config = np.array([0.01, 0.98, 0.01]), UpdateConfig(confident=0.5)
    scores = Localizer(topomap, MODEL).scores(fp)
    assert int(np.argmax(scores)) == 1
    assert update_map(topomap, confident, fp, MODEL, config, scores)[1] == 1
    # the belief says node 1, the observation matches another node best: no update
    disagreeing = scores.copy()
    disagreeing[1] = scores.min() - 1.0
    same, node = update_map(topomap, confident, fp, MODEL, config, disagreeing)
    assert node is None and same is topomap
    assert update_map(topomap, confident, fp, MODEL, replace(config, agree=False),
                      disagreeing)[1] == 1
    with pytest.raises(DomainError, match="scores must have 3 entries"):
        update_map(topomap, confident, fp, MODEL, config, scores[:2])


def test_localizer_with_an_updated_map_matches_a_fresh_one():
    topomap = chain_map(np.random.default_rng(3), n=4)
    fp = noisy_copy(topomap.nodes[2].mean, np.random.default_rng(4))
    model = MODEL.with_sharpness(3.0)
    localizer = Localizer(topomap, model)
    updated, _ = update_map(topomap, np.array([0, 0, 1.0, 0]), fp, model)
    fast, fresh = localizer.with_map(updated), Localizer(updated, model, localizer.config)
    belief = np.array([0.1, 0.2, 0.3, 0.4])
    np.testing.assert_allclose(fast.step(belief, 0.3, fp).belief,
                               fresh.step(belief, 0.3, fp).belief, rtol=1e-12)
    # a node with other members: its exemplars are re-encoded, not reused
    moved = updated.replace_node(replace(updated.nodes[2], members=(fp,) * 3))
    np.testing.assert_allclose(localizer.with_map(moved).scores(fp),
                               Localizer(moved, model).scores(fp), rtol=1e-12)
    assert localizer.with_map(moved).scores(fp)[2] == 0.0


def test_global_localization_converges_on_a_chain():
    rng = np.random.default_rng(5)
    topomap = chain_map(rng, n=6, members=8)
    path = [k for k in range(6) for _ in range(8)]
    fps = [noisy_copy(topomap.nodes[k].mean, rng, drop=0.15) for k in path]
    run = Localizer(topomap, MODEL.with_sharpness(4.0)).run([0.15] * len(fps), fps)
    assert run.entropy[-1] < run.entropy[0]
    assert np.mean(run.best[8:] == np.array(path[8:])) > 0.9


def test_run_is_the_same_as_steps_one_by_one():
    rng = np.random.default_rng(9)
    topomap = chain_map(rng, n=5, members=4, loop=True)
    fps = [noisy_copy(topomap.nodes[k % 5].mean, rng) for k in range(14)]
    config = LocalizerConfig(MotionConfig(phases=3, directed=True), ResetConfig(2.0, 0.5))
    localizer = Localizer(topomap, MODEL.with_sharpness(5.0), config)
    run = localizer.run([0.2] * len(fps), fps)
    state = localizer.uniform()
    for t, fp in enumerate(fps):
        step = localizer.step(state, 0.2, fp)
        state = step.state
        np.testing.assert_allclose(step.belief, run.beliefs[t], atol=1e-12)
    np.testing.assert_allclose(state, run.state, atol=1e-12)


def test_sensor_resetting_recovers_from_a_kidnapping_on_a_chain():
    rng = np.random.default_rng(8)
    topomap = chain_map(rng, n=6, members=8)
    path = [0] * 12 + [4] * 8  # carried from node 0 to node 4 without moving
    fps = [noisy_copy(topomap.nodes[k].mean, rng, drop=0.1) for k in path]
    config = LocalizerConfig(MotionConfig(kidnap=1e-6), ResetConfig(threshold=3.0))
    model = MODEL.with_sharpness(4.0)
    run = Localizer(topomap, model, config).run([0.15] * len(fps), fps)
    assert run.best[11] == 0 and run.best[14] == 4  # found two steps after the kidnapping
    plain = Localizer(topomap, model, replace(config, reset=None)).run([0.15] * len(fps), fps)
    assert plain.best[14] == 0 and plain.best[-1] == 4  # without it, later


def test_phases_and_direction_follow_a_robot_down_a_corridor_of_look_alikes():
    # six 3 m places that all look the same: only the motion model can tell them apart
    fp = random_fingerprint(np.random.default_rng(1))
    nodes = [MapNode(k, fp, (fp,) * 20, None, 1, (3.0 * k, 0.0, 0.0)) for k in range(6)]
    edges = [MapEdge(k, k + 1, 3.0, 0.0, 0.0, 3.0) for k in range(5)]
    corridor = TopologicalMap(tuple(nodes), tuple(edges), "corridor")
    x = 0.075 + 0.15 * np.arange(60)  # the first 9 m, from the start of node 0
    truth = (x // 3.0).astype(int)

    def followed(**motion):
        localizer = Localizer(corridor, MODEL.with_sharpness(4.0),
                              LocalizerConfig(MotionConfig(kidnap=1e-4, **motion)))
        state = np.zeros(localizer.num_states)
        state[0] = 1.0  # node 0, its first phase
        best = []
        for t in range(len(x)):
            step = localizer.step(state, 0.15 if t else None, fp)
            state, best = step.state, [*best, step.best]
        return np.mean(np.array(best) == truth)

    # the thesis's one state per node: leaving as likely at every step, and as likely
    # back as on, the belief never gets past node 1 (measured 62 % of the steps right)
    assert followed() < 0.7
    assert followed(phases=4, directed=True) > 0.9  # measured 92 %


def test_a_long_step_crosses_several_short_places():
    # the same corridor of look-alikes, 1 m places, readings 1.6 m apart (a real log's
    # sparse scans): a stay in 4 phases used to need 4 readings per place
    fp = random_fingerprint(np.random.default_rng(2))
    nodes = [MapNode(k, fp, (fp,) * 7, None, 1, (1.0 * k, 0.0, 0.0)) for k in range(12)]
    edges = [MapEdge(k, k + 1, 1.0, 0.0, 0.0, 1.0) for k in range(11)]
    corridor = TopologicalMap(tuple(nodes), tuple(edges), "corridor")
    localizer = Localizer(corridor, MODEL.with_sharpness(4.0), LocalizerConfig(
        MotionConfig(kidnap=1e-4, phases=4, directed=True)), )
    state = np.zeros(localizer.num_states)
    state[0] = 1.0
    x = 0.5 + 1.6 * np.arange(6)
    best = []
    for t in range(len(x)):
        step = localizer.step(state, 1.6 if t else None, fp)
        state, best = step.state, [*best, step.best]
    # the belief keeps up with the robot, one place either way at most
    assert np.all(np.abs(np.array(best) - (x // 1.05).astype(int)) <= 1)
    assert best[-1] >= 6


def test_a_bad_step_names_itself():
    topomap = chain_map(np.random.default_rng(6), n=3)
    localizer = Localizer(topomap, MODEL)
    with pytest.raises(DomainError, match="3 entries"):
        localizer.step(np.ones(2) / 2, 0.1, topomap.nodes[0].mean)
    with pytest.raises(DomainError, match="step 4: action"):
        localizer.step(localizer.uniform(), float("nan"), topomap.nodes[0].mean, index=4)


def test_truth_is_the_node_of_the_nearest_mapping_reading():
    topomap = chain_map(np.random.default_rng(6), n=3)
    member_xy = np.array([[0, 0], [1, 0], [2, 0], [3, 0]], float)
    member_node = np.array([0, 0, 2, 1])
    got = truth_nodes(topomap, member_xy, member_node, np.array([[0.4, 0.2], [2.2, 0.1],
                                                                  [9.0, 0.0]]))
    assert got.tolist() == [0, 2, 1]


@pytest.mark.parametrize("seed", range(4))
def test_the_unmapped_state_holds_a_robot_off_the_map(seed):
    # a robot leaves the end of a chain and, after readings that match no node, comes back
    # three places behind (a loop through unmapped space)
    rng = np.random.default_rng(seed)
    topomap = chain_map(rng, n=6, members=8)
    path = [3] * 8 + [4] * 8 + [-1] * 20 + [1] * 10
    fps = [random_fingerprint(rng) if k < 0 else noisy_copy(topomap.nodes[k].mean, rng, 0.15)
           for k in path]
    model = MODEL.with_sharpness(1.5)
    off = Localizer(topomap, model, LocalizerConfig(MotionConfig(exit_rate=0.05)))
    run = off.run([0.15] * len(fps), fps)
    plain = Localizer(topomap, model).run([0.15] * len(fps), fps)
    assert off.num_states == len(topomap) + 1 and plain.unmapped is not None
    assert np.all(plain.unmapped == 0.0)
    assert run.unmapped[:16].max() < 0.05 < 0.5 < run.unmapped[16:36].max()
    assert run.unmapped[-1] < 0.05
    np.testing.assert_allclose(run.beliefs.sum(axis=1) + run.unmapped, 1.0, rtol=1e-9)

    def found(best):
        return int(np.flatnonzero(best[36:] != 1)[-1]) + 1 if np.any(best[36:] != 1) else 0

    assert run.best[-1] == 1 and found(run.best) <= found(plain.best) <= 3


def test_an_unmapped_state_needs_positive_rates():
    with pytest.raises(DomainError, match="exit_rate"):
        MotionConfig(exit_rate=0.0)
    with pytest.raises(DomainError, match="return_rate"):
        MotionConfig(exit_rate=0.1, return_rate=-1.0)
