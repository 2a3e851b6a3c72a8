"""The POMDP belief update checked against pomdp_py's histogram belief update.

For tiger.95, hallway and hallway2: 200 sequences of 50 steps with random actions and
observations sampled from the model (a simulated true state), so that every observation
is possible; every one of the 10,000 updates per problem is compared with
``pomdp_py.update_histogram_belief`` to 1e-9.  Separately, sequences that end in an
observation of probability zero must raise ZeroEvidenceError (pomdp_py returns an all-zero
histogram there).

pomdp_py loops over states in Python (≈2-3 ms per hallway2 update, ~30 s of CPU for the
30,000 updates), so the oracle runs in two spawned worker processes, all problems
submitted at once when the module starts, through the light module
:mod:`tests.bayesprog.test_dynamic_oracle` (no JAX to import in the workers).
"""

from __future__ import annotations

import multiprocessing
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest

import bayesprog.dynamic as dynamic
from bayesprog.dynamic import BayesFilter
from bayesprog.errors import ZeroEvidenceError
from bayesprog.pomdp_format import read_pomdp
from tests.bayesprog.test_dynamic_oracle import pomdp_py_beliefs, simulate
from tests.conftest import shared_path

SEQUENCES, STEPS = 200, 50


ORACLE_PROBLEMS = ("tiger.95", "hallway", "hallway2")


@pytest.fixture(scope="module")
def oracle():
    """All of pomdp_py's 3 x 10,000 updates, submitted at once to two spawned workers
    (spawn, not fork: the parent runs JAX's threads, which do not survive a fork)."""
    pomdps = {name: read_pomdp(shared_path(f"pomdp/{name}.pomdp")) for name in ORACLE_PROBLEMS}
    rng = np.random.default_rng(20240611)
    sequences = {name: simulate(p, rng, SEQUENCES, STEPS) for name, p in pomdps.items()}
    spawn = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=2, mp_context=spawn) as pool:
        futures = {
            name: [pool.submit(pomdp_py_beliefs, p.T, p.O, p.start, sequences[name][0][chunk],
                               sequences[name][1][chunk])
                   for chunk in np.array_split(np.arange(SEQUENCES), 4)]
            for name, p in pomdps.items()}
        yield pomdps, sequences, futures


@pytest.mark.parametrize("name", ORACLE_PROBLEMS)
def test_belief_updates_equal_pomdp_py(name, oracle):
    pomdps, sequences, futures = oracle
    pomdp = pomdps[name]
    actions, observations = sequences[name]
    f = BayesFilter.from_pomdp(pomdp)
    ours = f.run_batch(actions.tolist(), observations.tolist())
    expected = np.concatenate([fut.result() for fut in futures[name]])

    assert expected.shape == ours.beliefs.shape == (SEQUENCES, STEPS, pomdp.num_states)
    assert np.all(np.isfinite(ours.beliefs))
    np.testing.assert_allclose(ours.beliefs.sum(axis=2), 1.0, atol=1e-12)
    assert np.max(np.abs(ours.beliefs - expected)) <= 1e-9
    # pomdp_py's normaliser is P(o | a, b): check our log evidence on the first step.
    pred = pomdp.start @ pomdp.T[actions[:, 0]]
    p_obs = np.einsum("bs,bs->b", pred, pomdp.O[actions[:, 0], :, observations[:, 0]])
    np.testing.assert_allclose(ours.log_evidence[:, 0], np.log(p_obs), rtol=0, atol=1e-12)


def impossible_observation(pomdp, belief, action):
    """An observation o with P(o | a, belief) = 0 exactly, or None."""
    p_obs = (belief @ pomdp.T[action]) @ pomdp.O[action]
    zero = np.flatnonzero(p_obs == 0)
    return int(zero[0]) if zero.size else None


@pytest.mark.parametrize("name", ["hallway", "hallway2"])
def test_impossible_observation_raises_zero_evidence(name):
    pomdp = read_pomdp(shared_path(f"pomdp/{name}.pomdp"))
    f = BayesFilter.from_pomdp(pomdp)
    rng = np.random.default_rng(7)
    actions, observations = simulate(pomdp, rng, 20, 12)
    checked = 0
    for acts, obs in zip(actions, observations, strict=True):
        prefix = f.run(acts[:-1].tolist(), obs[:-1].tolist())
        bad = impossible_observation(pomdp, prefix.final, int(acts[-1]))
        if bad is None:
            continue
        obs = obs.copy()
        obs[-1] = bad
        last = len(acts) - 1
        with pytest.raises(ZeroEvidenceError, match=rf"step {last} \(action") as info:
            f.run(acts.tolist(), obs.tolist())
        assert repr(pomdp.observations[bad]) in str(info.value)
        assert info.value.terms[0] == f"step {last}"
        with pytest.raises(ZeroEvidenceError, match=f"step {last} \\(action"):
            f.step(prefix.final, action=int(acts[-1]), observation=bad, index=last)
        # pomdp_py agrees that the evidence is zero: its unnormalised histogram is all 0.
        assert np.all(pomdp_py_beliefs(pomdp.T, pomdp.O, prefix.final, [acts[-1:]],
                                       [obs[-1:]]) == 0)
        checked += 1
    assert checked >= 5


def test_batch_names_the_failing_sequence():
    pomdp = read_pomdp(shared_path("pomdp/hallway.pomdp"))
    f = BayesFilter.from_pomdp(pomdp)
    rng = np.random.default_rng(3)
    actions, observations = simulate(pomdp, rng, 4, 6)
    for i in range(4):
        prefix = f.run(actions[i, :-1].tolist(), observations[i, :-1].tolist())
        bad = impossible_observation(pomdp, prefix.final, int(actions[i, -1]))
        if bad is not None:
            break
    assert bad is not None
    observations[i, -1] = bad
    with pytest.raises(ZeroEvidenceError, match=rf"sequence {i}, step 5"):
        f.run_batch(actions.tolist(), observations.tolist())


def test_step_equals_run_on_hallway2():
    pomdp = read_pomdp(shared_path("pomdp/hallway2.pomdp"))
    f = BayesFilter.from_pomdp(pomdp)
    actions, observations = simulate(pomdp, np.random.default_rng(11), 1, 30)
    result = f.run(actions[0].tolist(), observations[0].tolist())
    belief = pomdp.start
    for t, (a, o) in enumerate(zip(actions[0], observations[0], strict=True)):
        # Names and indices are interchangeable.
        belief = f.step(belief, action=pomdp.actions[a], observation=pomdp.observations[o])
        np.testing.assert_allclose(belief, result.beliefs[t], rtol=0, atol=1e-13)
    assert dynamic.entropy(belief) == pytest.approx(result.entropy[-1], abs=1e-12)
