"""Mapping with loop closing: the loop filter against its program and a brute-force oracle,
and loops closed (or not) on rings of places."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from fingerprint_slam.place import FingerprintModel
from fingerprint_slam.slam import LocalizerConfig, LoopConfig, MappingConfig, map_with_loops
from fingerprint_slam.slam.loops import NEW, loop_program
from fingerprint_slam.slam.topomap import TopologicalMap
from tests.fingerprint_slam.slam.factories import noisy_copy, random_fingerprint

MODEL = FingerprintModel()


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


def _ring(fps, odo, beta: float = 8.0, **kwargs):
    return map_with_loops(fps, odo, MODEL.with_sharpness(beta), MappingConfig(theta=0.6),
                          LocalizerConfig(), LoopConfig(**kwargs.pop("loop", {})), **kwargs)


def oracle_transition(topomap, distance, recent, consistent, loop, kidnap=0.01,
                      min_extent=0.5, delta_d=0.15):
    """T over [nodes, NEW] written from LoopConfig's definition, one node at a time."""
    n = len(topomap)
    T = np.zeros((n + 1, n + 1))
    arrival = [(0.0 if recent[s] else 1.0) * consistent[s] for s in range(n)]
    for s, node in enumerate(topomap.nodes):
        leave = 1 - math.exp(-abs(distance) / max(min_extent, len(node.members) * delta_d))
        weights = {}
        for e in topomap.edges:
            if node.id in (e.source, e.target):
                other = topomap.index(e.target if e.source == node.id else e.source)
                weights[other] = weights.get(other, 0) + e.traversals
        total = sum(weights.values()) + loop.frontier
        T[s, s] = 1 - leave
        for other, w in weights.items():
            T[s, other] += leave * w / total
        T[s, n] = leave * loop.frontier / total
    arrive = 1 - math.exp(-loop.arrive * abs(distance))
    for s in range(n):
        T[n, s] = arrive * arrival[s] / max(sum(arrival), 1.0) if sum(arrival) > 0 else 0.0
    T[n, n] = 1 - T[n, :n].sum()
    return (1 - kidnap) * T + kidnap * np.asarray(consistent) / np.sum(consistent)


def test_every_loop_filter_step_is_the_programs_answer_and_the_oracles():
    fps, odo, _ = _ring_drive(1)
    model, loop = MODEL.with_sharpness(8.0), LoopConfig()
    result = _ring(fps, odo, trace=True)
    assert len(result.trace) == len(fps) and len(result.events) == 1
    for t, step in enumerate(result.trace):
        n = len(step.topomap)
        T = oracle_transition(step.topomap, step.distance, step.recent, step.consistent, loop)
        np.testing.assert_allclose(step.transition, T, atol=1e-12)
        # the observation from its definition: NEW and the recent nodes at the reference
        # score, an old node at its score plus the log of its odometric consistency
        expected = np.full(n + 1, 8.0 * -math.log(2.5))  # a GA* of 1.5
        if n:
            scores = model.scores(model.views(step.topomap), fps[t])
            for s in range(n):
                if not step.recent[s]:
                    expected[s] = 8.0 * scores[s] + math.log(max(step.consistent[s], 1e-300))
        np.testing.assert_allclose(step.log_likelihood, expected, rtol=1e-9, atol=1e-9)
        posterior = (step.prior @ T) * np.exp(expected - expected.max())
        np.testing.assert_allclose(step.posterior, posterior / posterior.sum(), atol=1e-10)
        if t % 15 == 0:  # the engine's exact question, on a sample of the steps
            answer = loop_program(step.topomap, step.transition).ask(
                "S", known=["SE", "D", "Fp"])({"SE": step.prior, "D": 0,
                                               "Fp": step.log_likelihood})
            assert answer.prob(S=NEW) == answer.probs[-1]
            np.testing.assert_allclose(answer.probs, step.posterior, atol=1e-10)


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
    result = _ring(fps, np.array(odo), beta=4.0)
    assert len(result.assignment) == 150
    assert set(result.assignment.tolist()) <= set(result.topomap.ids)


def test_a_loop_is_detected_and_closed_without_duplicates():
    fps, odo, truth = _ring_drive(1)
    result = _ring(fps, odo)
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
    # the edge that closes the ring is one step between places long (1.5 m of travel), not
    # the travel around the ring since its old node was mapped
    closing = result.topomap.edge(int(result.assignment[55]), int(result.assignment[0]))
    assert closing is not None and closing.length < 2.5
    # every move of the drive is an edge of the map (join_places)
    assert all(a == b or result.topomap.edge(int(a), int(b)) is not None
               for a, b in itertools.pairwise(result.assignment))


def _map_frame_move(topomap, edge) -> np.ndarray:
    """An edge's displacement in the map frame (metres), from its source's heading."""
    h = topomap.node(edge.source).pose[2]
    return np.array([math.cos(h) * edge.dx - math.sin(h) * edge.dy,
                     math.sin(h) * edge.dx + math.cos(h) * edge.dy])


def test_edges_are_the_moves_odometry_measured_not_a_loop_of_drift():
    # the odometry slips 1 m between places 3 and 4 of the first lap: every later pose is
    # off by that, so the old node 0 lies 1 m from where the robot finds it on the return
    fps, odo, _ = _ring_drive(1)
    drifted = odo.copy()
    drifted[40:, 0] += 1.0
    result = _ring(fps, drifted)
    topomap = result.topomap
    assert len(result.events) == 1 and len(topomap) == 6
    centre = {n: odo[result.assignment == n, :2].mean(axis=0) for n in topomap.ids}
    errors = {(e.source, e.target): float(np.linalg.norm(
        _map_frame_move(topomap, e) - (centre[e.target] - centre[e.source])))
        for e in topomap.edges}
    slipped = (int(result.assignment[35]), int(result.assignment[45]))
    closing = (int(result.assignment[55]), int(result.assignment[0]))
    for pair, error in errors.items():
        # the slip itself is in the one edge it happened on; the edge that closes the
        # ring is measured from the last new place to where the robot re-entered node 0
        assert error < (1.2 if set(pair) == set(slipped) else 0.3), (pair, error)
    # and it is one step between places long (10 readings of 0.15 m)
    edge = topomap.edge(*closing)
    assert edge is not None and edge.length == pytest.approx(1.5, abs=0.1)


def test_the_closed_loop_relaxes_the_node_positions_towards_the_truth():
    # the same slip: the nodes mapped after it are 1 m off in odometry; the loop-closing
    # edge, measured where the robot found node 0 again, pulls them back
    fps, odo, _ = _ring_drive(1)
    drifted = odo.copy()
    drifted[40:, 0] += 1.0
    raw, relaxed = (_ring(fps, drifted, loop={"relax": relax}) for relax in ("off",
                                                                            "positions"))
    assert raw.topomap.edges == relaxed.topomap.edges  # the same map, moved
    centre = {n: odo[relaxed.assignment == n, :2].mean(axis=0) for n in relaxed.topomap.ids}

    def error(topomap):
        return max(float(np.linalg.norm(topomap.node(n).pose[:2] - c))
                   for n, c in centre.items())

    assert error(raw.topomap) > 0.9  # the slip, whole
    assert error(relaxed.topomap) < 0.45  # spread over the loop
    assert relaxed.topomap.node(relaxed.assignment[0]).pose == raw.topomap.node(
        raw.assignment[0]).pose  # the first node holds the frame


def test_no_loop_is_closed_on_a_drive_that_never_returns():
    fps, odo, truth = _ring_drive(3, laps=0.95)
    result = _ring(fps, odo)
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
    assert _ring(fps, odo).events == ()
    assert len(_ring(fps, odo, loop={"gate": None}).events) == 1
