"""Bayes filters and the smoother against brute-force enumeration of the joint.

The oracle enumerates every state path ``s_0..s_T`` of
``P(S_0) Π_t P(S_t | S_{t-1} A_t) P(O_t | S_t)`` (a step without action keeps the state,
one without observation has likelihood 1): its marginals are the smoothed beliefs, the
marginal of the last state given a prefix is the filtered belief, and the total is the
evidence ``P(o_{1:T} | a_{1:T})``.
"""

from __future__ import annotations

import itertools

import jax
import jax.numpy as jnp
import networkx as nx
import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.special import logsumexp
from scipy.stats import norm

import bayesprog as bp
from bayesprog.dynamic import BayesFilter, entropy
from bayesprog.errors import DataError, DomainError, ZeroEvidenceError
from bayesprog.observations import LogLikelihoodObservation, TableObservation
from bayesprog.pomdp_format import read_pomdp
from bayesprog.transitions import DenseTransition, SparseTransition, as_transition
from tests.conftest import shared_path

# --------------------------------------------------------------------------- entropy


def test_entropy_of_a_host_array_is_reduced_by_numpy_and_equals_the_jax_reduction() -> None:
    beliefs = np.array([[0.5, 0.5, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0], [0.1, 0.2, 0.3, 0.4]])
    by_hand = [np.log(2.0), 0.0, -sum(p * np.log(p) for p in (0.1, 0.2, 0.3, 0.4))]
    host = entropy(beliefs)
    assert isinstance(host, np.ndarray) and not isinstance(host, jax.Array)
    np.testing.assert_allclose(host, by_hand, rtol=0, atol=1e-15)
    np.testing.assert_allclose(entropy(jnp.asarray(beliefs)), host, rtol=0, atol=1e-12)
    np.testing.assert_allclose(jax.jit(entropy)(beliefs), host, rtol=0, atol=1e-12)
    # a growing belief (loop closing adds a state per step) is one numpy call per length
    assert [float(entropy(np.full(n, 1.0 / n))) for n in (1, 2, 7)] == pytest.approx(
        [0.0, np.log(2.0), np.log(7.0)], abs=1e-15)


# --------------------------------------------------------------------------- the oracle


def enumerate_joint(prior, T, steps):
    """Path weights of the joint; ``steps`` is a list of ``(action or None, lik or None)``.

    Returns ``(marginals[t] for t = 0..T, evidence)``.
    """
    S = len(prior)
    marginals = np.zeros((len(steps) + 1, S))
    total = 0.0
    for path in itertools.product(range(S), repeat=len(steps) + 1):
        w = prior[path[0]]
        for t, (a, lik) in enumerate(steps, start=1):
            w *= T[a, path[t - 1], path[t]] if a is not None else float(path[t - 1] == path[t])
            if lik is not None:
                w *= lik[path[t]]
        total += w
        marginals[np.arange(len(path)), path] += w
    return marginals / total, total


def filtered_by_enumeration(prior, T, steps):
    return np.array([enumerate_joint(prior, T, steps[: t + 1])[0][-1] for t in range(len(steps))])


@st.composite
def small_problems(draw):
    # Few distinct shapes, so that the compiled scans are reused across examples.
    S, A, Z, steps = draw(st.sampled_from([(1, 1, 2, 3), (2, 2, 3, 5), (3, 2, 2, 5)]))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    # Sparse-ish rows: zeros exercise the layouts, the diagonal keeps evidence possible.
    T = rng.dirichlet(np.full(S, 0.7), size=(A, S)) * (rng.random((A, S, S)) < 0.7)
    T[:, np.arange(S), np.arange(S)] += 0.1
    T /= T.sum(axis=2, keepdims=True)
    O = rng.dirichlet(np.ones(Z), size=S) + 0.05
    O /= O.sum(axis=1, keepdims=True)
    prior = rng.dirichlet(np.ones(S))
    actions = [None if rng.random() < 0.2 else int(rng.integers(A)) for _ in range(steps)]
    observations = [None if rng.random() < 0.2 else int(rng.integers(Z)) for _ in range(steps)]
    return prior, T, O, actions, observations


def _steps(O, actions, observations):
    return [(a, None if o is None else O[:, o]) for a, o in zip(actions, observations,
                                                                 strict=True)]


def _check_against_enumeration(f, prior, T, O, actions, observations):
    steps = _steps(O, actions, observations)
    marginals, evidence = enumerate_joint(prior, T, steps)

    result = f.run(actions, observations)
    np.testing.assert_allclose(result.beliefs, filtered_by_enumeration(prior, T, steps),
                               rtol=0, atol=1e-12)
    assert result.log_likelihood == pytest.approx(np.log(evidence), abs=1e-12)
    np.testing.assert_allclose(result.entropy, entropy(jnp.asarray(result.beliefs)), atol=1e-12)

    smoothed = f.smooth(actions, observations)
    np.testing.assert_allclose(smoothed.initial, marginals[0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(smoothed.beliefs, marginals[1:], rtol=0, atol=1e-12)
    assert smoothed.log_likelihood == pytest.approx(np.log(evidence), abs=1e-12)


@settings(max_examples=25, deadline=None)
@given(small_problems())
def test_filter_and_smoother_equal_enumeration(problem):
    prior, T, O, actions, observations = problem
    f = BayesFilter(DenseTransition.from_array(T), TableObservation.from_array(O), prior=prior)
    _check_against_enumeration(f, prior, T, O, actions, observations)


def test_sparse_filter_and_smoother_equal_enumeration():
    # (Not under hypothesis: every sparsity pattern is a new layout shape, a new compile.)
    rng = np.random.default_rng(12)
    S, A, Z = 4, 2, 3
    T = rng.dirichlet(np.ones(S), size=(A, S)) * (rng.random((A, S, S)) < 0.5)
    T[:, np.arange(S), (np.arange(S) + 1) % S] += 0.2
    T /= T.sum(axis=2, keepdims=True)
    O = rng.dirichlet(np.ones(Z), size=S)
    prior = rng.dirichlet(np.ones(S))
    # Two slots: the nodes with more in-edges go through the remainder, in both directions.
    f = BayesFilter(SparseTransition.from_dense(T, slots=2), TableObservation.from_array(O),
                    prior=prior)
    assert f.transition.slots == 2 and f.transition.coo_src.shape[1] > 0
    _check_against_enumeration(f, prior, T, O, [0, 1, None, 1, 0, 0], [2, None, 0, 1, None, 2])


def test_predict_only_and_observation_only_steps():
    rng = np.random.default_rng(0)
    T = rng.dirichlet(np.ones(4), size=(2, 4))
    O = rng.dirichlet(np.ones(3), size=4)
    b = rng.dirichlet(np.ones(4))
    f = BayesFilter(DenseTransition.from_array(T), TableObservation.from_array(O, ["x", "y", "z"]),
                    actions=("left", "right"))
    np.testing.assert_allclose(f.predict(b, "right"), b @ T[1], rtol=1e-13)
    np.testing.assert_allclose(f.observe(b, "y"), b * O[:, 1] / (b @ O[:, 1]), rtol=1e-13)
    both = f.step(b, action=0, observation=2)
    np.testing.assert_allclose(both, f.observe(f.predict(b, "left"), "z"), rtol=1e-13)
    np.testing.assert_allclose(f.step(b), b)     # neither: nothing happens
    # The same steps inside one scan, with a step that has neither.
    run = f.run(["right", None, "left", None], [None, "y", "z", None], belief=b)
    np.testing.assert_allclose(run.beliefs[0], b @ T[1], rtol=1e-13)
    np.testing.assert_allclose(run.beliefs[1], f.observe(b @ T[1], "y"), rtol=1e-13)
    np.testing.assert_allclose(run.beliefs[3], run.beliefs[2])
    assert run.log_evidence[0] == pytest.approx(0.0, abs=1e-14)
    assert run.log_evidence[1] == pytest.approx(np.log((b @ T[1]) @ O[:, 1]), abs=1e-14)
    # No observation at all: a pure prediction run.
    only = f.run([1, 1, 0])
    np.testing.assert_allclose(only.final, f.prior @ T[1] @ T[1] @ T[0], rtol=1e-13)


def test_run_batch_equals_run():
    rng = np.random.default_rng(1)
    T = rng.dirichlet(np.ones(5), size=(3, 5))
    O = rng.dirichlet(np.ones(4), size=(3, 5))
    f = BayesFilter(DenseTransition.from_array(T), TableObservation.from_array(O))
    actions = rng.integers(0, 3, size=(6, 8)).tolist()
    observations = rng.integers(0, 4, size=(6, 8)).tolist()
    observations[2] = [None] * 8        # a sequence without observation borrows a filler
    beliefs = rng.dirichlet(np.ones(5), size=6)
    batch = f.run_batch(actions, observations, beliefs=beliefs)
    for i in range(6):
        one = f.run(actions[i], observations[i], belief=beliefs[i])
        np.testing.assert_allclose(batch.beliefs[i], one.beliefs, rtol=0, atol=1e-14)
        np.testing.assert_allclose(batch.log_evidence[i], one.log_evidence, atol=1e-14)
    kept = f.run_batch(actions, observations, keep_beliefs=False)
    assert kept.beliefs is None and kept.final.shape == (6, 5)


# --------------------------------------------------------------------------- POMDP files


def test_sparse_and_dense_filters_agree_on_hallway():
    pomdp = read_pomdp(shared_path("pomdp/hallway.pomdp"))
    dense = BayesFilter.from_pomdp(pomdp, sparse=False)
    sparse = BayesFilter.from_pomdp(pomdp, sparse=True)
    assert isinstance(dense.transition, DenseTransition)
    # By default the 11%-dense hallway stays dense and the 0.7%-dense sunysb map is sparse.
    assert isinstance(BayesFilter.from_pomdp(pomdp).transition, DenseTransition)
    sunysb = read_pomdp(shared_path("pomdp/sunysb.pomdp"))
    assert isinstance(BayesFilter.from_pomdp(sunysb).transition, SparseTransition)
    np.testing.assert_allclose(sparse.transition.to_dense(), pomdp.T, rtol=0, atol=0)
    rng = np.random.default_rng(2)
    b = pomdp.start
    actions, observations = [], []
    for _ in range(40):
        a = int(rng.integers(pomdp.num_actions))
        pred = b @ pomdp.T[a]
        o = int(np.argmax(pred @ pomdp.O[a]))    # the most likely observation: possible
        b = dense.step(b, a, o)
        actions.append(a)
        observations.append(o)
    d, s = dense.run(actions, observations), sparse.run(actions, observations)
    np.testing.assert_allclose(s.beliefs, d.beliefs, rtol=0, atol=1e-12)
    np.testing.assert_allclose(d.final, b, rtol=0, atol=1e-12)


def _lse(x, axis=None):
    """log Σ exp(x) (scipy's logsumexp costs 0.2 ms a call: 10,000 steps need faster)."""
    m = np.max(x, axis=axis, keepdims=True)
    m = np.where(np.isfinite(m), m, 0)
    return np.squeeze(np.log(np.sum(np.exp(x - m), axis=axis, keepdims=True)) + m, axis=axis)


def _log_space_forward(pomdp, actions, observations):
    """An independent numpy forward recursion carried entirely in log space."""
    log_T, log_O = np.log(pomdp.T), np.log(pomdp.O)
    log_b = np.log(pomdp.start)
    total = 0.0
    for a, o in zip(actions, observations, strict=True):
        log_b = _lse(log_b[:, None] + log_T[a], axis=0) + log_O[a, :, o]
        z = _lse(log_b)
        total += z
        log_b -= z
    return np.exp(log_b), total


def test_ten_thousand_steps_of_hallway2_stay_finite_and_normalised():
    pomdp = read_pomdp(shared_path("pomdp/hallway2.pomdp"))
    f = BayesFilter.from_pomdp(pomdp)
    rng = np.random.default_rng(4)
    from tests.bayesprog.test_dynamic_oracle import simulate

    actions, observations = simulate(pomdp, rng, 1, 10_000)
    with np.errstate(divide="ignore"):
        result = f.run(actions[0].tolist(), observations[0].tolist())
        final, log_likelihood = _log_space_forward(pomdp, actions[0], observations[0])
    assert result.beliefs.shape == (10_000, 92)
    assert np.all(np.isfinite(result.beliefs)) and np.all(result.beliefs >= 0)
    np.testing.assert_allclose(result.beliefs.sum(axis=1), 1.0, rtol=0, atol=1e-12)
    assert np.all(np.isfinite(result.log_evidence)) and np.all(result.log_evidence <= 1e-12)
    assert np.all((result.entropy >= 0) & (result.entropy <= np.log(92) + 1e-12))
    # The evidence of 10,000 steps is far below the float range (≈ -1.5e4 nats), yet exact.
    assert result.log_likelihood < -1000
    assert result.log_likelihood == pytest.approx(log_likelihood, rel=1e-10)
    np.testing.assert_allclose(result.final, final, rtol=0, atol=1e-10)


# --------------------------------------------------------------------------- engine terms


@pytest.fixture(scope="module")
def robot():
    """Three places on a ring; a range reading (Gaussian) and a colour (Table) per place."""
    place = bp.Discrete("Place", ["hall", "door", "desk"])
    rng_ = bp.Real("Range")
    colour = bp.Discrete("Colour", ["red", "blue"])
    means, stds = np.array([0.0, 1.0, 2.0]), np.array([1.0, 0.7, 0.5])
    colours = np.array([[0.9, 0.1], [0.5, 0.5], [0.2, 0.8]])     # [place, colour]
    T = np.array([[[0.8, 0.2, 0.0], [0.0, 0.8, 0.2], [0.2, 0.0, 0.8]],
                  [[0.8, 0.0, 0.2], [0.2, 0.8, 0.0], [0.0, 0.2, 0.8]]])
    terms = [bp.P(rng_, given=place, form=bp.Gaussian(mean=means, std=stds)),
             bp.P(colour, given=place, form=bp.Table(probs=colours.T))]
    f = BayesFilter.from_program(place, T, terms, actions=("cw", "ccw"),
                                 prior=bp.P(place, form=bp.Table(probs=[0.5, 0.3, 0.2])))

    def lik(obs):
        column = ["red", "blue"].index(obs["Colour"])
        return norm.pdf(obs["Range"], means, stds) * colours[:, column]

    return f, T, lik


def test_program_observation_terms_equal_enumeration(robot):
    f, T, lik = robot
    np.testing.assert_allclose(f.prior, [0.5, 0.3, 0.2])
    actions = ["cw", "cw", None, "ccw", "cw"]
    observations = [{"Range": 0.7, "Colour": "blue"}, None, {"Range": 2.1, "Colour": "red"},
                    {"Range": 1.2, "Colour": "red"}, {"Range": -0.3, "Colour": "red"}]
    index = {"cw": 0, "ccw": 1, None: None}
    steps = [(index[a], None if o is None else lik(o)) for a, o in zip(actions, observations,
                                                                        strict=True)]
    marginals, evidence = enumerate_joint(f.prior, T, steps)
    result = f.run(actions, observations)
    np.testing.assert_allclose(result.beliefs, filtered_by_enumeration(f.prior, T, steps),
                               rtol=0, atol=1e-12)
    # log P(S) Uniform is added back: the log evidence is that of the observation terms.
    assert result.log_likelihood == pytest.approx(np.log(evidence), abs=1e-12)
    smoothed = f.smooth(actions, observations)
    np.testing.assert_allclose(smoothed.beliefs, marginals[1:], rtol=0, atol=1e-12)
    b = f.step(f.prior, action="cw", observation=observations[0])
    np.testing.assert_allclose(b, result.beliefs[0], rtol=0, atol=1e-14)


def test_program_with_functional_term_on_a_networkx_map():
    """The thesis's shape: a map graph, a fingerprint-like observation and P = exp(-cost)."""
    graph = nx.cycle_graph(6)
    graph.add_edge(0, 3, weight=3.0)
    place = bp.Discrete("Loc", list(graph.nodes))
    seen = bp.Observation("Seen")
    signature = jnp.array([0.0, 1.0, 2.0, 3.0, 4.0, 5.0])

    def log_p(seen_value, loc):
        return -((seen_value - signature[loc]) ** 2) * 500.0     # very peaked: -1e4 nats

    f = BayesFilter.from_program(place, graph, [bp.P(seen, given=place,
                                                     form=bp.Functional(log_p))])
    T = nx.to_numpy_array(graph, nodelist=list(graph.nodes))
    T /= T.sum(axis=1, keepdims=True)
    np.testing.assert_allclose(f.transition.to_dense()[0], T, rtol=1e-14)
    observations = [{"Seen": 2.1}, {"Seen": 3.4}, {"Seen": 7.0}]
    result = f.run(["move"] * 3, observations)
    # The oracle in log space: the last evidence, e^-2000 or less, underflows float64.
    log_b = np.log(f.prior)
    for t, o in enumerate(observations):
        with np.errstate(divide="ignore"):
            log_b = logsumexp(log_b[:, None] + np.log(T), axis=0)
        log_b = log_b - (o["Seen"] - np.arange(6.0)) ** 2 * 500.0
        z = logsumexp(log_b)
        assert result.log_evidence[t] == pytest.approx(z, rel=1e-12)
        log_b -= z
        np.testing.assert_allclose(result.beliefs[t], np.exp(log_b), rtol=0, atol=1e-12)
    assert result.log_evidence[-1] < -1000


def test_impossible_program_observation_raises():
    place = bp.Discrete("Loc", ["a", "b"])
    seen = bp.Observation("Seen")
    f = BayesFilter.from_program(
        place, np.eye(2), [bp.P(seen, given=place, form=bp.Functional(
            lambda s, loc: jnp.where(loc == s, 0.0, -jnp.inf)))],
        prior=[1.0, 0.0])
    f.step(f.prior, 0, {"Seen": 0})
    with pytest.raises(ZeroEvidenceError, match=r"step 1 \(action 0, observation \{'Seen': 1\}\)"):
        f.run([0, 0], [{"Seen": 0}, {"Seen": 1}])


# --------------------------------------------------------------------------- sparse graphs


def test_networkx_transition_rows_and_nodes_without_out_edges():
    g = nx.DiGraph()
    g.add_weighted_edges_from([("a", "b", 1.0), ("a", "c", 3.0), ("b", "a", 2.0)])
    g.add_node("d")                                   # no out-edge: stays in place
    g.add_edge("c", "c", weight=0.0)                  # only a zero weight: stays too
    t = SparseTransition.from_networkx(g)
    np.testing.assert_allclose(t.to_dense()[0], [[0, 0.25, 0.75, 0], [1, 0, 0, 0],
                                                 [0, 0, 1, 0], [0, 0, 0, 1]])
    u = SparseTransition.from_networkx({"fwd": g, "back": g.reverse()}, weight=None,
                                       nodes=["d", "c", "b", "a"])
    # weight=None: the zero-weight self-loop of c counts 1 like every edge.
    np.testing.assert_allclose(u.to_dense()[1], [[1, 0, 0, 0], [0, 0.5, 0, 0.5], [0, 0, 0, 1],
                                                 [0, 0, 1, 0]])
    undirected = SparseTransition.from_networkx(nx.path_graph(3))
    np.testing.assert_allclose(undirected.to_dense()[0], [[0, 1, 0], [0.5, 0, 0.5], [0, 1, 0]])


@pytest.mark.parametrize("graph_kind", ["random", "star"])
def test_sparse_layout_equals_scipy(graph_kind):
    """Random graphs overflow the padded slots into the remainder; a star puts all of a
    hub's in-edges there."""
    rng = np.random.default_rng(8)
    n = 20_000
    if graph_kind == "random":
        src = np.repeat(np.arange(n), 4)
        dst = rng.integers(0, n, size=src.size)
    else:
        n = 2000       # any size: the hub's n - 1 in-edges never fit the slots
        src, dst = np.arange(1, n), np.zeros(n - 1, dtype=int)
    w = rng.random(src.size) + 0.1
    M = sp.csr_matrix((w, (src, dst)), shape=(n, n))
    t = SparseTransition.from_scipy([M, M.T.tocsr()])
    assert t.coo_src.shape[1] > 0
    rows = np.asarray(M.sum(axis=1)).ravel()
    P = sp.diags(np.where(rows > 0, 1 / np.where(rows > 0, rows, 1), 0)) @ M
    P = P + sp.diags((rows == 0).astype(float))
    b = rng.dirichlet(np.ones(n))
    np.testing.assert_allclose(np.asarray(t.predict(jnp.asarray(b), 0)), P.T @ b, atol=1e-15)
    v = rng.random(n)
    np.testing.assert_allclose(np.asarray(t.pullback(jnp.asarray(v), 0)), P @ v, atol=1e-13)


def test_as_transition_accepts_every_description():
    T = np.array([[0.5, 0.5], [0.0, 1.0]])
    for spec in (T, T[None], DenseTransition.from_array(T), sp.csr_matrix(T), [sp.csr_matrix(T)],
                 nx.from_numpy_array(T, create_using=nx.DiGraph)):
        np.testing.assert_allclose(as_transition(spec).to_dense()[0], T)


def test_sparse_builder_errors():
    with pytest.raises(DataError, match=r"edge 1 \(0 -> 2\) of action 0 has weight -1"):
        SparseTransition.from_edges(3, [([0, 0], [1, 2], [1.0, -1.0])])
    with pytest.raises(DomainError, match=r"dst indices of action 1 must be integers in \[0, 3\)"):
        SparseTransition.from_edges(3, [([0], [1], [1.0]), ([0], [3], [1.0])])
    with pytest.raises(DataError, match=r"out-weights of node 0 under action 0 sum to 0\.5"):
        SparseTransition.from_edges(2, [([0, 1], [1, 0], [0.5, 1.0])], normalize=False)
    g = nx.path_graph(3)
    g.edges[0, 1]["weight"] = "heavy"
    with pytest.raises(DataError, match=r"edge \(0, 1\) of action 'move': weight 'weight'"):
        SparseTransition.from_networkx(g)
    with pytest.raises(DomainError, match="same nodes"):
        SparseTransition.from_networkx({"a": nx.path_graph(3), "b": nx.path_graph(4)})
    with pytest.raises(DataError, match=r"row T\[0, 1, :\] sums to 0.5"):
        DenseTransition.from_array([[1.0, 0.0], [0.25, 0.25]])


# --------------------------------------------------------------------------- bad input


def test_filter_input_errors():
    tiger = read_pomdp(shared_path("pomdp/tiger.95.pomdp"))
    f = BayesFilter.from_pomdp(tiger)
    with pytest.raises(DomainError, match=r"belief must be a vector of 2 probabilities"):
        f.step([1.0], "listen", "tiger-left")
    with pytest.raises(DomainError, match=r"belief sums to 0\.9"):
        f.step([0.5, 0.4], "listen", "tiger-left")
    with pytest.raises(DomainError, match="finite and non-negative"):
        f.step([np.nan, 1.0], "listen", "tiger-left")
    with pytest.raises(DomainError, match="unknown action 'jump'"):
        f.step(tiger.start, "jump", "tiger-left")
    with pytest.raises(DomainError, match="action index 3 is out of range"):
        f.step(tiger.start, 3, "tiger-left")
    with pytest.raises(DomainError, match="unknown observation 'roar'"):
        f.step(tiger.start, "listen", "roar")
    with pytest.raises(DomainError, match="depends on the action"):
        f.observe(tiger.start, "tiger-left")
    with pytest.raises(DomainError, match="2 actions but 3 observations"):
        f.run(["listen", "listen"], [0, 1, 0])
    with pytest.raises(DomainError, match="at least one step"):
        f.run([], [])
    with pytest.raises(DomainError, match="one length"):
        f.run_batch([[0], [0, 0]], [[0], [0, 0]])
    with pytest.raises(DomainError, match="the observation model has 3 states"):
        BayesFilter(f.transition, TableObservation.from_array(np.ones((3, 1))))
    with pytest.raises(DomainError, match="prior sums to 2"):
        BayesFilter(f.transition, f.observation, prior=[1.0, 1.0])


def test_non_finite_likelihood_is_not_a_zero_evidence():
    model = LogLikelihoodObservation(lambda params, x: jnp.full(2, jnp.nan) * x, None, 2)
    f = BayesFilter(DenseTransition.from_array(np.eye(2)), model)
    with pytest.raises(DomainError, match=r"this step .* non-finite likelihood"):
        f.step(f.prior, 0, 1.0)
    with pytest.raises(DomainError, match=r"step 7 .* non-finite likelihood"):
        f.step(f.prior, 0, 1.0, index=7)
    with pytest.raises(DomainError, match=r"step 2 .* non-finite likelihood"):
        f.run([0, 0, 0], [None, None, 1.0])


def test_float32_without_x64():
    hallway = read_pomdp(shared_path("pomdp/hallway.pomdp"))
    from tests.bayesprog.test_dynamic_oracle import simulate

    actions, observations = simulate(hallway, np.random.default_rng(9), 1, 100)
    expected = BayesFilter.from_pomdp(hallway).run(actions[0].tolist(),
                                                   observations[0].tolist())
    with jax.enable_x64(False):
        f = BayesFilter.from_pomdp(hallway, sparse=False)
        sparse = BayesFilter.from_pomdp(hallway, sparse=True)
        result = f.run(actions[0].tolist(), observations[0].tolist())
        result_sparse = sparse.run(actions[0].tolist(), observations[0].tolist())
        step = f.step(hallway.start, int(actions[0, 0]), int(observations[0, 0]))
    for r in (result, result_sparse):
        assert r.beliefs.dtype == np.float32
        np.testing.assert_allclose(r.beliefs, expected.beliefs, rtol=0, atol=2e-4)
        assert r.log_likelihood == pytest.approx(expected.log_likelihood, rel=1e-4)
    np.testing.assert_allclose(step, expected.beliefs[0], atol=1e-5)


def test_public_api_of_the_issue():
    pomdp = bp.read_pomdp(shared_path("pomdp/tiger.95.pomdp"))
    f = bp.BayesFilter.from_pomdp(pomdp)
    b1 = f.step(pomdp.start, action="listen", observation="tiger-left")
    assert isinstance(b1, np.ndarray)
    # Bayes by hand: 0.5·0.85 / (0.5·0.85 + 0.5·0.15).
    np.testing.assert_allclose(b1, [0.85, 0.15], rtol=1e-14)
    np.testing.assert_array_equal(f.step(b1, action=0, observation=0),
                                  f.step(b1, action="listen", observation="tiger-left"))


@pytest.mark.parametrize("method", ["run", "smooth"])
def test_a_bad_input_in_a_sequence_names_its_step(method):
    f = BayesFilter.from_pomdp(read_pomdp(shared_path("pomdp/tiger.95.pomdp")))
    actions, observations = ["listen"] * 10, ["tiger-left"] * 10
    with pytest.raises(DomainError, match="step 3: unknown action 'jump'"):
        getattr(f, method)([*actions[:3], "jump", *actions[4:]], observations)
    with pytest.raises(DomainError, match="step 5: unknown observation 'roar'"):
        getattr(f, method)(actions, [*observations[:5], "roar", *observations[6:]])
    with pytest.raises(DomainError, match="step 4: unknown action 'jump'"):
        f.step(f.prior, "jump", "tiger-left", index=4)
