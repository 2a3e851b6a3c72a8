"""A deterministic term: the left variable takes one value, fixed or a function of the right."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import jax.numpy as jnp
import numpy as np

from bayesprog.errors import DomainError, FormError
from bayesprog.forms.base import Form, Layout, TermInfo, single_left
from bayesprog.variables import Discrete

__all__ = ["Dirac"]


@dataclass(frozen=True, eq=False)
class Dirac(Form):
    """P(L = l | R) = 1 when l = f(R), else 0, for a Discrete left variable L.

    Give either ``value`` (a value of L) or ``fn``, a JAX function of the right-hand values
    (a Discrete one as its index, a Real one as its value) returning the INDEX of L's value.
    """

    value: Any = None
    fn: Callable[..., Any] | None = None

    def check(self, term: TermInfo) -> None:
        left = single_left(term, "Dirac")
        if not isinstance(left, Discrete):
            raise FormError(
                f"term {term.label}: Dirac needs a Discrete left variable, but {left.name} is "
                f"{type(left).__name__}"
            )
        if (self.value is None) == (self.fn is None):
            raise FormError(f"term {term.label}: Dirac takes exactly one of value= or fn=")
        if self.value is not None:
            try:
                left.index(self.value)
            except DomainError as exc:
                raise FormError(f"term {term.label}: Dirac {exc}") from None

    def given(self, term: TermInfo) -> Any | None:
        if self.value is None:
            return {}
        return {"index": jnp.asarray(term.left[0].index(self.value), dtype=jnp.int32)}

    def log_prob(
        self, theta: Any, term: TermInfo, values: Sequence[Any], layout: Layout
    ) -> jnp.ndarray:
        target = theta["index"] if self.fn is None else self.fn(*values[1:])
        return jnp.where(values[0] == target, 0.0, -jnp.inf)

    def supports_numpy(self, term: TermInfo) -> bool:
        return self.fn is None

    def log_spread(self, theta: Any, term: TermInfo) -> float:
        return 0.0  # 0 or −inf

    def log_prob_numpy(
        self, theta: Any, term: TermInfo, values: Sequence[Any], layout: Layout
    ) -> np.ndarray:
        return np.where(values[0] == np.asarray(theta["index"]), 0.0, -np.inf)

    def describe(self) -> str:
        return f"Dirac({self.value!r})" if self.fn is None else "Dirac(fn)"
