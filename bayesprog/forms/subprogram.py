"""A question of another Bayesian Program used as a term (a sub-program)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp

from bayesprog.errors import FormError
from bayesprog.forms.base import Form, Layout, TermInfo, check_discrete

__all__ = ["SubProgram"]


@dataclass(frozen=True, eq=False)
class SubProgram(Form):
    """P(L | R) = P(L | R δ π') answered by a compiled question of another program π',
    whose Searched variables are L and whose Known variables are R (matched by name).

    The sub-program's parameters are those of its own program, frozen: identifying the
    outer program does not touch them.  L must be Discrete.
    """

    question: Any = None

    def check(self, term: TermInfo) -> None:
        q = self.question
        if getattr(q, "method", None) != "exact":
            raise FormError(f"term {term.label}: a sub-program term needs an exact question")
        check_discrete(term, term.left, "a sub-program term")
        searched = {v.name: v for v in q.searched}
        known = {v.name: v for v in q.known}
        if set(searched) != {v.name for v in term.left}:
            raise FormError(
                f"term {term.label}: the sub-program question searches "
                f"{sorted(searched)}, but the term's left variables are "
                f"{[v.name for v in term.left]}"
            )
        if set(known) != {v.name for v in term.right}:
            raise FormError(
                f"term {term.label}: the sub-program question knows {sorted(known)}, but the "
                f"term's right-hand variables are {[v.name for v in term.right]}"
            )
        for v in term.variables:
            other = searched.get(v.name, known.get(v.name))
            if other != v:
                raise FormError(
                    f"term {term.label}: variable {v.name} differs between the program "
                    f"({v.describe()}) and the sub-program ({other.describe()})"
                )

    def given(self, term: TermInfo) -> Any | None:
        return self.question.thetas

    def log_prob(
        self, theta: Any, term: TermInfo, values: Sequence[Any], layout: Layout
    ) -> jnp.ndarray:
        q = self.question
        n_left = len(term.left)
        order = [v.name for v in q.searched]
        perm = [order.index(v.name) for v in term.left]

        def conditional(right_values):
            encoded = {v.name: x for v, x in zip(term.right, right_values, strict=True)}
            lj = jnp.transpose(q.log_joint_impl(theta, encoded), perm)
            total = jax.nn.logsumexp(lj)
            # Known values impossible under the sub-program: probability 0, never NaN.
            return jnp.where(jnp.isfinite(total), lj - total, -jnp.inf)

        free_right = [i for i in range(len(term.right)) if layout.free[n_left + i]]
        if not free_right:
            table = conditional(values[n_left:])
        else:
            axes = [jnp.reshape(values[n_left + i], (-1,)) for i in free_right]
            grids = jnp.meshgrid(*axes, indexing="ij")
            flat = [g.reshape(-1) for g in grids]

            def at(*free_values):
                it = iter(free_values)
                right = [next(it) if i in free_right else values[n_left + i]
                         for i in range(len(term.right))]
                return conditional(right)

            table = jax.vmap(at)(*flat)
            sizes = [a.shape[0] for a in axes]
            table = table.reshape((*sizes, *table.shape[1:]))
            # (free right..., left...) → (left..., free right...), the local order.
            k = len(free_right)
            table = jnp.transpose(table, (*range(k, k + n_left), *range(k)))
        index = tuple(slice(None) if layout.free[j] else values[j] for j in range(n_left))
        return table[index] if any(not layout.free[j] for j in range(n_left)) else table

    def describe(self) -> str:
        q = self.question
        return f"sub-program {q.label}"

