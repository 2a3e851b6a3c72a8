"""The terms of one time slice of a dynamic Bayesian Program.

A slice of the filter ``P(S_0) Π_t P(S_t | S_{t−1} A_t) P(O_t | S_t)`` is a static program
in which the belief of the previous step enters as a Known vector SE::

    P(SE A S_prev S O) = P(SE) P(A) P(S_prev | SE) P(S | S_prev A) P(O | S)

and the question P(S | SE A O) is one step of the filter.  These forms say so in a way that
both the engine's exact questions and :meth:`bayesprog.dynamic.BayesFilter.from_slice`
understand: the latter compiles the slice into a filter whose transition is the kernel
itself (a sparse kernel stays sparse) and whose observation is the vector of scores the
observation is encoded into.

- :class:`PriorBelief`: P(S_prev | SE) = SE[s_prev];
- :class:`TransitionKernel`: P(S | S_prev A) from a transition kernel pytree, optionally
  mixed with a reset distribution by a reset mass R: (1 − R) T + R a;
- :class:`SensorResetting`: the term P(R) of that reset mass, which the filter chooses at
  every step by the sensor-resetting rule (:mod:`bayesprog.filtering`);
- :class:`LikelihoodVector`: P(O | S) = exp(scale · v_o[index[s]]), v_o the vector the
  Known observation O is encoded into.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from bayesprog.errors import FormError
from bayesprog.forms.base import Form, Layout, TermInfo, single_left
from bayesprog.variables import Discrete, Observation

__all__ = ["LikelihoodVector", "PriorBelief", "SensorResetting", "TransitionKernel"]


@dataclass(frozen=True, eq=False)
class PriorBelief(Form):
    """P(S_prev | SE) = SE[s_prev]: the belief after the previous step, a Known probability
    vector over the values of S_prev (an Observation), as the prior of the slice."""

    def check(self, term: TermInfo) -> None:
        left = single_left(term, "PriorBelief")
        if not isinstance(left, Discrete):
            raise FormError(f"term {term.label}: PriorBelief needs a Discrete left variable")
        if len(term.right) != 1 or not isinstance(term.right[0], Observation):
            raise FormError(f"term {term.label}: PriorBelief is given one Observation, the "
                            "belief vector")

    def log_prob(self, theta: Any, term: TermInfo, values: Sequence[Any],
                 layout: Layout) -> jnp.ndarray:
        s_prev, belief = values
        return jnp.log(jnp.asarray(belief)[s_prev])

    def describe(self) -> str:
        return "PriorBelief(SE[s_prev])"


@dataclass(frozen=True, eq=False)
class TransitionKernel(Form):
    """P(S | S_prev A…) = T(s_prev, a, s) from a transition kernel.

    ``kernel`` is a JAX pytree with ``num_states`` and ``predict(belief, action)`` giving
    Σ_{s_prev} belief[s_prev] T(s_prev, action, s) for every s (a
    :class:`~bayesprog.transitions.DenseTransition` or ``SparseTransition`` with an action
    index, or any kernel, for instance one whose action is a distance in metres).  The
    left variable is S (Discrete, ``num_states`` values); the right ones are S_prev (the
    same size) and then the action variables, whose Known values make the kernel's action
    (one variable: its value; several: a tuple; none: action 0).

    With ``reset_to`` (a probability vector a over S) the last right variable is a reset
    mass R in [0, 1] and P(s | s_prev, a, r) = (1 − r) T(s_prev, a, s) + r a(s): sensor
    resetting as a mixture over the transition (see :class:`SensorResetting`).

    The kernel is the term's parameter (a pytree passed to the compiled question, not baked
    into it); an exact question enumerates the dense (S_prev, S) table through
    ``predict`` on the unit vectors, which suits small maps and checks.
    """

    kernel: Any = None
    reset_to: Any = None
    name: str | None = None

    def check(self, term: TermInfo) -> None:
        left = single_left(term, "TransitionKernel")
        if self.kernel is None or not hasattr(self.kernel, "predict"):
            raise FormError(f"term {term.label}: TransitionKernel needs a kernel with "
                            "predict(belief, action)")
        n = int(self.kernel.num_states)
        if not isinstance(left, Discrete) or left.size != n:
            raise FormError(f"term {term.label}: the kernel has {n} states, the left variable "
                            f"{left.name} must be Discrete with as many values")
        minimum = 2 if self.reset_to is not None else 1
        if len(term.right) < minimum or not isinstance(term.right[0], Discrete) \
                or term.right[0].size != n:
            raise FormError(f"term {term.label}: TransitionKernel is given the previous state "
                            f"(Discrete, {n} values) first"
                            + (" and the reset mass last" if self.reset_to is not None else ""))
        if self.reset_to is not None:
            a = np.asarray(self.reset_to, dtype=float)
            if a.shape != (n,) or not np.all(np.isfinite(a)) or a.min() < 0 \
                    or abs(a.sum() - 1.0) > 1e-6:
                raise FormError(f"term {term.label}: reset_to must be a probability vector "
                                f"over the {n} states")

    def given(self, term: TermInfo) -> Any:
        theta = {"kernel": self.kernel}
        if self.reset_to is not None:
            theta["reset_to"] = np.asarray(self.reset_to, dtype=float)
        return theta

    def log_prob(self, theta: Any, term: TermInfo, values: Sequence[Any],
                 layout: Layout) -> jnp.ndarray:
        kernel = theta["kernel"]
        s, s_prev, *rest = values
        r = None
        if self.reset_to is not None:
            *rest, r = rest
        action = rest[0] if len(rest) == 1 else (tuple(rest) if rest else 0)
        if hasattr(kernel, "num_actions"):
            # a table's action is an index, whatever the variable that names it
            action = jnp.asarray(action).astype(jnp.int32)
        n = term.left[0].size  # static, where a kernel's num_states may be a leaf
        if layout.free[1]:
            rows = jax.vmap(lambda e: kernel.predict(e, action))(jnp.eye(n))
        else:
            rows = kernel.predict(jax.nn.one_hot(s_prev, n), action)[None, :]
            s_prev = jnp.zeros_like(s_prev)
        if r is not None:
            r = jnp.asarray(r)
            rows = (1.0 - r) * rows + r * theta["reset_to"][None, :]
        return jnp.log(rows)[s_prev, s]

    def describe(self) -> str:
        what = self.name or type(self.kernel).__name__
        return f"TransitionKernel({what}{', reset' if self.reset_to is not None else ''})"


@dataclass(frozen=True, eq=False)
class SensorResetting(Form):
    """P(R): the reset mass R of a :class:`TransitionKernel` with ``reset_to``, chosen at
    every step by the sensor-resetting rule rather than drawn (the term is constant).

    ``threshold`` (nats): the robot is lost when the best state explains the observation
    e^threshold times better than the predicted belief does; ``mix`` in (0, 1]: the share
    of the posterior that then comes from the observation alone.  An exact question takes
    R as a Known value; :meth:`~bayesprog.dynamic.BayesFilter.from_slice` computes it
    (:func:`bayesprog.filtering.reset_mass`).
    """

    threshold: float = 3.0
    mix: float = 0.5

    def check(self, term: TermInfo) -> None:
        left = single_left(term, "SensorResetting")
        if term.right or not isinstance(left, Observation):
            raise FormError(f"term {term.label}: SensorResetting is the term P(R) of an "
                            "Observation R with nothing on its right")
        if not self.threshold > 0 or not 0.0 < self.mix <= 1.0:
            raise FormError(f"term {term.label}: SensorResetting needs threshold > 0 nats and "
                            f"0 < mix <= 1, got {self.threshold!r}, {self.mix!r}")

    def log_prob(self, theta: Any, term: TermInfo, values: Sequence[Any],
                 layout: Layout) -> jnp.ndarray:
        return jnp.zeros(())

    def describe(self) -> str:
        return f"SensorResetting(threshold={self.threshold:g} nats, mix={self.mix:g})"


@dataclass(frozen=True, eq=False)
class LikelihoodVector(Form):
    """P(O | S): log P(o | s) = scale · v_o[index[s]] + c, up to a constant c.

    v_o is the vector a Known observation O is encoded into (the Observation variable's
    ``encode``: for instance its match scores against every place of a map, computed by a
    host kernel); ``index`` (|S|,) maps each value of S to its entry of v_o (None: one
    entry per value), ``scale`` multiplies the scores.  A likelihood of a Known O, not a
    distribution over O.
    """

    index: Any = None
    scale: float = 1.0
    name: str | None = None
    known_only = True

    def check(self, term: TermInfo) -> None:
        left = single_left(term, "LikelihoodVector")
        if not isinstance(left, Observation):
            raise FormError(f"term {term.label}: LikelihoodVector needs an Observation on the "
                            "left (its encoding is the score vector)")
        if len(term.right) != 1 or not isinstance(term.right[0], Discrete):
            raise FormError(f"term {term.label}: LikelihoodVector is given one Discrete state")
        n = term.right[0].size
        if self.index is not None and np.shape(self.index) != (n,):
            raise FormError(f"term {term.label}: index must map the {n} values of "
                            f"{term.right[0].name} to entries, got shape "
                            f"{np.shape(self.index)}")
        if not np.isfinite(self.scale):
            raise FormError(f"term {term.label}: scale must be finite, got {self.scale!r}")

    def indices(self, size: int) -> np.ndarray:
        """``index`` as an integer array (the identity when None)."""
        return np.arange(size) if self.index is None else np.asarray(self.index, np.int64)

    def given(self, term: TermInfo) -> Any:
        # numpy: a program built at every step (loop closing) converts nothing it does not use
        return {"index": self.indices(term.right[0].size).astype(np.int32),
                "scale": np.asarray(self.scale, dtype=float)}

    def log_prob(self, theta: Any, term: TermInfo, values: Sequence[Any],
                 layout: Layout) -> jnp.ndarray:
        v, s = values
        return theta["scale"] * jnp.asarray(v)[theta["index"][s]]

    def describe(self) -> str:
        return f"LikelihoodVector({self.name or 'scores'}, scale={float(self.scale):.3g})"
