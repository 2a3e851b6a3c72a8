"""Likelihood terms built on fingerprint alignment, in the forms the engine accepts.

- P(Fp | loc) = 1 / (GA(Fp, fp_loc) + 1), the fingerprint term of the BP + GA fusion
  program (thesis Fig. 4.14), with GA the best cost over all rotations of the observed
  fingerprint (the heading is unknown, Fig. 4.13);
- prob_matching = P(f_i | f_{i−1}) and dissimilarity = 1 − prob_matching, the test that
  opens a new node of the topological map (§6.3.1.2), the same term with the previous
  fingerprint in the place of the location's.

1 / (GA + 1) is a likelihood of a Known fingerprint, not a distribution over fingerprints:
it is 1 for a perfect match and decreases with the cost; it is only ever used as a
function of the location.  :func:`match_probability` and :func:`log_match` are the one place
the project computes it from alignment costs (the fingerprint place model, mapping's
dissimilarity, route consistency and these terms all call them).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from fingerprint_slam.alignment import (
    EncodedReferences,
    best_rotation,
    best_rotation_arrays,
    best_rotation_host,
    encode_references,
    resolve_backend,
)
from fingerprint_slam.cost import CostModel, EncodedFingerprint
from fingerprint_slam.fingerprint import Fingerprint

__all__ = [
    "alignment_likelihood",
    "alignment_log_likelihood",
    "dissimilarity",
    "fingerprint_encoder",
    "log_match",
    "match_probability",
    "matching_probability",
]


def match_probability(costs):
    """P(f | f_ref) = 1 / (1 + GA*) for best-rotation alignment costs GA* ≥ 0 (any shape)."""
    return 1.0 / (1.0 + costs)


def log_match(costs):
    """log P(f | f_ref) = −log(1 + GA*): :func:`match_probability` in log space, the score
    of the fingerprint place model (numpy in, numpy out; JAX in, JAX out)."""
    xp = jnp if isinstance(costs, jax.Array) else np
    return -xp.log1p(costs)


def fingerprint_encoder(
    cost: CostModel, size: int | None = None
) -> Callable[[Fingerprint], EncodedFingerprint]:
    """The ``encode`` of a fingerprint Observation: Fingerprint → its cost arrays.

    With ``size``, every fingerprint is padded to ``size`` positions, so that observations
    of different lengths stack into a batch or a time series (costs are unchanged).
    Use as ``bp.Observation("Fp", encode=fingerprint_encoder(cost))``.
    """

    def encode(fingerprint: Fingerprint) -> EncodedFingerprint:
        encoded = cost.encode(fingerprint)
        return encoded if size is None else encoded.padded(size)

    return encode


def alignment_log_likelihood(
    references: Sequence[Fingerprint] | EncodedReferences,
    cost: CostModel,
    *,
    backend: str | None = None,
) -> Callable[[EncodedFingerprint, jax.Array], jax.Array]:
    """The JAX function log P(Fp | loc) = −log(1 + min_r GA(roll(Fp, r), fp_loc)).

    Called as ``fn(encoded_fingerprint, loc)`` with ``loc`` an integer array of location
    indices (the rows of ``references``) of any shape; returns the log-likelihoods of that
    shape.  Jittable and vmappable with either backend: ``"jax"`` runs the JAX kernel (the
    accelerator path), ``"numba"`` the CPU kernel through ``jax.pure_callback`` (about ten
    times faster on a CPU); ``None`` picks numba when JAX's default backend is the CPU.
    """
    refs = (
        references
        if isinstance(references, EncodedReferences)
        else encode_references(list(references), cost)
    )
    matrix = cost.matrix()
    use_numba = resolve_backend(backend) == "numba"

    def log_likelihood(observed: EncodedFingerprint, loc: jax.Array) -> jax.Array:
        if use_numba:
            costs = best_rotation_host(observed, refs, matrix)
        else:
            costs, _ = best_rotation_arrays(observed, refs, matrix)
        return log_match(jnp.asarray(costs))[jnp.asarray(loc)]

    return log_likelihood


def alignment_likelihood(
    references: Sequence[Fingerprint] | EncodedReferences,
    cost: CostModel,
    *,
    backend: str | None = None,
    name: str = "1/(GA+1)",
):
    """The term P(Fp | Loc) = 1 / (GA(Fp, fp_loc) + 1) of Fig. 4.14 as a ``bp.Functional``.

    Location index k of the Discrete variable ``Loc`` is ``references[k]``; the observed
    fingerprint enters encoded by :func:`fingerprint_encoder` with the same ``cost``;
    ``backend`` as in :func:`alignment_log_likelihood`.
    """
    from bayesprog import Functional  # the engine is needed only by this constructor

    return Functional(alignment_log_likelihood(references, cost, backend=backend), name=name)


def matching_probability(
    new: Fingerprint, previous: Fingerprint, cost: CostModel, *, backend: str | None = None
) -> float:
    """prob_matching = P(f_i | f_{i−1}) = 1 / (1 + min_r GA(roll(f_i, r), f_{i−1})), in (0, 1]."""
    costs, _ = best_rotation(new, [previous], cost, backend=backend)
    return float(match_probability(costs[0]))


def dissimilarity(
    new: Fingerprint, previous: Fingerprint, cost: CostModel, *, backend: str | None = None
) -> float:
    """dissimilarity(f_i, f_{i−1}) = 1 − prob_matching, in [0, 1) (§6.3.1.2, step 3)."""
    return float(1.0 - matching_probability(new, previous, cost, backend=backend))
