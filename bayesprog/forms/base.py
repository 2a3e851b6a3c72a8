"""What every parametric form provides, and the layout in which the engine calls it.

A form computes the log-probability of one term P(L | R) of a decomposition.  The engine
calls :meth:`Form.log_prob` with one entry per variable of the term, left variables first,
then right ones, each either

- *Known*: the encoded value (a Discrete value's integer index, a Real's float, an
  Observation's pytree), or
- *free*: the variable's whole axis — a Discrete variable's indices ``0..n-1`` or a Real /
  Angle variable's grid values — shaped so that it broadcasts along its own axis of the
  term's *local grid*, which has one axis per free variable in term order.

and expects an array broadcastable to that local grid.  :class:`Layout` tells the form
which variables are free and the local grid's shape, so forms that index tables can slice
instead of gathering.

Identification goes through sufficient statistics: ``statistics`` (from data) → ``merge``
(incremental learning) → ``estimate`` (parameters).  Parameters are a pytree of arrays,
held by the program, never by the form.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import jax.numpy as jnp
import numpy as np

from bayesprog.errors import FormError
from bayesprog.variables import Discrete, Variable

__all__ = ["Form", "Layout", "TermInfo", "take", "take_numpy"]


@dataclass(frozen=True)
class TermInfo:
    """A term of a program with its variables resolved: what a form is checked against."""

    index: int
    left: tuple[Variable, ...]
    right: tuple[Variable, ...]

    @property
    def variables(self) -> tuple[Variable, ...]:
        return self.left + self.right

    @property
    def label(self) -> str:
        """The term in the thesis notation, e.g. ``P(C | Loc)``."""
        lhs = " ".join(v.name for v in self.left)
        if not self.right:
            return f"P({lhs})"
        return f"P({lhs} | {' '.join(v.name for v in self.right)})"

    def discrete_right(self) -> tuple[int, ...]:
        """Positions (in left + right order) of the Discrete right-hand variables."""
        n = len(self.left)
        return tuple(n + i for i, v in enumerate(self.right) if isinstance(v, Discrete))


class Layout(NamedTuple):
    """Which variables of a term are free (enumerated) and the shape of the local grid."""

    free: tuple[bool, ...]
    shape: tuple[int, ...]


class Form:
    """Base class of the parametric forms (frozen dataclasses holding no learned state)."""

    #: a form whose left variable can only be Known (a set of observed elements)
    known_only: bool = False

    def check(self, term: TermInfo) -> None:
        """Raise FormError, naming the term, if the form does not fit its variables."""

    def given(self, term: TermInfo) -> Any | None:
        """The parameters fixed by the specification, or None when they are to be learned."""
        return {}

    def statistics(self, term: TermInfo, columns: dict[str, Any]) -> Any:
        """Sufficient statistics of the encoded data columns (name → array) for this term."""
        raise FormError(f"term {term.label}: {self.describe()} has no free parameters to learn")

    def merge(self, term: TermInfo, old: Any, new: Any) -> Any:
        """Sufficient statistics of the union of two data sets."""
        raise FormError(f"term {term.label}: {self.describe()} cannot be updated")

    def estimate(self, term: TermInfo, stats: Any) -> Any:
        """Parameters (a pytree of arrays) from sufficient statistics."""
        raise FormError(f"term {term.label}: {self.describe()} has no free parameters to learn")

    def log_prob(
        self, theta: Any, term: TermInfo, values: Sequence[Any], layout: Layout
    ) -> jnp.ndarray:
        """log P(L = l | R = r), broadcastable to ``layout.shape`` (see the module docstring)."""
        raise NotImplementedError

    def supports_numpy(self, term: TermInfo) -> bool:
        """Whether :meth:`log_prob_numpy` computes this term (eager answers need it)."""
        return False

    def log_prob_numpy(
        self, theta: Any, term: TermInfo, values: Sequence[Any], layout: Layout
    ) -> np.ndarray:
        """:meth:`log_prob` with numpy arrays in and out (``theta`` as numpy arrays), for the
        eager answers a question gives before it is compiled; the same operations as
        :meth:`log_prob`, so the two agree to rounding.  Forms that provide it say so in
        :meth:`supports_numpy`."""
        raise NotImplementedError(f"{self.describe()} has no numpy log-density")

    def log_spread(self, theta: Any, term: TermInfo) -> float:
        """An upper bound on max − min of the finite entries of any log-factor this term can
        give (whatever the Known values), or ``math.inf``; it lets the contraction work in
        probability space where that is exact (see :mod:`bayesprog.inference.contract`)."""
        return math.inf

    def encode_known(self, term: TermInfo, value: Any) -> Any:
        """A Known value of the (single) left variable as arrays for the compiled question."""
        return term.left[0].encode(value)

    def encode_known_many(self, term: TermInfo, values: Any) -> Any:
        """A column of Known values of the left variable (rows leading)."""
        return term.left[0].encode_many(values)

    def encode_data(self, term: TermInfo, values: Any) -> Any:
        """An identification data column of the left variable, encoded."""
        return term.left[0].encode_many(values)

    def sample(self, theta: Any, term: TermInfo, u: Any, values: Sequence[Any]) -> Any:
        """Draw the (single, continuous) left variable given Known right values from two
        uniforms ``u`` in (0, 1) (by inverse CDF); optional."""
        raise FormError(
            f"term {term.label}: {self.describe()} cannot sample {term.left[0].name} without "
            "a grid; give the variable a grid"
        )

    @property
    def can_sample(self) -> bool:
        return type(self).sample is not Form.sample

    def describe(self) -> str:
        """Short description for reprs."""
        return type(self).__name__


def take(
    table: jnp.ndarray, positions: Sequence[int], values: Sequence[Any], layout: Layout
) -> jnp.ndarray:
    """Index ``table``, whose leading axes belong to the term's variables at ``positions``
    (ascending), by the Known values and keep free axes: the result broadcasts against the
    local grid, with the table's trailing axes (e.g. mixture components) kept last.

    Known evidence enters by slicing, never by one-hot products.
    """
    table = jnp.asarray(table)
    index = tuple(slice(None) if layout.free[p] else values[p] for p in positions)
    sub = table[index] if index else table
    trailing = tuple(table.shape[len(positions):])
    kept = set(p for p in positions if layout.free[p])
    local = []
    free_positions = [p for p, f in enumerate(layout.free) if f]
    for p, size in zip(free_positions, layout.shape, strict=True):
        local.append(size if p in kept else 1)
    return jnp.reshape(sub, (*local, *trailing))


def take_numpy(
    table: np.ndarray, positions: Sequence[int], values: Sequence[Any], layout: Layout
) -> np.ndarray:
    """:func:`take` with numpy arrays."""
    index = tuple(slice(None) if layout.free[p] else values[p] for p in positions)
    sub = table[index] if index else table
    kept = set(p for p in positions if layout.free[p])
    free_positions = [p for p, f in enumerate(layout.free) if f]
    if len(kept) == len(free_positions):
        return sub  # every free variable is an axis of the table, in order: the local grid
    trailing = tuple(table.shape[len(positions):])
    local = []
    for p, size in zip(free_positions, layout.shape, strict=True):
        local.append(size if p in kept else 1)
    return np.asarray(sub).reshape((*local, *trailing))


def check_discrete(term: TermInfo, variables: Sequence[Variable], what: str) -> None:
    """FormError naming the term and variable when one of ``variables`` is not Discrete."""
    for v in variables:
        if not isinstance(v, Discrete):
            raise FormError(
                f"term {term.label}: {what} needs Discrete variables, but {v.name} is "
                f"{type(v).__name__}"
            )


def single_left(term: TermInfo, what: str) -> Variable:
    if len(term.left) != 1:
        raise FormError(f"term {term.label}: {what} takes exactly one left variable")
    return term.left[0]


def config_label(term: TermInfo, positions: Sequence[int], flat: int) -> str:
    """'Loc=kitchen, Door=open' for the flat index of a configuration of Discrete variables."""
    vs = [term.variables[p] for p in positions]
    if not vs:
        return "(no conditioning)"
    idx = np.unravel_index(flat, tuple(v.size for v in vs))
    return ", ".join(f"{v.name}={v.values[i]!r}" for v, i in zip(vs, idx, strict=True))


def flat_config(
    term: TermInfo, positions: Sequence[int], columns: dict[str, Any], rows: int
) -> tuple[np.ndarray, int, tuple[int, ...]]:
    """Flat index of each of the ``rows`` data rows' configuration of the Discrete variables
    at ``positions``, the number of configurations and their shape."""
    vs = [term.variables[p] for p in positions]
    shape = tuple(v.size for v in vs)
    if not vs:
        return np.zeros(rows, dtype=np.int64), 1, shape
    idx = np.ravel_multi_index(tuple(np.asarray(columns[v.name]) for v in vs), shape)
    return idx.astype(np.int64), int(np.prod(shape)), shape
