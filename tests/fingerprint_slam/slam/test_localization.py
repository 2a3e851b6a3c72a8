"""Localization on the map: calibration of β, entropy-gated map update, loop closing."""

from __future__ import annotations

import itertools
import math
from dataclasses import replace

import numpy as np
import pytest

from bayesprog.errors import DomainError
from fingerprint_slam.alignment import best_rotation
from fingerprint_slam.cost import CostModel
from fingerprint_slam.fingerprint import Feature, Fingerprint
from fingerprint_slam.localization import (
    Localizer,
    LocalizerConfig,
    LoopConfig,
    NodeViews,
    UpdateConfig,
    calibrate_sharpness,
    map_with_loops,
    node_views,
    relocalize,
    truth_nodes,
    update_map,
    update_node,
)
from fingerprint_slam.mapping import MappingConfig
from fingerprint_slam.topomap import MapEdge, MapNode, TopologicalMap
from tests.fingerprint_slam.slam.factories import chain_map, noisy_copy, random_fingerprint

COST = CostModel.with_uncertainty()


def test_calibrated_sharpness_maximises_the_log_score():
    rng = np.random.default_rng(0)
    truth = rng.integers(0, 6, 300)
    costs = rng.uniform(2.0, 6.0, (300, 6))
    costs[np.arange(300), truth] = rng.uniform(0.0, 3.0, 300)
    beta = calibrate_sharpness(costs, truth)

    def score(b):
        log_os = -b * np.log1p(costs)
        log_os -= log_os.max(axis=1, keepdims=True)
        return np.mean(log_os[np.arange(300), truth] - np.log(np.exp(log_os).sum(axis=1)))

    grid = np.linspace(0.1, 50, 50_000)
    best = grid[np.argmax([score(b) for b in grid])]
    assert beta == pytest.approx(best, abs=2e-3)


def _node(features, views=3):
    fp = Fingerprint(tuple(features))
    return MapNode(0, fp, (fp,), (views,) * len(fp), views)


def test_update_node_applies_the_rules_of_paper_001():
    node = _node([Feature("c", -2.0, 0.9, "laser"), Feature("v", 0.0, 0.8, "camera"),
                  Feature("E", 2.0, 0.22, "camera")])
    seen = Fingerprint((Feature("c", -2.0, 0.7, "laser"), Feature("A", 1.0, 0.9, "camera")))
    config = UpdateConfig(laser_weight=0.6, camera_weight=0.3, decay=0.05, delete_below=0.2)
    new = update_node(node, seen, CostModel.plain(), config)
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


def test_update_map_only_when_the_belief_is_confident():
    topomap = chain_map(np.random.default_rng(1), n=3)
    fp = noisy_copy(topomap.nodes[1].mean, np.random.default_rng(2))
    same, node = update_map(topomap, np.full(3, 1 / 3), fp, COST, UpdateConfig(confident=0.5))
    assert node is None and same is topomap
    updated, node = update_map(topomap, np.array([0.01, 0.98, 0.01]), fp, COST,
                               UpdateConfig(confident=0.5))
    assert node == 1 and updated.nodes[1].views == topomap.nodes[1].views + 1
    assert updated.nodes[0] == topomap.nodes[0]
    with pytest.raises(DomainError, match="3 entries"):
        update_map(topomap, np.ones(2) / 2, fp, COST)


def test_update_map_only_when_the_observation_agrees_with_the_belief():
    topomap = chain_map(np.random.default_rng(1), n=3)
    fp = noisy_copy(topomap.nodes[1].mean, np.random.default_rng(2))
    confident, config = np.array([0.01, 0.98, 0.01]), UpdateConfig(confident=0.5)
    costs = Localizer(topomap, COST).costs(fp)
    assert int(np.argmin(costs)) == 1
    assert update_map(topomap, confident, fp, COST, config, costs)[1] == 1
    # the belief says node 1, the observation matches another node best: no update
    disagreeing = costs.copy()
    disagreeing[1] = costs.max() + 1.0
    same, node = update_map(topomap, confident, fp, COST, config, disagreeing)
    assert node is None and same is topomap
    with pytest.raises(DomainError, match="costs must have 3 entries"):
        update_map(topomap, confident, fp, COST, config, costs[:2])


def test_localizer_with_an_updated_map_matches_a_fresh_one():
    topomap = chain_map(np.random.default_rng(3), n=4)
    fp = noisy_copy(topomap.nodes[2].mean, np.random.default_rng(4))
    localizer = Localizer(topomap, COST, LocalizerConfig(sharpness=3.0))
    updated, _ = update_map(topomap, np.array([0, 0, 1.0, 0]), fp, COST)
    fast, fresh = localizer.with_map(updated), Localizer(updated, COST, localizer.config)
    belief = np.array([0.1, 0.2, 0.3, 0.4])
    np.testing.assert_allclose(fast.step(belief, 0.3, fp).belief,
                               fresh.step(belief, 0.3, fp).belief, rtol=1e-12)
    # a node with other members: its exemplars are re-encoded, not reused
    moved = updated.replace_node(replace(updated.nodes[2], members=(fp,) * 3))
    np.testing.assert_allclose(localizer.with_map(moved).costs(fp),
                               Localizer(moved, COST, localizer.config).costs(fp), rtol=1e-12)
    assert localizer.with_map(moved).costs(fp)[2] == 0.0


def test_global_localization_converges_on_a_chain():
    rng = np.random.default_rng(5)
    topomap = chain_map(rng, n=6, members=8)
    path = [k for k in range(6) for _ in range(8)]
    fps = [noisy_copy(topomap.nodes[k].mean, rng, drop=0.15) for k in path]
    run = Localizer(topomap, COST, LocalizerConfig(sharpness=4.0)).run([0.15] * len(fps), fps)
    assert run.entropy[-1] < run.entropy[0]
    assert np.mean(run.best[8:] == np.array(path[8:])) > 0.9


def test_a_lost_robot_resets_its_belief_towards_the_observation():
    posterior = np.array([0.97, 0.01, 0.01, 0.01])
    loglik = np.log(np.array([0.01, 0.02, 1.0, 0.05]))
    # P(o | past) = Σ prior · OS; with this prior ≈ the posterior's evidence
    log_ev = np.log(posterior @ np.exp(loglik))
    belief, lost = relocalize(posterior, loglik, log_ev, reset=2.0, mix=0.5)
    assert bool(lost)
    lik = np.exp(loglik)
    np.testing.assert_allclose(belief, 0.5 * posterior + 0.5 * lik / lik.sum(), rtol=1e-12)
    same, lost = relocalize(posterior, loglik, log_ev, reset=10.0, mix=0.5)
    assert not bool(lost) and np.array_equal(np.asarray(same), posterior)
    # a prior over motion states: node 0 has state 0, node 1 the states 1, 2 and 3
    arrival = np.array([0.5, 1 / 6, 1 / 6, 1 / 6])
    weighted, _ = relocalize(posterior, loglik, log_ev, 2.0, 0.5, prior=arrival)
    lik_a = lik * arrival
    np.testing.assert_allclose(weighted, 0.5 * posterior + 0.5 * lik_a / lik_a.sum(),
                               rtol=1e-12)
    flat, _ = relocalize(posterior, loglik, log_ev, 2.0, 0.5, prior=np.full(4, 0.25))
    np.testing.assert_allclose(flat, belief, rtol=1e-12)


def test_sensor_resetting_recovers_from_a_kidnapping_on_a_chain():
    rng = np.random.default_rng(8)
    topomap = chain_map(rng, n=6, members=8)
    path = [0] * 12 + [4] * 8  # carried from node 0 to node 4 without moving
    fps = [noisy_copy(topomap.nodes[k].mean, rng, drop=0.1) for k in path]
    config = LocalizerConfig(sharpness=4.0, kidnap=1e-6, reset=3.0)
    run = Localizer(topomap, COST, config).run([0.15] * len(fps), fps)
    assert run.best[11] == 0 and run.best[14] == 4  # found two steps after the kidnapping
    plain = Localizer(topomap, COST, replace(config, reset=None)).run([0.15] * len(fps), fps)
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
        localizer = Localizer(corridor, COST, LocalizerConfig(sharpness=4.0, kidnap=1e-4,
                                                              **motion))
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


def test_truth_is_the_node_of_the_nearest_mapping_reading():
    topomap = chain_map(np.random.default_rng(6), n=3)
    member_xy = np.array([[0, 0], [1, 0], [2, 0], [3, 0]], float)
    member_node = np.array([0, 0, 2, 1])
    got = truth_nodes(topomap, member_xy, member_node, np.array([[0.4, 0.2], [2.2, 0.1],
                                                                  [9.0, 0.0]]))
    assert got.tolist() == [0, 2, 1]


def _ring_drive(seed: int, per: int = 10, laps: float = 1.6):
    rng = np.random.default_rng(seed)
    places = [random_fingerprint(rng, 14, 20) for _ in range(6)]
    radius = 6 * per * 0.15 / (2 * math.pi)
    fps, odo, truth = [], [], []
    for t in range(int(6 * per * laps)):
        k = (t // per) % 6
        a = 2 * math.pi * t / (6 * per)
        fps.append(noisy_copy(places[k], rng, drop=0.1, jitter=0.02))
        odo.append((radius * math.cos(a), radius * math.sin(a), a + math.pi / 2))
        truth.append(k)
    return fps, np.array(odo), np.array(truth)


def test_every_reading_ends_in_a_node_when_a_split_falls_back_and_rises_again():
    # a noisy ring (30 % of the features dropped) on which the old nodes' mass fell back
    # during a split and rose again: the readings held meanwhile once lost their node
    rng = np.random.default_rng(7)
    places = [random_fingerprint(rng, 8, 12) for _ in range(6)]
    fps, odo = [], []
    for t in range(150):
        a = 2 * math.pi * t / 60
        fps.append(noisy_copy(places[(t // 10) % 6], rng, drop=0.3, jitter=0.05))
        odo.append((60 * 0.15 / (2 * math.pi) * math.cos(a),
                    60 * 0.15 / (2 * math.pi) * math.sin(a), a + math.pi / 2))
    result = map_with_loops(fps, np.array(odo), COST, MappingConfig(theta=0.6),
                            LocalizerConfig(sharpness=4.0), LoopConfig())
    assert len(result.assignment) == 150
    assert set(result.assignment.tolist()) <= set(result.topomap.ids)


def test_a_loop_is_detected_and_closed_without_duplicates():
    fps, odo, truth = _ring_drive(1)
    result = map_with_loops(fps, odo, COST, MappingConfig(theta=0.6),
                            LocalizerConfig(sharpness=8.0), LoopConfig())
    assert len(result.events) == 1
    event = result.events[0]
    # the old nodes gain the belief on the return to place 0 (step 60); the loop is closed
    # once the old peak has moved along an edge with the robot, in place 1
    assert 60 <= event.start <= 63 and truth[event.step] == 1 and event.step <= 76
    assert len(result.topomap) == 6
    # every real place is one node and every node one real place
    pairs = set(zip(truth.tolist(), result.assignment.tolist(), strict=True))
    assert len(pairs) == 6
    assert result.topomap.hops(result.assignment[0], result.assignment[55]) == 1  # ring closed
    assert set(result.mode[event.step + 1 :]) == {2}  # following the map after the closure
    # every move of the drive is an edge of the map (join_places)
    assert all(a == b or result.topomap.edge(int(a), int(b)) is not None
               for a, b in itertools.pairwise(result.assignment))


def test_no_loop_is_closed_on_a_drive_that_never_returns():
    fps, odo, truth = _ring_drive(3, laps=0.95)
    result = map_with_loops(fps, odo, COST, MappingConfig(theta=0.6),
                            LocalizerConfig(sharpness=8.0), LoopConfig())
    assert result.events == ()
    assert isinstance(result.topomap, TopologicalMap)
    # one node per place, and no node holding readings of two places
    nodes = set(result.assignment.tolist())
    assert len(nodes) >= 6
    assert all(len({int(p) for p, a in zip(truth, result.assignment, strict=True) if a == n}) == 1
               for n in nodes)


def test_a_look_alike_far_away_in_odometry_is_not_a_loop():
    # the second lap sees the same places, but dead reckoning puts it 30 m away: a twin
    # ring elsewhere in the building, which only the odometric gate tells apart
    fps, odo, _ = _ring_drive(1)
    odo = odo.copy()
    odo[60:, 0] += 30.0
    config = (MappingConfig(theta=0.6), LocalizerConfig(sharpness=8.0))
    assert map_with_loops(fps, odo, COST, *config, LoopConfig()).events == ()
    assert len(map_with_loops(fps, odo, COST, *config, LoopConfig(gate=None)).events) == 1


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
    with pytest.raises(DomainError, match="exemplars"):
        LocalizerConfig(exemplars=-1)
