"""pomdp_py as the oracle of the belief update: its models over the parsed arrays.

The models are exactly the arrays of a ``.pomdp`` file, with pomdp_py's conventions:
``TransitionModel.probability(s', s, a)`` is ``T[a, s, s']`` and
``ObservationModel.probability(o, s', a)`` is ``O[a, s', o]`` (states, actions and
observations as indices).  This module imports only numpy and pomdp_py, so that the
worker processes of :mod:`tests.bayesprog.test_dynamic_pomdp_py` start quickly; its test
checks the adapters' argument order against Bayes' rule by hand.
"""

from __future__ import annotations

import numpy as np
import pomdp_py


class ArrayTransitionModel(pomdp_py.TransitionModel):
    """pomdp_py's T(s' | s, a) read from ``T[a, s, s']`` (states and actions as indices)."""

    def __init__(self, T: np.ndarray) -> None:
        self.T = T.tolist()

    def probability(self, next_state, state, action):
        return self.T[action][state][next_state]


class ArrayObservationModel(pomdp_py.ObservationModel):
    """pomdp_py's O(o | s', a) read from ``O[a, s', o]``."""

    def __init__(self, O: np.ndarray) -> None:
        self.O = O.tolist()

    def probability(self, observation, next_state, action):
        return self.O[action][next_state][observation]


def pomdp_py_beliefs(T, O, start, actions, observations) -> np.ndarray:
    """Beliefs ``(B, steps, S)`` from ``pomdp_py.update_histogram_belief``, step by step."""
    tm, om = ArrayTransitionModel(T), ArrayObservationModel(O)
    states = range(len(start))
    out = np.empty((len(actions), len(actions[0]), len(start)))
    for i, (acts, obs) in enumerate(zip(actions, observations, strict=True)):
        belief = pomdp_py.Histogram({s: float(start[s]) for s in states})
        for t, (a, o) in enumerate(zip(acts, obs, strict=True)):
            belief = pomdp_py.update_histogram_belief(belief, int(a), int(o), om, tm)
            out[i, t] = [belief[s] for s in states]
    return out


def simulate(pomdp, rng, sequences: int, steps: int):
    """Random actions; states and observations sampled from T and O."""
    S, A, Z = pomdp.num_states, pomdp.num_actions, pomdp.num_observations
    cum_T, cum_O = np.cumsum(pomdp.T, axis=2), np.cumsum(pomdp.O, axis=2)
    actions = rng.integers(0, A, size=(sequences, steps))
    observations = np.empty((sequences, steps), dtype=np.int64)
    state = np.minimum(np.searchsorted(np.cumsum(pomdp.start), rng.random(sequences)), S - 1)
    for t in range(steps):
        a = actions[:, t]
        # Comparing against the row's total keeps the file's 1e-6 rounding out of the draw.
        u = rng.random(sequences) * cum_T[a, state, -1]
        state = np.minimum((cum_T[a, state] < u[:, None]).sum(axis=1), S - 1)
        u = rng.random(sequences) * cum_O[a, state, -1]
        observations[:, t] = np.minimum((cum_O[a, state] < u[:, None]).sum(axis=1), Z - 1)
    return actions, observations


def test_adapters_follow_pomdp_py_conventions():
    # Asymmetric T and O, so that a swapped argument would change the answer.
    T = np.array([[[0.9, 0.1], [0.3, 0.7]]])          # T[a, s, s']
    O = np.array([[[0.2, 0.8], [0.6, 0.4]]])          # O[a, s', o]
    belief = np.array([0.25, 0.75])
    # By hand: predicted = [0.25·0.9 + 0.75·0.3, 0.25·0.1 + 0.75·0.7] = [0.45, 0.55];
    # observing o = 1: [0.45·0.8, 0.55·0.4] = [0.36, 0.22] / 0.58.
    out = pomdp_py_beliefs(T, O, belief, [[0]], [[1]])
    np.testing.assert_allclose(out[0, 0], [0.36 / 0.58, 0.22 / 0.58], rtol=1e-14)
    # An impossible observation: pomdp_py leaves the histogram unnormalised, all zero.
    O0 = np.array([[[1.0, 0.0], [1.0, 0.0]]])
    assert np.all(pomdp_py_beliefs(T, O0, belief, [[0]], [[1]]) == 0)
