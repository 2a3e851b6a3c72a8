"""Compiling a one-slice dynamic program into the parts of a Bayes filter.

A slice ``P(SE) P(A…) P(S_prev | SE) P(S | S_prev A… [R]) [P(R)] Π_k P(O_k | S)`` is
written with the forms of :mod:`bayesprog.forms.slice`; :func:`compile_slice` finds the
roles of its variables from those forms (not from their names) and returns what
:meth:`bayesprog.dynamic.BayesFilter.from_slice` builds the filter from.  Any term that
fits none of the roles is refused with a message naming it.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, NamedTuple

import jax.numpy as jnp
import numpy as np

from bayesprog.errors import DomainError, SpecError
from bayesprog.filtering import Resetting
from bayesprog.forms.slice import LikelihoodVector, PriorBelief, SensorResetting, TransitionKernel
from bayesprog.observations import LogLikelihoodObservation, VectorObservation
from bayesprog.variables import Discrete

__all__ = ["SliceParts", "compile_slice", "observation_question"]


class SliceParts(NamedTuple):
    """The filter of a slice: its transition kernel, observation model, state names, action
    names (empty for a value action space), sensor resetting (or None), action space, and
    the names of the variables in each role."""

    transition: Any
    observation: Any
    states: tuple
    actions: tuple
    reset: Resetting | None
    action_space: str
    roles: dict[str, Any]


def _single(matches: list, what: str, program) -> Any:
    if len(matches) != 1:
        raise SpecError(f"program {program.name or ''!r}: a slice needs exactly one {what} "
                        f"term, found {len(matches)}")
    return matches[0]


def compile_slice(program) -> SliceParts:
    """The parts of the filter that answers ``program``'s question P(S | SE A… O…) step by
    step (see :meth:`bayesprog.dynamic.BayesFilter.from_slice`)."""
    terms = list(program.terms)
    belief_term = _single([t for t in terms if isinstance(t.form, PriorBelief)],
                          "PriorBelief P(S_prev | SE)", program)
    move = _single([t for t in terms if isinstance(t.form, TransitionKernel)],
                   "TransitionKernel P(S | S_prev A…)", program)
    previous, belief = belief_term.left[0], belief_term.given[0]
    state = move.left[0]
    if move.given[0] != previous:
        raise SpecError(f"term {move.label}: the transition's first right variable must be "
                        f"the previous state {previous} of {belief_term.label}")
    action_names = list(move.given[1:])
    reset = None
    used = {id(belief_term), id(move)}
    if move.form.reset_to is not None:
        mass = action_names.pop()
        rule = program.terms[program.defining_term(mass)]
        if not isinstance(rule.form, SensorResetting):
            raise SpecError(f"term {rule.label}: the reset mass {mass} of {move.label} must be "
                            "chosen by a SensorResetting form")
        dtype = jnp.result_type(float)
        reset = Resetting(jnp.asarray(rule.form.threshold, dtype),
                          jnp.asarray(rule.form.mix, dtype),
                          jnp.asarray(np.asarray(move.form.reset_to), dtype))
        used.add(id(rule))
    observed = [t for t in terms if tuple(t.given) == (state,) and id(t) not in used]
    if not observed:
        raise SpecError(f"program {program.name or ''!r}: a slice needs at least one "
                        f"observation term P(O | {state})")
    used |= {id(t) for t in observed}
    roles = {"belief": belief, "previous": previous, "state": state,
             "actions": tuple(action_names), "observations": tuple(n for t in observed
                                                                  for n in t.left)}
    if reset is not None:
        roles["reset"] = move.given[-1]
    for t in terms:
        if id(t) not in used and t.given:
            raise SpecError(f"term {t.label} fits no role of a slice (the belief, the move, "
                            "the reset mass, an observation of the state, or a constant term "
                            "of a Known variable)")
    state_var = program.variable(state)
    n = state_var.size
    kernel = move.form.kernel
    if len(observed) == 1 and isinstance(observed[0].form, LikelihoodVector):
        form = observed[0].form
        variable = program.variable(observed[0].left[0])
        observation = VectorObservation.over(n, form.indices(n), float(form.scale),
                                             variable.encode)
    else:
        observation = observation_question(
            state_var, observed, [program.variable(v) for t in observed for v in t.left])
    # a kernel with a finite set of actions (a dense or sparse table) takes an index: the
    # value of a Discrete action variable, or an index given as the action's value
    indexed = hasattr(kernel, "num_actions")
    actions: tuple = ()
    if len(action_names) > 1 and indexed:
        raise SpecError(f"term {move.label}: a kernel with num_actions takes one action "
                        "variable")
    if indexed:
        variable = program.variable(action_names[0]) if action_names else None
        actions = (tuple(variable.values) if isinstance(variable, Discrete)
                   else tuple(range(kernel.num_actions)))
        if len(actions) != kernel.num_actions:
            raise SpecError(f"term {move.label}: {len(actions)} action values for a kernel "
                            f"with {kernel.num_actions} actions")
    action_space = "index" if indexed else "value"
    return SliceParts(kernel, observation, tuple(state_var.axis_values), actions or None,
                      reset, action_space, roles)


def observation_question(state, terms: list, variables: Sequence = ()
                         ) -> LogLikelihoodObservation:
    """The observation model of the terms P(O_k | S): the question P(S | O…) of the program
    ``[P(S, Uniform), *terms]``, whose log joint plus log |S| is log Π_k P(o_k | s); a
    step's observation is the dict of Known values ``{"O": value, ...}``."""
    from bayesprog.description import P, Program
    from bayesprog.forms import Uniform

    if not terms:
        raise DomainError("a dynamic program needs at least one observation term "
                          "(use a TableObservation of ones for a pure prediction model)")
    declared = {state.name: state}
    for v in (*variables, *(v for t in terms for v in getattr(t, "declared", ()))):
        declared.setdefault(v.name, v)
    program = Program(list(declared.values()), [P(state, form=Uniform()), *terms])
    observed = [n for t in terms for n in t.left]
    question = program.ask(searched=state, known=observed)
    log_n = float(np.log(state.size))

    def log_likelihood(thetas, encoded):
        # P(S) Uniform contributes log 1/|S| to every entry: add it back.
        return question.log_joint_impl(thetas, encoded) + log_n

    return LogLikelihoodObservation(log_likelihood, question.thetas, state.size,
                                    question.encode_known)
