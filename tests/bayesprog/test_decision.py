"""Decisions on a belief, against brute force: policy enumeration and observation sums."""

from __future__ import annotations

import itertools

import numpy as np
import pomdp_py
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from bayesprog.decision import (
    expected_entropy,
    min_entropy_action,
    most_likely_state_action,
    qmdp_action,
    qmdp_values,
    value_iteration,
)
from bayesprog.errors import DomainError
from bayesprog.pomdp_format import read_pomdp
from bayesprog.transitions import SparseTransition
from tests.bayesprog.test_dynamic_oracle import ArrayObservationModel, ArrayTransitionModel
from tests.conftest import shared_path


def optimal_values_by_policy_enumeration(T, r, discount):
    """max over every deterministic stationary policy π of V_π = (I - γ T_π)^-1 r_π.

    An MDP has a deterministic stationary policy optimal in every state at once, so the
    element-wise maximum is V*; Q* = r + γ T V*.
    """
    A, S, _ = T.shape
    best = np.full(S, -np.inf)
    for policy in itertools.product(range(A), repeat=S):
        T_pi = T[list(policy), np.arange(S)]
        r_pi = r[list(policy), np.arange(S)]
        best = np.maximum(best, np.linalg.solve(np.eye(S) - discount * T_pi, r_pi))
    return r + discount * T @ best, best


@pytest.fixture(scope="module")
def tiger():
    return read_pomdp(shared_path("pomdp/tiger.95.pomdp"))


def test_value_iteration_on_tiger_equals_policy_enumeration(tiger):
    r = tiger.expected_reward()
    Q, V = value_iteration(tiger.T, r, tiger.discount)
    Q_bf, V_bf = optimal_values_by_policy_enumeration(tiger.T, r, tiger.discount)
    np.testing.assert_allclose(V, V_bf, rtol=0, atol=1e-8)
    np.testing.assert_allclose(Q, Q_bf, rtol=0, atol=1e-8)
    # Knowing the state, open the other door: 10 now, then the uniform reset.
    assert np.argmax(Q[:, 0]) == 2 and np.argmax(Q[:, 1]) == 1


@st.composite
def small_mdps(draw):
    # Few shapes, so that the compiled iteration is reused across examples.
    S, A = draw(st.sampled_from([(1, 1), (3, 2), (4, 3)]))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    T = rng.dirichlet(np.full(S, 0.5), size=(A, S))
    r = rng.normal(size=(A, S)) * 10
    return T, r, draw(st.floats(0.0, 0.95))


@settings(max_examples=25, deadline=None)
@given(small_mdps())
def test_value_iteration_equals_policy_enumeration(mdp):
    T, r, discount = mdp
    Q, V = value_iteration(T, r, discount)
    Q_bf, V_bf = optimal_values_by_policy_enumeration(T, r, discount)
    np.testing.assert_allclose(V, V_bf, rtol=0, atol=1e-7)
    np.testing.assert_allclose(Q, Q_bf, rtol=0, atol=1e-7)


def test_value_iteration_on_a_sparse_transition_equals_dense(tiger):
    hallway = read_pomdp(shared_path("pomdp/hallway.pomdp"))
    r = hallway.expected_reward()
    Q_dense, _ = value_iteration(hallway.T, r, hallway.discount)
    sparse = SparseTransition.from_dense(hallway.T, tolerance=1e-5)
    Q_sparse, _ = value_iteration(sparse, r, hallway.discount)
    np.testing.assert_allclose(Q_sparse, Q_dense, rtol=0, atol=1e-9)
    # The fixed point: Q = r + γ T max_a Q.
    np.testing.assert_allclose(Q_dense, r + hallway.discount * hallway.T @ Q_dense.max(0),
                               rtol=0, atol=1e-8)


def test_qmdp_and_most_likely_state_actions_by_hand(tiger):
    Q, _ = value_iteration(tiger.T, tiger.expected_reward(), tiger.discount)
    for belief in ([0.5, 0.5], [0.9, 0.1], [0.2, 0.8], [1.0, 0.0]):
        values = [sum(p * Q[a, s] for s, p in enumerate(belief)) for a in range(3)]
        np.testing.assert_allclose(qmdp_values(belief, Q), values, rtol=1e-12)
        assert qmdp_action(belief, Q) == int(np.argmax(values))
        s_star = int(np.argmax(belief))
        assert most_likely_state_action(belief, Q) == int(np.argmax(Q[:, s_star]))
    # By hand: V* = 10 + γ V* = 200 in both states, Q(listen) = -1 + γ·200 = 189, and at
    # the uniform belief opening a door is worth (90 + 200) / 2 = 145 < 189: QMDP listens.
    np.testing.assert_allclose(Q, [[189, 189], [90, 200], [200, 90]], rtol=0, atol=1e-8)
    assert qmdp_action([0.5, 0.5], Q) == 0
    assert most_likely_state_action([0.9, 0.1], Q) == 2


def brute_force_expected_entropy(pomdp, belief):
    """Σ_o P(o | b, a) H(b'_{a,o}) with b' from pomdp_py's histogram update."""
    tm, om = ArrayTransitionModel(pomdp.T), ArrayObservationModel(pomdp.O)
    S = pomdp.num_states
    out = []
    for a in range(pomdp.num_actions):
        total = 0.0
        for o in range(pomdp.num_observations):
            p_o = sum(pomdp.O[a, s2, o] * sum(pomdp.T[a, s, s2] * belief[s] for s in range(S))
                      for s2 in range(S))
            if p_o == 0:
                continue
            h = pomdp_py.Histogram({s: float(belief[s]) for s in range(S)})
            post = pomdp_py.update_histogram_belief(h, a, o, om, tm)
            p = np.array([post[s] for s in range(S)])
            total += p_o * -sum(x * np.log(x) for x in p if x > 0)
        out.append(total)
    return np.array(out)


def test_expected_entropy_on_tiger_equals_brute_force(tiger):
    for belief in ([0.5, 0.5], [0.85, 0.15], [0.03, 0.97]):
        np.testing.assert_allclose(expected_entropy(belief, tiger.T, tiger.O),
                                   brute_force_expected_entropy(tiger, np.array(belief)),
                                   rtol=0, atol=1e-12)
    # Listening is the only informative action; opening a door resets to uniform.
    np.testing.assert_allclose(expected_entropy([0.5, 0.5], tiger.T, tiger.O)[1:], np.log(2))
    assert min_entropy_action([0.5, 0.5], tiger.T, tiger.O) == 0


def test_expected_entropy_on_hallway_dense_and_sparse():
    hallway = read_pomdp(shared_path("pomdp/mini-hall2.pomdp"))
    rng = np.random.default_rng(5)
    belief = rng.dirichlet(np.ones(hallway.num_states))
    expected = brute_force_expected_entropy(hallway, belief)
    np.testing.assert_allclose(expected_entropy(belief, hallway.T, hallway.O), expected,
                               rtol=0, atol=1e-12)
    sparse = SparseTransition.from_dense(hallway.T, tolerance=1e-5)
    np.testing.assert_allclose(expected_entropy(belief, sparse, hallway.O), expected,
                               rtol=0, atol=1e-12)
    assert min_entropy_action(belief, sparse, hallway.O) == int(np.argmin(expected))


def test_bad_decision_input(tiger):
    Q, _ = value_iteration(tiger.T, tiger.expected_reward(), tiger.discount)
    with pytest.raises(DomainError, match="discount in"):
        value_iteration(tiger.T, tiger.expected_reward(), 1.0)
    with pytest.raises(DomainError, match="shape"):
        value_iteration(tiger.T, np.zeros((2, 2)), 0.9)
    with pytest.raises(DomainError, match="did not converge"):
        value_iteration(tiger.T, tiger.expected_reward(), 0.999, max_iterations=5)
    with pytest.raises(DomainError, match="sum to one"):
        qmdp_action([0.5, 0.6], Q)
    with pytest.raises(DomainError, match="vector of 2"):
        most_likely_state_action([1.0], Q)
    with pytest.raises(DomainError, match="observation table"):
        expected_entropy([0.5, 0.5], tiger.T, np.ones((3, 3, 2)))
