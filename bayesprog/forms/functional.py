"""A term given by a user's JAX log-likelihood function."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import jax.numpy as jnp

from bayesprog.errors import FormError
from bayesprog.forms.base import Form, Layout, TermInfo

__all__ = ["Functional"]


@dataclass(frozen=True, eq=False)
class Functional(Form):
    """log P(L | R) = fn(l..., r...), a JAX function of the left and right-hand values.

    The engine calls ``fn(*left_values, *right_values)``: a Known variable as its encoded
    value (an Observation's pytree, a Discrete value's index, a Real's float), an
    enumerated one as an array broadcasting along its own axis (a Discrete variable's
    indices ``0..n-1``, a Real/Angle variable's grid values).  ``fn`` returns the log
    probability (or log density) broadcastable to that grid; it must be jittable and
    vmappable.  The engine trusts ``fn`` to be normalised over the left variables where a
    question relies on that (a left variable that is Unknown and has no children is pruned
    as summing to one), e.g. the thesis's 1 / (GA + 1) is a likelihood of a Known
    fingerprint.
    """

    fn: Callable[..., Any] = None
    name: str | None = None

    def check(self, term: TermInfo) -> None:
        if not callable(self.fn):
            raise FormError(f"term {term.label}: Functional needs a callable, got {self.fn!r}")

    def log_prob(
        self, theta: Any, term: TermInfo, values: Sequence[Any], layout: Layout
    ) -> jnp.ndarray:
        return jnp.asarray(self.fn(*values))

    def describe(self) -> str:
        return f"Functional({self.name or getattr(self.fn, '__name__', 'fn')})"
