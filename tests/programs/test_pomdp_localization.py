"""The POMDP localization program against brute force, pomdp_py and Biopython.

The oracle is written from the paper's formula alone: T(s, d, s') from the map's edge list
in plain numpy, OS(o, s') = (1 / (1 + GA))^β with GA the best over rotations of Biopython's
global alignment (plain costs: match 0, mismatch 1, gap 0.6) against the node's mean and
each of the readings it was mapped from (all of them: the test nodes have fewer members
than the localizer's exemplars), and the belief update
SE'(s') ∝ OS(o, s') Σ_s T(s, d, s') SE(s), also by ``pomdp_py.update_histogram_belief``.
The engine's exact answer to P(S | SE D Fp) of the declarative program and the localizer
(the engine's filter compiled from that program) must both agree with it; so must the
mission's localizer (phased, directed motion and sensor resetting) on every step of a
simulated drive with a kidnapping.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import replace

import numpy as np
import pomdp_py
import pytest
from Bio import Align
from Bio.Align import substitution_matrices
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.linalg import expm

import bayesprog as bp
from fingerprint_slam.cost import CostModel
from fingerprint_slam.fingerprint import SYMBOLS
from fingerprint_slam.mission import PRESETS
from fingerprint_slam.place import FingerprintModel
from fingerprint_slam.sensors import Odometry
from fingerprint_slam.sim.camera import render_panorama
from fingerprint_slam.sim.drive import drive
from fingerprint_slam.sim.geometry import compile_world
from fingerprint_slam.sim.lidar import simulate_scan
from fingerprint_slam.sim.planning import Planner, free_space_grid, resample_path
from fingerprint_slam.sim.world_file import load_world
from fingerprint_slam.slam import Localizer, LocalizerConfig, MappingConfig, MotionConfig, build_map
from fingerprint_slam.slam.localizer import UNMAPPED, localization_program
from fingerprint_slam.slam.motion import node_motion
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
    """T[s, s'] from the definition, by scipy's matrix exponential: the robot stays in s
    for an exponential distance of mean ℓ_s, then goes to a neighbour in proportion to
    traversals (a node without one stays), and on, over d metres; mix with κ / N."""
    n = len(topomap)
    W = np.zeros((n, n))
    extent = np.zeros(n)
    for s, node in enumerate(topomap.nodes):
        extent[s] = max(min_extent, len(node.members) * delta_d)
        weights = {}
        for e in topomap.edges:
            if node.id in (e.source, e.target):
                other = e.target if e.source == node.id else e.source
                weights[topomap.index(other)] = weights.get(topomap.index(other), 0) + e.traversals
        total = sum(weights.values())
        for t, w in weights.items():
            W[s, t] += w / total
        if not weights:
            W[s, s] = 1.0
    T = expm(distance * (W - np.eye(n)) / extent[:, None])
    return (1.0 - kidnap) * T + kidnap / n


def oracle_directed_transition(topomap, distance: float, kidnap: float, delta_d: float,
                               min_extent: float, phases: int, u_turn: float):
    """T[x, x'] over the states (node, node entered from, phase) from node_motion's
    definition, by scipy's matrix exponential: each phase is left after an exponential
    distance of mean ℓ_s / k for the next; the last one for a neighbour other than the one
    entered from in proportion to traversals, back with ``u_turn`` (a dead end: back; no
    neighbour: stay); over d metres; mixed with κ a(x'), a = 1 / N shared by a node's
    states."""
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
    W = np.zeros((len(states), len(states)))
    extent = np.zeros(len(states))
    for k, (s, came, j) in enumerate(states):
        extent[k] = max(min_extent, len(topomap.nodes[s].members) * delta_d) / phases
        if j < phases - 1:
            W[k, index[s, came, j + 1]] = 1.0
            continue
        if not nbrs[s]:
            W[k, k] = 1.0
            continue
        if len(nbrs[s]) > 1:
            rest = sum(weight[s, t] for t in nbrs[s] if t != came)
            go = {t: u_turn if t == came else (1 - u_turn) * weight[s, t] / rest
                  for t in nbrs[s]}
        else:
            go = {nbrs[s][0]: 1.0}
        for t, w in go.items():
            W[k, index[t, s, 0]] += w
    T = expm(distance * (W - np.eye(len(states))) / extent[:, None])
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
    model = FingerprintModel(cost="plain", sharpness=2.0, exemplars=request.param)
    motion = MotionConfig(kidnap=0.02, min_extent=0.3)
    observed = noisy_copy(topomap.nodes[2].mean, rng, drop=0.2)
    belief = rng.dirichlet(np.ones(5))
    return topomap, model, motion, observed, belief


def oracle_update(topomap, model, motion, observed, belief, distance):
    T = oracle_transition(topomap, distance, motion.kidnap, 0.15, motion.min_extent)
    views = [[node.mean, *(node.members if model.exemplars else ())] for node in topomap.nodes]
    assert all(len(v) - 1 <= model.exemplars for v in views)
    ga = np.array([min(biopython_best_rotation(str(observed), str(f)) for f in v)
                   for v in views])
    os = (1.0 / (1.0 + ga)) ** model.sharpness
    post = os * (belief @ T)
    return post / post.sum(), T, os


def test_program_question_matches_the_brute_force_update(setting):
    topomap, model, motion, observed, belief = setting
    expected, _, _ = oracle_update(topomap, model, motion, observed, belief, 0.4)
    localizer = Localizer(topomap, model, LocalizerConfig(motion))
    program = localizer.program
    assert program.decomposition_string() == (
        "P(SE D S_prev S Fp) = P(SE) P(D) P(S_prev | SE) P(S | S_prev D) P(Fp | S)")
    answer = program.ask("S", known=["SE", "D", "Fp"])({"SE": belief, "D": 0.4, "Fp": observed})
    np.testing.assert_allclose(answer.probs, expected, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("distance", [0.0, 0.15, 0.4, 3.0])
def test_filter_step_matches_brute_force_and_pomdp_py(setting, distance):
    topomap, model, motion, observed, belief = setting
    expected, T, os = oracle_update(topomap, model, motion, observed, belief, distance)
    result = Localizer(topomap, model, LocalizerConfig(motion)).step(belief, distance, observed)
    np.testing.assert_allclose(result.belief, expected, rtol=1e-9, atol=1e-12)
    hist = pomdp_py.Histogram({s: float(belief[s]) for s in range(len(belief))})
    updated = pomdp_py.update_histogram_belief(hist, "move", "fp", ArrayObservation(os),
                                               ArrayTransition(T))
    np.testing.assert_allclose(result.belief, [updated[s] for s in range(len(belief))],
                               rtol=1e-9, atol=1e-12)
    entropy = -np.sum(expected * np.log(expected))
    assert result.entropy == pytest.approx(entropy, rel=1e-9)


def test_run_scan_equals_repeated_steps(setting):
    topomap, model, motion, _, _ = setting
    rng = np.random.default_rng(3)
    fps = [noisy_copy(topomap.nodes[k].mean, rng) for k in (0, 1, 1, 2, 3, 4, 4, 0)]
    distances = [0.0, 1.0, 0.2, 1.5, 2.0, 1.0, 0.1, 2.0]
    localizer = Localizer(topomap, model, LocalizerConfig(motion))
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
    motion = node_motion(topomap, MotionConfig(kidnap=kidnap, min_extent=0.3))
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
    motion = node_motion(topomap, MotionConfig(0.03, 0.3, phases, True, 0.1))
    expected, states, arrival = oracle_directed_transition(topomap, distance, 0.03, 0.15, 0.3,
                                                           phases, 0.1)
    np.testing.assert_array_equal(np.asarray(motion.node), [s for s, _, _ in states])
    np.testing.assert_allclose(np.asarray(motion.arrival), arrival, rtol=1e-12)
    np.testing.assert_allclose(motion.matrix(distance), expected, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(motion.node_belief(arrival), np.full(4, 0.25), rtol=1e-12)


@pytest.mark.parametrize("distance", [0.15, 0.4, 3.0])
def test_directed_phased_filter_step_matches_brute_force(setting, distance):
    topomap, model, motion, observed, _ = setting
    motion = MotionConfig(motion.kidnap, motion.min_extent, 2, True, 0.2)
    T, states, _ = oracle_directed_transition(topomap, distance, motion.kidnap, 0.15,
                                              motion.min_extent, 2, 0.2)
    _, _, os = oracle_update(topomap, model, motion, observed, np.full(5, 0.2), distance)
    state = np.random.default_rng(4).dirichlet(np.ones(len(states)))
    post = os[[s for s, _, _ in states]] * (state @ T)
    post /= post.sum()
    nodes = np.bincount([s for s, _, _ in states], weights=post)
    localizer = Localizer(topomap, model, LocalizerConfig(motion))
    result = localizer.step(state, distance, observed)
    np.testing.assert_allclose(result.state, post, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(result.belief, nodes, rtol=1e-9, atol=1e-12)
    assert result.best == int(np.argmax(nodes))
    assert result.entropy == pytest.approx(-np.sum(nodes * np.log(nodes)), rel=1e-9)
    answer = localizer.program.ask("S", known=["SE", "D", "Fp"])(
        {"SE": state, "D": distance, "Fp": observed})
    np.testing.assert_allclose(answer.probs, post, rtol=1e-9, atol=1e-12)


def oracle_unmapped_transition(inner: np.ndarray, arrival: np.ndarray, distance: float,
                               kidnap: float, exit_rate: float, return_rate: float):
    """T over [the map's states, UNMAPPED] from motion's definition: the map's states move
    by ``inner`` (no kidnap mass) and leave for UNMAPPED with e = 1 − exp(−ρ d); UNMAPPED
    is left with r = 1 − exp(−α d) for a(·); mixed with κ a(·), a 0 on UNMAPPED."""
    e, r = 1 - np.exp(-exit_rate * distance), 1 - np.exp(-return_rate * distance)
    k = len(arrival)
    T = np.zeros((k + 1, k + 1))
    T[:k, :k] = (1 - e) * inner
    T[:k, k] = e
    T[k, :k] = r * arrival
    T[k, k] = 1 - r
    a = np.append(arrival, 0.0)
    return (1 - kidnap) * T + kidnap * a, a


@pytest.mark.parametrize("phases, directed", [(1, False), (2, True)])
@pytest.mark.parametrize("distance", [0.0, 0.4, 6.0])
def test_the_unmapped_state_matches_its_definition(phases, directed, distance):
    topomap = chain_map(np.random.default_rng(3), n=4, members=5, loop=False)
    config = MotionConfig(0.03, 0.3, phases, directed, 0.1, exit_rate=0.05, return_rate=0.2)
    motion = node_motion(topomap, config)
    inner, states, arrival = oracle_directed_transition(topomap, distance, 0.0, 0.15, 0.3,
                                                        phases, 0.1 if directed else 1.0)
    if not directed:  # one state per node: the undirected chain of the thesis
        inner = oracle_transition(topomap, distance, 0.0, 0.15, 0.3)
        states, arrival = [(s, -1, 0) for s in range(4)], np.full(4, 0.25)
    expected, a = oracle_unmapped_transition(inner, arrival, distance, 0.03, 0.05, 0.2)
    assert motion.unmapped and motion.num_states == len(states) + 1 and motion.num_nodes == 4
    np.testing.assert_array_equal(motion.map_node, [s for s, _, _ in states])
    np.testing.assert_array_equal(np.asarray(motion.node), [*(s for s, _, _ in states), 4])
    np.testing.assert_allclose(np.asarray(motion.arrival), a, rtol=1e-12)
    T = motion.matrix(distance)
    np.testing.assert_allclose(T, expected, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(T.sum(axis=1), 1.0, rtol=1e-12)
    values = np.random.default_rng(5).random(len(a))
    np.testing.assert_allclose(np.asarray(motion.pullback(values, distance)), T @ values,
                               rtol=1e-9, atol=1e-15)
    belief = np.random.default_rng(6).dirichlet(np.ones(len(a)))
    np.testing.assert_allclose(motion.node_belief(belief),
                               np.bincount([s for s, _, _ in states], weights=belief[:-1]),
                               rtol=1e-12)
    assert motion.unmapped_belief(belief) == belief[-1]


@pytest.mark.parametrize("distance", [0.15, 3.0])
def test_the_unmapped_filter_step_matches_brute_force(setting, distance):
    """The UNMAPPED state observes the place model's reference score: OS = exp(β r)."""
    topomap, model, motion, observed, _ = setting
    config = replace(motion, exit_rate=0.1, return_rate=0.3)
    inner = oracle_transition(topomap, distance, 0.0, 0.15, motion.min_extent)
    T, _ = oracle_unmapped_transition(inner, np.full(5, 0.2), distance, motion.kidnap, 0.1, 0.3)
    _, _, os = oracle_update(topomap, model, motion, observed, np.full(5, 0.2), distance)
    os = np.append(os, np.exp(model.sharpness * model.reference_score))
    state = np.random.default_rng(8).dirichlet(np.ones(6))
    post = os * (state @ T)
    post /= post.sum()
    localizer = Localizer(topomap, model, LocalizerConfig(config))
    result = localizer.step(state, distance, observed)
    np.testing.assert_allclose(result.state, post, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(result.belief, post[:5], rtol=1e-9, atol=1e-12)
    assert result.unmapped == pytest.approx(post[5], rel=1e-9)
    assert result.best == int(np.argmax(post[:5]))
    assert result.entropy == pytest.approx(-np.sum(post * np.log(post)), rel=1e-9)
    answer = localizer.program.ask("S", known=["SE", "D", "Fp"])(
        {"SE": state, "D": distance, "Fp": observed})
    np.testing.assert_allclose(answer.probs, post, rtol=1e-9, atol=1e-12)
    assert localizer.program.variable("S").values[-1] == UNMAPPED


def test_the_observation_term_is_swapped_by_replacing_one_form(setting):
    topomap, model, motion, _, belief = setting
    localizer = Localizer(topomap, model, LocalizerConfig(motion))
    transition = bp.TransitionKernel(localizer.motion)
    flat = pomdp_localization(topomap.ids, transition,
                              bp.Functional(lambda fp, s: 0.0 * s, name="uninformative"))
    answer = flat.ask("S", known=["SE", "D", "Fp"])({"SE": belief, "D": 0.4, "Fp": 0.0})
    np.testing.assert_allclose(answer.probs, belief @ localizer.motion.matrix(0.4), atol=1e-12)


# --------------------------------------------------------------------------- the mission's


def oracle_reset_update(T, os, belief, arrival, threshold, mix):
    """Sensor resetting as first written (relocalize): the posterior, then, when the best
    state explains the reading e^threshold better than the prediction, mixed with the
    reading alone over the arrival prior; and the reset mass R that gives it."""
    predicted = belief @ T
    post = os * predicted
    evidence = post.sum()
    post /= evidence
    lost = np.log(os.max()) - np.log(evidence) > threshold
    if not lost:
        return post, 0.0
    alone = os * arrival / (os * arrival).sum()
    e_arrival = (os * arrival).sum()
    r = mix * evidence / (mix * evidence + (1 - mix) * e_arrival)
    return (1 - mix) * post + mix * alone, r


@pytest.fixture(scope="module")
def recorded_drive():
    """A map of the office's west corridors (off-line, from a simulated drive) and a
    later drive through them with a kidnapping: real simulated fingerprints."""
    world = load_world("office")
    geometry = compile_world(world)
    planner = Planner(free_space_grid(world, geometry))
    rng = np.random.default_rng(5)

    def sense(pose, rng):
        return simulate_scan(geometry, pose, rng=rng), render_panorama(geometry, pose, rng=rng)

    model = FingerprintModel(sharpness=5.0)
    explore = resample_path(planner.path((2.0, 12.0), (12.0, 12.0)), 0.15)
    mapped = drive(world, [explore], sense, model, Odometry(), rng)
    topomap, _ = build_map(mapped.descriptors, mapped.odometry, model, MappingConfig(),
                           true_poses=mapped.true_poses)
    first = resample_path(planner.path((3.0, 12.0), (6.0, 12.0)), 0.15)
    second = resample_path(planner.path((11.0, 12.0), (8.0, 12.0)), 0.15)
    later = drive(world, [first, second], sense, model, Odometry(), rng)
    return topomap, model, later


def test_the_missions_localizer_is_its_program_on_every_step_of_a_drive(recorded_drive):
    topomap, model, later = recorded_drive
    config = PRESETS["mission"].localizer
    assert config.motion.phases == 4 and config.motion.directed and config.reset is not None
    localizer = Localizer(topomap, model, config)
    motion = config.motion
    T_of = {}
    _, states, arrival = oracle_directed_transition(topomap, 0.0, motion.kidnap, 0.15,
                                                    motion.min_extent, motion.phases,
                                                    motion.u_turn)
    node_of = np.array([s for s, _, _ in states])
    question = localization_program(topomap, model, localizer.views, localizer.motion,
                                    config.reset).ask("S", known=["SE", "D", "R", "Fp"])
    state, resets = localizer.uniform(), 0
    steps = later.steps
    for t, fp in enumerate(later.descriptors):
        distance = float(steps[t]) if t else 0.0
        key = round(distance, 12)
        if key not in T_of:
            T_of[key] = oracle_directed_transition(
                topomap, distance, motion.kidnap, 0.15, motion.min_extent, motion.phases,
                motion.u_turn)[0]
        os = np.exp(model.sharpness * localizer.scores(fp))[node_of]
        expected, r = oracle_reset_update(T_of[key], os, state, arrival,
                                          config.reset.threshold, config.reset.mix)
        result = localizer.step(state, distance, fp, index=t)
        np.testing.assert_allclose(result.state, expected, rtol=1e-7, atol=1e-10)
        answer = question({"SE": state, "D": distance, "R": r, "Fp": fp})
        np.testing.assert_allclose(answer.probs, result.state, rtol=1e-7, atol=1e-10)
        resets += r > 0
        state = result.state
    assert later.kidnapped and resets >= 1  # the kidnapping made the robot reset
