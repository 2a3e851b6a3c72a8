"""Observation terms P(O_t | S_t [A_t]) of a Bayes filter, as likelihood vectors over states.

An observation model is a JAX pytree with

* ``likelihood(action, encoded) -> (lik, log_scale)``: the vector over states
  ``P(o | s', a) = lik[s'] · exp(log_scale)`` (a jittable function of the encoded
  observation; ``lik`` is a probability-like vector, ``log_scale`` a scalar, so that a
  model working in log space hands over ``lik = exp(ℓ - max ℓ)`` without underflow);
* ``encode(value)`` (plain Python, outside ``jit``): the user's observation -> a pytree of
  arrays, and ``describe(value)`` a short text naming it in error messages.

:class:`TableObservation` is the POMDP observation function ``O[a, s', o]``;
:class:`LogLikelihoodObservation` wraps any jittable log-likelihood, which is how the
observation terms of a Bayesian Program (``question.log_joint_fn``) enter a filter.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from bayesprog.errors import DataError, DomainError

__all__ = [
    "LogLikelihoodObservation",
    "ObservationModel",
    "TableObservation",
    "VectorObservation",
]


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class TableObservation:
    """``table[a, s', o] = P(o | s', a)``; observations are indices or ``names``.

    A table of shape ``(S, O)`` is an observation that does not depend on the action.
    """

    table: jax.Array
    names: tuple[str, ...] | None = field(default=None, metadata={"static": True})

    @classmethod
    def from_array(cls, table, names: Sequence[str] | None = None) -> TableObservation:
        t = np.asarray(table, dtype=float)
        if t.ndim == 2:
            t = t[None]
        if t.ndim != 3:
            raise DomainError(f"an observation table needs shape (A, S, O) or (S, O), got "
                              f"{np.shape(table)}")
        bad = ~np.isfinite(t) | (t < 0)
        if bad.any():
            a, s, o = np.argwhere(bad)[0]
            raise DataError(f"observation entry O[{a}, {s}, {o}] = {t[a, s, o]} is not a "
                            "finite non-negative probability")
        if names is not None:
            names = tuple(str(n) for n in names)
            if len(names) != t.shape[2]:
                raise DomainError(f"{len(names)} observation names for {t.shape[2]} "
                                  "observations")
        return cls(jnp.asarray(t, dtype=jnp.result_type(float)), names)

    @property
    def num_states(self) -> int:
        return self.table.shape[1]

    @property
    def num_observations(self) -> int:
        return self.table.shape[2]

    def likelihood(self, action: jax.Array, encoded: jax.Array) -> tuple[jax.Array, jax.Array]:
        """``P(encoded | s', action)`` for every ``s'`` (``log_scale`` 0)."""
        a = action if self.table.shape[0] > 1 else 0
        return self.table[a, :, encoded], jnp.zeros((), self.table.dtype)

    def encode(self, value: Any) -> np.ndarray:
        """An observation index or name -> its index."""
        if isinstance(value, str):
            if self.names is None or value not in self.names:
                known = "indices only" if self.names is None else ", ".join(self.names[:8])
                raise DomainError(f"unknown observation {value!r} (known: {known})")
            return np.asarray(self.names.index(value), dtype=np.int32)
        if isinstance(value, (int, np.integer)) and not isinstance(value, bool):
            if not 0 <= value < self.num_observations:
                raise DomainError(f"observation index {value} is out of range (there are "
                                  f"{self.num_observations})")
            return np.asarray(value, dtype=np.int32)
        raise DomainError(f"an observation must be an index or a name, got {value!r}")

    def describe(self, value: Any) -> str:
        o = int(self.encode(value))
        return repr(self.names[o]) if self.names is not None else str(o)


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class LogLikelihoodObservation:
    """``log P(o | s') + c = fn(params, encoded)``, any jittable function over states.

    ``fn`` returns a vector of length ``num_states`` (an unnormalised log-likelihood: a
    constant ``c`` shared by all states cancels in the posterior but shifts the reported
    log evidence by ``c``).  ``encode`` turns a user value into the pytree ``fn`` takes
    (default: ``jnp.asarray``); ``params`` is a pytree of the model's arrays, passed as
    an argument so that large maps are not baked into the compiled code.
    """

    fn: Callable = field(metadata={"static": True})
    params: Any = None
    num_states: int = field(default=0, metadata={"static": True})
    encoder: Callable | None = field(default=None, metadata={"static": True})

    def likelihood(self, action: jax.Array, encoded: Any) -> tuple[jax.Array, jax.Array]:
        """``exp(ℓ - max ℓ)`` and ``max ℓ`` for ``ℓ = fn(params, encoded)``."""
        del action  # P(O_t | S_t): the observation terms of a program ignore the action
        log_lik = jnp.asarray(self.fn(self.params, encoded))
        top = jnp.max(log_lik)
        # All -inf (impossible everywhere): keep exp() at 0 instead of exp(nan).
        top = jnp.where(jnp.isfinite(top), top, jnp.zeros_like(top))
        return jnp.exp(log_lik - top), top

    def encode(self, value: Any) -> Any:
        encoded = self.encoder(value) if self.encoder is not None else np.asarray(value)
        return jax.tree_util.tree_map(np.asarray, encoded)

    def describe(self, value: Any) -> str:
        text = repr(value)
        return text if len(text) <= 80 else text[:77] + "..."


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class VectorObservation:
    """``log P(o | s') + c = scale · v_o[index[s']]``: the observation arrives as a vector.

    The encoded observation v_o is a vector of log-likelihood scores computed when the
    observation is encoded, outside any compiled code (for instance the match of a reading
    against every place of a map, by a host kernel); ``index`` (S,) maps each state to its
    entry of v_o (several states may share one: the motion states of one place), ``scale``
    multiplies the scores (a likelihood's sharpness).  ``encoder`` turns a user value into
    v_o (default: the value is v_o already).
    """

    index: jax.Array
    scale: jax.Array
    encoder: Callable | None = field(default=None, metadata={"static": True})
    entries: int = field(default=0, metadata={"static": True})

    @classmethod
    def over(cls, num_states: int, index=None, scale: float = 1.0,
             encoder: Callable | None = None) -> VectorObservation:
        """The model over ``num_states`` states (``index`` None: one entry per state)."""
        idx = np.arange(num_states) if index is None else np.asarray(index)
        if idx.shape != (num_states,) or not np.issubdtype(idx.dtype, np.integer) or (
                idx.size and idx.min() < 0):
            raise DomainError(f"a vector observation needs {num_states} non-negative integer "
                              f"indices, got shape {idx.shape} of {idx.dtype}")
        if not np.isfinite(scale):
            raise DomainError(f"a vector observation's scale must be finite, got {scale!r}")
        entries = int(idx.max()) + 1 if idx.size else 0
        # numpy leaves: a host step reads them as they are, compiled code converts them
        return cls(idx.astype(np.int32), np.asarray(scale, dtype=np.float64), encoder, entries)

    @property
    def num_states(self) -> int:
        return self.index.shape[0]

    def log_likelihood(self, encoded: jax.Array) -> jax.Array:
        """``scale · v[index]``: the log-likelihood of every state (up to a constant)."""
        return self.scale * jnp.asarray(encoded)[self.index]

    def likelihood(self, action: jax.Array, encoded: jax.Array) -> tuple[jax.Array, jax.Array]:
        """``exp(ℓ - max ℓ)`` and ``max ℓ`` for ``ℓ = scale · v[index]``."""
        del action
        log_lik = self.log_likelihood(encoded)
        top = jnp.max(log_lik)
        top = jnp.where(jnp.isfinite(top), top, jnp.zeros_like(top))
        return jnp.exp(log_lik - top), top

    def encode(self, value: Any) -> np.ndarray:
        """The observation's score vector v_o (float64), checked to be finite or -inf."""
        v = np.asarray(self.encoder(value) if self.encoder is not None else value,
                       dtype=np.float64)
        if v.shape != (self.entries,):
            raise DomainError(f"a vector observation must encode to a vector of "
                              f"{self.entries} scores, got shape {v.shape}")
        if np.isnan(v).any() or np.isposinf(v).any():
            k = int(np.flatnonzero(np.isnan(v) | np.isposinf(v))[0])
            raise DomainError(f"the observation's score vector has {v[k]} at entry {k}")
        return v

    def describe(self, value: Any) -> str:
        text = repr(value)
        return text if len(text) <= 80 else text[:77] + "..."


ObservationModel = TableObservation | LogLikelihoodObservation | VectorObservation
