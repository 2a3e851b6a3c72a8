"""POMDP localization on a topological map (paper 001 §III.B, thesis §6.3.3).

One time slice of the dynamic Bayesian Program P(S_0) Π_t P(S_t | S_{t−1} D_t) P(Fp_t | S_t),
with the previous belief SE entering as a Known vector:

    P(SE D S_prev S Fp) = P(SE) P(D) P(S_prev | SE) P(S | S_prev D) P(Fp | S)

    P(S_prev | SE) = SE[s_prev]                    the belief after the last step
    P(S | S_prev D) = T(s_prev, d, s)              motion over the map's edges
    P(Fp | S)       = OS(fp, s)                    fingerprint matching (GA with uncertainty)

SE and D (the odometric distance of the step, metres) are chosen by the past and by the
controller: their terms are constant.  The question P(S | SE D Fp) is the POMDP state
estimator SE'(s) ∝ OS(fp, s) Σ_{s_prev} T(s_prev, d, s) SE(s_prev); asked step after step
it is the filter.  The transition and observation terms come from
:mod:`fingerprint_slam.localization` (:func:`~fingerprint_slam.localization.transition_term`,
:func:`~fingerprint_slam.localization.observation_term`); swapping the sensor model is
replacing the last term.  S may range over the map's nodes (the thesis) or over the motion
states of :class:`~fingerprint_slam.localization.NodeMotion` (a node, the neighbour it was
entered from, the phase of the stay; the mission's localizer), with ``observation_term(...,
states=motion.node)``.
"""

from __future__ import annotations

from collections.abc import Callable, Hashable, Sequence
from typing import Any

import jax.numpy as jnp

import bayesprog as bp

__all__ = ["belief_term", "pomdp_localization"]


def _constant(value: Any) -> jnp.ndarray:
    del value
    return jnp.zeros(())


def _previous_belief(s_prev: jnp.ndarray, belief: jnp.ndarray) -> jnp.ndarray:
    return jnp.log(belief[s_prev])


def belief_term() -> bp.Functional:
    """P(S_prev | SE) = SE[s_prev]: the previous belief as the prior of the slice."""
    return bp.Functional(_previous_belief, name="SE[s_prev]")


def pomdp_localization(
    places: Sequence[Hashable],
    transition_term: bp.Functional,
    observation_term: bp.Functional,
    encode_fingerprint: Callable[[Any], Any] | None = None,
) -> bp.Program:
    """One slice of the POMDP over ``places`` (map nodes or motion states); ask P(S | SE D Fp).

    ``transition_term`` is a Functional of (s, s_prev, d) giving log T(s_prev, d, s);
    ``observation_term`` a Functional of (encoded fp, s) giving log OS(fp, s);
    ``encode_fingerprint`` turns a Fingerprint into the arrays the latter reads.
    """
    belief = bp.Observation("SE")
    distance = bp.Observation("D")
    s_prev = bp.Discrete("S_prev", list(places))
    s = bp.Discrete("S", list(places))
    fp = bp.Observation("Fp", encode=encode_fingerprint)
    return bp.Program(
        [belief, distance, s_prev, s, fp],
        [
            bp.P(belief, form=bp.Functional(_constant, name="chosen by the past")),
            bp.P(distance, form=bp.Functional(_constant, name="chosen by the controller")),
            bp.P(s_prev, given=belief, form=belief_term()),
            bp.P(s, given=(s_prev, distance), form=transition_term),
            bp.P(fp, given=s, form=observation_term),
        ],
    )
