"""A set of observed elements, independent given the right-hand variables (Fig. 4.4)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from bayesprog.errors import DomainError, FormError
from bayesprog.forms.base import Form, Layout, TermInfo, single_left
from bayesprog.variables import Discrete, Observation

__all__ = ["SetOf", "bucket"]

_MIN_BUCKET = 8


def bucket(n: int) -> int:
    """Padded length for a set of n elements: a power of two (at least 8), so that sets of
    nearby sizes share one compiled question."""
    return max(_MIN_BUCKET, 1 << max(0, int(n) - 1).bit_length())


@dataclass(frozen=True, eq=False)
class SetOf(Form):
    """P(F | R) = Π_i P_inner(f_i | R) over the elements f_i of the observed set F, as
    P(f | loc) = Π_i P_MOG(f_i) in Fig. 4.4; the empty set has probability one.

    The left variable describes one element (an Angle for angle features); its Known
    value is a sequence of elements, encoded as a padded array and a mask so that sets of
    different sizes are answered in one batch.  The inner form is learned from all the
    elements of all the sets, each with its row's right-hand values.
    """

    form: Form = None
    max_size: int | None = None

    known_only = True

    def check(self, term: TermInfo) -> None:
        left = single_left(term, "SetOf")
        if not isinstance(self.form, Form):
            raise FormError(f"term {term.label}: SetOf needs an inner form, got {self.form!r}")
        if isinstance(self.form, SetOf):
            raise FormError(f"term {term.label}: SetOf of SetOf is not supported")
        if isinstance(left, Observation):
            raise FormError(
                f"term {term.label}: SetOf describes the elements of {left.name}; declare it as "
                "Discrete, Real or Angle (the domain of one element)"
            )
        self.form.check(term)

    def given(self, term: TermInfo) -> Any | None:
        return self.form.given(term)

    def _elements(self, term: TermInfo, value: Any, where: str) -> np.ndarray:
        v = term.left[0]
        if isinstance(value, str | bytes) or np.ndim(value) != 1:
            raise DomainError(
                f"{v.name}{where}: a SetOf value must be a 1-D sequence of elements, got "
                f"{type(value).__name__} of shape {np.shape(value)}"
            )
        try:
            return np.asarray(v.encode_many(list(value)))
        except DomainError as exc:
            raise DomainError(f"{v.name}{where}: element {exc}") from None

    def _padded(self, sets: list[np.ndarray], term: TermInfo) -> tuple[np.ndarray, np.ndarray]:
        longest = max((len(s) for s in sets), default=0)
        if self.max_size is not None and longest > self.max_size:
            raise DomainError(
                f"{term.left[0].name}: a set of {longest} elements exceeds max_size={self.max_size}"
            )
        width = self.max_size or bucket(longest)
        dtype = np.int32 if isinstance(term.left[0], Discrete) else float
        values = np.zeros((len(sets), width), dtype=dtype)
        mask = np.zeros((len(sets), width), dtype=bool)
        for i, s in enumerate(sets):
            values[i, : len(s)] = s
            mask[i, : len(s)] = True
        return values, mask

    def encode_known(self, term: TermInfo, value: Any) -> Any:
        values, mask = self._padded([self._elements(term, value, "")], term)
        return {"values": values[0], "mask": mask[0]}

    def encode_known_many(self, term: TermInfo, values: Any) -> Any:
        sets = [self._elements(term, v, f" (row {i})") for i, v in enumerate(values)]
        padded, mask = self._padded(sets, term)
        return {"values": padded, "mask": mask}

    def encode_data(self, term: TermInfo, values: Any) -> list[np.ndarray]:
        return [self._elements(term, v, f" (row {i})") for i, v in enumerate(values)]

    def statistics(self, term: TermInfo, columns: dict[str, Any]) -> Any:
        sets = columns[term.left[0].name]
        lengths = np.array([len(s) for s in sets], dtype=np.int64)
        flat = {term.left[0].name: np.concatenate(sets) if sets else np.zeros(0)}
        for v in term.right:
            flat[v.name] = np.repeat(np.asarray(columns[v.name]), lengths)
        return self.form.statistics(term, flat)

    def merge(self, term: TermInfo, old: Any, new: Any) -> Any:
        return self.form.merge(term, old, new)

    def estimate(self, term: TermInfo, stats: Any) -> Any:
        return self.form.estimate(term, stats)

    def log_prob(
        self, theta: Any, term: TermInfo, values: Sequence[Any], layout: Layout
    ) -> jnp.ndarray:
        encoded = values[0]
        rest = tuple(values[1:])

        def one(x):
            lp = self.form.log_prob(theta, term, (x, *rest), layout)
            return jnp.broadcast_to(lp, layout.shape)

        per_element = jax.vmap(one)(encoded["values"])
        mask = encoded["mask"].reshape((-1,) + (1,) * len(layout.shape))
        return jnp.sum(jnp.where(mask, per_element, 0.0), axis=0)

    def supports_numpy(self, term: TermInfo) -> bool:
        # Continuous elements broadcast along a leading axis of elements; discrete ones
        # would index the inner table by an array, which only the traced path does.
        return (not isinstance(term.left[0], Discrete)) and self.form.supports_numpy(term)

    def log_prob_numpy(
        self, theta: Any, term: TermInfo, values: Sequence[Any], layout: Layout
    ) -> np.ndarray:
        encoded = values[0]
        x = np.asarray(encoded["values"]).reshape((-1,) + (1,) * len(layout.shape))
        lp = self.form.log_prob_numpy(theta, term, (x, *values[1:]), layout)
        per_element = np.broadcast_to(lp, (x.shape[0], *layout.shape))
        mask = np.asarray(encoded["mask"]).reshape(x.shape)
        return np.sum(np.where(mask, per_element, 0.0), axis=0)

    def describe(self) -> str:
        return f"SetOf({self.form.describe()})"
