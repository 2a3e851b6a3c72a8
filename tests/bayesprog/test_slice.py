"""One-slice dynamic programs compiled into filters (BayesFilter.from_slice) against the
engine's exact answer of the same program and against enumeration."""

from __future__ import annotations

from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import bayesprog as bp
from bayesprog.errors import DomainError, SpecError
from bayesprog.filtering import Resetting, reset_mass

RNG = np.random.default_rng(0)
N = 5
T = RNG.dirichlet(np.ones(N), size=(2, N))  # two actions


def _constant(value):
    return jnp.zeros(())


def slice_program(transition, observation, *, action=None, reset=None, encode=None):
    belief, s_prev, s = bp.Observation("SE"), bp.Discrete("Sp", list(range(N))), \
        bp.Discrete("S", list(range(N)))
    a = action or bp.Observation("A")
    o = bp.Observation("O", encode=encode)
    variables, terms, given = [belief, a], [bp.P(belief, form=bp.Functional(_constant)),
                                            bp.P(a, form=bp.Functional(_constant))], (s_prev, a)
    if reset is not None:
        r = bp.Observation("R")
        variables.append(r)
        terms.append(bp.P(r, form=reset))
        given = (s_prev, a, r)
    return bp.Program([*variables, s_prev, s, o],
                      [*terms, bp.P(s_prev, given=belief, form=bp.PriorBelief()),
                       bp.P(s, given=given, form=transition), bp.P(o, given=s, form=observation)])


def test_a_slice_filter_answers_as_the_program_and_enumeration():
    action = bp.Discrete("A", ["left", "right"])
    program = slice_program(bp.TransitionKernel(bp.DenseTransition.from_array(T)),
                            bp.LikelihoodVector(), action=action)
    f = bp.BayesFilter.from_slice(program)
    assert f.actions == ("left", "right") and f.action_space == "index"
    assert f._host is not None  # dense table and a vector observation: the host step
    question = program.ask("S", known=["SE", "A", "O"])
    b = RNG.dirichlet(np.ones(N))
    for name, index in (("left", 0), ("right", 1)):
        scores = RNG.normal(size=N)
        expected = (b @ T[index]) * np.exp(scores)
        expected /= expected.sum()
        np.testing.assert_allclose(f.step(b, name, scores, encoded=True), expected, atol=1e-12)
        np.testing.assert_allclose(question({"SE": b, "A": name, "O": scores}).probs,
                                   expected, atol=1e-12)


def test_a_vector_observation_is_encoded_by_its_variable_and_gathered_by_state():
    index = np.array([0, 0, 1, 2, 2])
    program = slice_program(bp.TransitionKernel(bp.SparseTransition.from_dense(T)),
                            bp.LikelihoodVector(index=index, scale=2.0),
                            encode=lambda reading: np.asarray(reading, float) - 1.0)
    f = bp.BayesFilter.from_slice(program)
    b = RNG.dirichlet(np.ones(N))
    expected = (b @ T[1]) * np.exp(2.0 * (np.array([3.0, 1.0, 0.5]) - 1.0)[index])
    np.testing.assert_allclose(f.step(b, 1, [3.0, 1.0, 0.5]), expected / expected.sum(),
                               atol=1e-12)
    run = f.run([1, 1], [[3.0, 1.0, 0.5], [0.0, 0.0, 2.0]], belief=b)
    np.testing.assert_allclose(run.beliefs[0], expected / expected.sum(), atol=1e-12)
    with pytest.raises(DomainError, match=r"step 1: .*3 scores"):
        f.run([1, 1], [[3.0, 1.0, 0.5], [0.0, 2.0]], belief=b)


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Drift:
    """A kernel whose action is a distance: move one state right with 1 − exp(−d)."""

    num_states: int = field(default=5, metadata={"static": True})

    def predict(self, belief, distance):
        p = 1.0 - jnp.exp(-jnp.abs(distance))
        return (1 - p) * belief + p * jnp.roll(belief, 1)

    def pullback(self, values, distance):
        p = 1.0 - jnp.exp(-jnp.abs(distance))
        return (1 - p) * values + p * jnp.roll(values, -1)


def test_a_kernel_of_real_actions_and_sensor_resetting():
    arrival = np.full(N, 1 / N)
    program = slice_program(bp.TransitionKernel(Drift(), reset_to=arrival),
                            bp.LikelihoodVector(), reset=bp.SensorResetting(2.0, 0.5))
    assert "P(S | Sp A R)" in program.decomposition_string()
    f = bp.BayesFilter.from_slice(program)
    assert f.action_space == "value" and f.reset is not None
    question = program.ask("S", known=["SE", "A", "R", "O"])
    b = np.array([0.96, 0.01, 0.01, 0.01, 0.01])
    for scores in (np.array([0.0, -1, -2, -3, -4]), np.array([-8.0, -8, -8, 0, -8])):
        d = 0.7
        p = 1 - np.exp(-d)
        predicted = (1 - p) * b + p * np.roll(b, 1)
        lik = np.exp(scores)
        post = predicted * lik / (predicted @ lik)
        lost = np.log(lik.max()) - np.log(predicted @ lik) > 2.0
        expected = 0.5 * post + 0.5 * lik * arrival / (lik @ arrival) if lost else post
        got = f.step(b, d, scores, encoded=True)
        np.testing.assert_allclose(got, expected, atol=1e-12)
        r = float(reset_mass(jnp.asarray(predicted), jnp.asarray(lik / lik.max()),
                             Resetting(jnp.asarray(2.0), jnp.asarray(0.5), jnp.asarray(arrival))))
        assert (r > 0) == lost
        np.testing.assert_allclose(question({"SE": b, "A": d, "R": r, "O": scores}).probs,
                                   expected, atol=1e-12)
        np.testing.assert_allclose(f.run([d], [scores], belief=b, encoded=True).beliefs[0],
                                   expected, atol=1e-12)
    with pytest.raises(DomainError, match="smoothing is not defined with sensor resetting"):
        f.smooth([0.7], [scores], encoded=True)
    with pytest.raises(DomainError, match="step 3: action"):
        f.step(b, float("inf"), scores, encoded=True, index=3)


def test_slices_that_miss_a_role_are_refused():
    good = bp.TransitionKernel(bp.DenseTransition.from_array(T))
    s_prev, s = bp.Discrete("Sp", list(range(N))), bp.Discrete("S", list(range(N)))
    o, a = bp.Observation("O"), bp.Observation("A")
    no_belief = bp.Program([a, s_prev, s, o], [
        bp.P(a, form=bp.Functional(_constant)), bp.P(s_prev, form=bp.Uniform()),
        bp.P(s, given=(s_prev, a), form=good), bp.P(o, given=s, form=bp.LikelihoodVector())])
    with pytest.raises(SpecError, match="PriorBelief"):
        bp.BayesFilter.from_slice(no_belief)
    bad_reset = slice_program(bp.TransitionKernel(Drift(), reset_to=np.full(N, 0.2)),
                              bp.LikelihoodVector(), reset=bp.Functional(_constant))
    with pytest.raises(SpecError, match="SensorResetting"):
        bp.BayesFilter.from_slice(bad_reset)
    with pytest.raises(bp.FormError, match="probability vector"):
        slice_program(bp.TransitionKernel(Drift(), reset_to=np.ones(N)), bp.LikelihoodVector(),
                      reset=bp.SensorResetting())


def test_any_observation_form_is_compiled_by_the_engine():
    o_values = ["dark", "light"]
    table = RNG.dirichlet(np.ones(2), size=N)
    belief, s_prev, s = bp.Observation("SE"), bp.Discrete("Sp", list(range(N))), \
        bp.Discrete("S", list(range(N)))
    a, o = bp.Observation("A"), bp.Discrete("O", o_values)
    program = bp.Program([belief, a, s_prev, s, o], [
        bp.P(belief, form=bp.Functional(_constant)), bp.P(a, form=bp.Functional(_constant)),
        bp.P(s_prev, given=belief, form=bp.PriorBelief()),
        bp.P(s, given=(s_prev, a), form=bp.TransitionKernel(bp.DenseTransition.from_array(T))),
        bp.P(o, given=s, form=bp.Table(probs=table.T))])
    f = bp.BayesFilter.from_slice(program)
    b = RNG.dirichlet(np.ones(N))
    expected = (b @ T[0]) * table[:, 1]
    np.testing.assert_allclose(f.step(b, 0, {"O": "light"}), expected / expected.sum(),
                               atol=1e-12)
