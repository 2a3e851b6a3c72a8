"""POMDP localization on a topological map (paper 001 §III.B, thesis §6.3.3).

One time slice of the dynamic Bayesian Program P(S_0) Π_t P(S_t | S_{t−1} D_t) P(Fp_t | S_t),
with the previous belief SE entering as a Known vector:

    P(SE D S_prev S Fp) = P(SE) P(D) P(S_prev | SE) P(S | S_prev D) P(Fp | S)

    P(S_prev | SE) = SE[s_prev]                    the belief after the last step
    P(S | S_prev D) = T(s_prev, d, s)              motion over the map's edges
    P(Fp | S)       = OS(fp, s)                    the place model's match of the reading

SE and D (the odometric distance of the step, metres) are chosen by the past and by the
controller: their terms are constant.  The question P(S | SE D Fp) is the POMDP state
estimator SE'(s) ∝ OS(fp, s) Σ_{s_prev} T(s_prev, d, s) SE(s_prev); asked step after step
it is the filter, and :meth:`bayesprog.BayesFilter.from_slice` compiles it into one.

With sensor resetting the slice has one more Known variable, the reset mass R of the step,
chosen by the sensor-resetting rule (a :class:`bayesprog.SensorResetting` term), and the
move is a mixture over the transition:

    P(SE D R S_prev S Fp) = P(SE) P(D) P(R) P(S_prev | SE) P(S | S_prev D R) P(Fp | S)
    P(S | S_prev D R) = (1 − R) T(s_prev, d, s) + R a(s)

a being where a lost robot may be.  Both terms are passed in (the program knows no
domain): the transition as a :class:`bayesprog.TransitionKernel` (with ``reset_to`` = a
when resetting), the observation as any form of P(Fp | S), typically a
:class:`bayesprog.LikelihoodVector` whose scores the reading is encoded into.  Swapping the
sensor model is replacing the last term.  S may range over the map's nodes (the thesis)
or over motion states (a node, the neighbour it was entered from, the phase of the stay).
"""

from __future__ import annotations

from collections.abc import Callable, Hashable, Sequence
from typing import Any

import jax.numpy as jnp

import bayesprog as bp

__all__ = ["pomdp_localization"]


def _constant(value: Any) -> jnp.ndarray:
    del value
    return jnp.zeros(())


def pomdp_localization(
    places: Sequence[Hashable],
    transition_term: bp.Form,
    observation_term: bp.Form,
    encode_observation: Callable[[Any], Any] | None = None,
    *,
    resetting: bp.SensorResetting | None = None,
) -> bp.Program:
    """One slice of the POMDP over ``places`` (map nodes or motion states); ask
    P(S | SE D Fp), or P(S | SE D R Fp) with ``resetting``.

    ``transition_term`` is the form of P(S | S_prev D) (of P(S | S_prev D R) with
    ``resetting``: a :class:`bayesprog.TransitionKernel` with ``reset_to``);
    ``observation_term`` the form of P(Fp | S); ``encode_observation`` turns a reading
    into what the latter reads (for a LikelihoodVector: its score vector).
    """
    belief = bp.Observation("SE")
    distance = bp.Observation("D")
    s_prev = bp.Discrete("S_prev", list(places))
    s = bp.Discrete("S", list(places))
    fp = bp.Observation("Fp", encode=encode_observation)
    variables = [belief, distance]
    terms = [
        bp.P(belief, form=bp.Functional(_constant, name="chosen by the past")),
        bp.P(distance, form=bp.Functional(_constant, name="chosen by the controller")),
    ]
    given = (s_prev, distance)
    if resetting is not None:
        reset = bp.Observation("R")
        variables.append(reset)
        terms.append(bp.P(reset, form=resetting))
        given = (s_prev, distance, reset)
    return bp.Program(
        [*variables, s_prev, s, fp],
        [
            *terms,
            bp.P(s_prev, given=belief, form=bp.PriorBelief()),
            bp.P(s, given=given, form=transition_term),
            bp.P(fp, given=s, form=observation_term),
        ],
    )
