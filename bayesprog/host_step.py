"""One Bayes-filter step on the host, for a single call from Python.

A lone call of the jitted step pays XLA:CPU's dispatch (tens of µs) and, for large maps,
the copy of the belief to the device: more than the update itself.  For the models whose
arrays live on the host — dense and sparse transitions, observation tables — one step is
computed here instead: a BLAS product for a dense table, a fused numba loop over the
padded-neighbour layout of :class:`~bayesprog.transitions.SparseTransition` for a sparse
one.  It computes the same unnormalised joint
``P(o | s', a) Σ_s P(s' | s, a) b(s)`` as :func:`bayesprog.dynamic.filter_step`; the
sequence paths (``run``, ``smooth``) stay compiled with ``lax.scan``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from bayesprog.observations import TableObservation, VectorObservation
from bayesprog.transitions import DenseTransition, SparseTransition

__all__ = ["HostStep", "host_step_for"]


@numba.njit(cache=True, nogil=True)
def _sparse_joint(belief, src, weight, coo_src, coo_dst, coo_weight, likelihood, out):
    """out[s'] = lik[s'] · Σ_s P(s' | s) b(s) over the ELL slots and the COO remainder;
    returns Σ out.  ``likelihood`` of length 0 means no observation."""
    n = belief.shape[0]
    # slot by slot: each pass streams one row of the slot-major layout (five times faster
    # than node by node with the slots inner, measured at 100,000 nodes)
    # one thread: numba's parallel loops measured anywhere from 1.36x faster to 30x slower
    # here, depending on what else ran on the two cores (OpenMP's waiting threads)
    for s in range(n):
        out[s] = weight[0, s] * belief[src[0, s]]
    for k in range(1, src.shape[0]):
        for s in range(n):
            out[s] += weight[k, s] * belief[src[k, s]]
    for e in range(coo_src.shape[0]):
        out[coo_dst[e]] += coo_weight[e] * belief[coo_src[e]]
    total = 0.0
    if likelihood.shape[0] == 0:
        for s in range(n):
            total += out[s]
    else:
        for s in range(n):
            out[s] *= likelihood[s]
            total += out[s]
    return total


@dataclass(frozen=True, eq=False)
class HostStep:
    """Host arrays of a filter's transition (views of the JAX arrays on a CPU) and of its
    observation: a table (transposed once, so that each likelihood vector is contiguous),
    or the gather of a vector observation."""

    dense: np.ndarray | None
    sparse: tuple[np.ndarray, ...] | None
    #: ``likelihoods[a, o, s'] = P(o | s', a)``: each likelihood vector contiguous
    likelihoods: np.ndarray | None
    #: ``(index, scale)`` of a vector observation: ℓ(s') = scale · v[index[s']]
    vector: tuple[np.ndarray, float] | None = None

    def likelihood(self, action: int | None, observation) -> np.ndarray:
        """The likelihood vector of an encoded observation (table index or score vector),
        scaled so that its largest entry is 1 for a vector observation."""
        if self.vector is not None:
            index, scale = self.vector
            log_lik = scale * np.asarray(observation, dtype=np.float64)[index]
            top = log_lik.max()
            return np.exp(log_lik - (top if np.isfinite(top) else 0.0))
        a = action if (action is not None and self.likelihoods.shape[0] > 1) else 0
        return self.likelihoods[a, int(observation)]

    def predict(self, belief: np.ndarray, action: int) -> np.ndarray:
        """Σ_s P(s' | s, a) b(s), a new vector."""
        if self.dense is not None:
            return belief @ self.dense[action]
        src, weight, coo_src, coo_dst, coo_weight = self.sparse
        out = np.empty(belief.shape[0])
        _sparse_joint(belief, src[action], weight[action], coo_src[action], coo_dst[action],
                      coo_weight[action], np.empty(0), out)
        return out

    def joint(self, belief: np.ndarray, action: int | None, observation, reset=None):
        """The unnormalised ``P(o | s', a) Σ_s P(s' | s, a) b(s)`` (a new float64 vector, the
        caller's to keep) and its sum; ``action=None`` skips the move, ``observation=None``
        the observation; ``reset`` (a :class:`~bayesprog.filtering.Resetting`) mixes the
        prediction with the reset distribution by the step's reset mass."""
        lik = None if observation is None else self.likelihood(action, observation)
        if action is None:
            joint = belief.copy() if lik is None else belief * lik
            return joint, float(joint.sum())
        if lik is not None and (reset is not None or self.dense is not None):
            predicted = self.predict(belief, action)
            if reset is not None:
                predicted = _reset_prior(predicted, lik, reset)
            joint = predicted * lik
            return joint, float(joint.sum())
        if self.dense is not None:
            joint = belief @ self.dense[action]
            return joint, float(joint.sum())
        src, weight, coo_src, coo_dst, coo_weight = self.sparse
        out = np.empty(belief.shape[0])
        empty = np.empty(0)
        total = _sparse_joint(belief, src[action], weight[action], coo_src[action],
                              coo_dst[action], coo_weight[action],
                              empty if lik is None else lik, out)
        return out, float(total)


def _reset_prior(predicted: np.ndarray, lik: np.ndarray, reset) -> np.ndarray:
    """:func:`bayesprog.filtering.reset_mass` and the mixed prediction, in numpy."""
    arrival = np.asarray(reset.arrival, dtype=np.float64)
    e_pred = float(predicted @ lik)
    top = float(lik.max())
    with np.errstate(divide="ignore", invalid="ignore"):
        lost = np.log(top) - np.log(e_pred) > float(reset.threshold)
    if not lost:
        return predicted
    mix = float(reset.mix)
    denominator = mix * e_pred + (1.0 - mix) * float(arrival @ lik)
    r = mix * e_pred / denominator if denominator > 0 else 0.0
    return (1.0 - r) * predicted + r * predicted.sum() * arrival


def host_step_for(transition, observation) -> HostStep | None:
    """The host evaluation of a step for these models, or None when the observation is
    computed by JAX (an engine program's term) and the step must stay compiled."""
    table, vector = None, None
    if isinstance(observation, TableObservation):
        table = np.ascontiguousarray(
            np.swapaxes(np.asarray(observation.table, dtype=np.float64), 1, 2))
    elif isinstance(observation, VectorObservation):
        vector = (np.asarray(observation.index, dtype=np.int64), float(observation.scale))
    else:
        return None
    if isinstance(transition, DenseTransition):
        return HostStep(np.asarray(transition.matrix, dtype=np.float64), None, table, vector)
    if isinstance(transition, SparseTransition):
        arrays = (
            np.ascontiguousarray(transition.ell_src, dtype=np.int64),
            np.ascontiguousarray(transition.ell_weight, dtype=np.float64),
            np.ascontiguousarray(transition.coo_src, dtype=np.int64),
            np.ascontiguousarray(transition.coo_dst, dtype=np.int64),
            np.ascontiguousarray(transition.coo_weight, dtype=np.float64),
        )
        return HostStep(None, arrays, table, vector)
    return None
