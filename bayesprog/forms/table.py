"""Probability tables over Discrete variables, given or learned with a Lidstone prior."""

from __future__ import annotations

import math
import weakref
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import jax.numpy as jnp
import numpy as np

from bayesprog.errors import DataError, FormError
from bayesprog.forms.base import (
    Form,
    Layout,
    TermInfo,
    check_discrete,
    config_label,
    flat_config,
    take,
    take_numpy,
)

__all__ = ["Table"]

# Given tables (BIF files, hand-written specs) are rounded: accept rows that sum to one
# within this, and use them unchanged so answers match other engines exactly.
SUM_TOLERANCE = 1e-6


def _frozen(a: np.ndarray) -> np.ndarray:
    """Parameters are never mutated: a read-only numpy array (JAX takes it as it is), whose
    spread is computed now, with the table, rather than by the first question."""
    a.setflags(write=False)
    _spread_of(a)
    return a


# The spread (max − min of the finite entries) of each log-probability table made here,
# by id, dropped with the array.
_SPREADS: dict[int, float] = {}


def _spread_of(lp: np.ndarray) -> float:
    key = id(lp)
    spread = _SPREADS.get(key)
    if spread is None:
        finite = lp[np.isfinite(lp)]
        spread = float(finite.max() - finite.min()) if finite.size else 0.0
        if not lp.flags.writeable:  # only tables that cannot change are remembered
            _SPREADS[key] = spread
            weakref.finalize(lp, _SPREADS.pop, key, None)
    return spread


@dataclass(frozen=True, eq=False)
class Table(Form):
    """P(L | R) as a table with axes (left variables..., right variables...), in term order.

    Parameters are ``{"log_probs": array}`` (numpy, read-only; the compiled question moves
    them to the device once).  Given: ``probs`` sums to one over the left axes for every
    right-hand configuration.
    Learned (``probs=None``): the posterior mean under a symmetric Dirichlet(α) prior,
    P(l | r) = (n(l, r) + α) / (n(r) + α |L|) (Laplace for α = 1, Lidstone otherwise); a
    right-hand configuration without data falls back to the uniform distribution when
    α > 0 and is refused (DataError) when α = 0.
    """

    probs: Any = None
    alpha: float = 1.0

    def check(self, term: TermInfo) -> None:
        check_discrete(term, term.variables, "Table")
        if not (isinstance(self.alpha, int | float) and math.isfinite(self.alpha)
                and self.alpha >= 0):
            raise FormError(f"term {term.label}: Table alpha must be a finite number >= 0")
        if self.probs is not None:
            self._checked_probs(term)

    def _checked_probs(self, term: TermInfo) -> np.ndarray:
        shape = tuple(v.size for v in term.variables)
        try:
            p = np.asarray(self.probs, dtype=float)
        except (TypeError, ValueError):
            raise FormError(f"term {term.label}: Table probs are not numeric") from None
        if p.shape != shape:
            names = ", ".join(f"{v.name}:{v.size}" for v in term.variables)
            raise FormError(
                f"term {term.label}: Table probs have shape {p.shape}, expected {shape} "
                f"(axes {names})"
            )
        if not np.all(np.isfinite(p)) or np.any(p < 0):
            raise FormError(f"term {term.label}: Table probs must be finite and >= 0")
        n_left = len(term.left)
        sums = p.reshape(int(np.prod(shape[:n_left])), -1).sum(axis=0)
        bad = np.flatnonzero(np.abs(sums - 1.0) > SUM_TOLERANCE)
        if bad.size:
            where = config_label(term, range(n_left, len(shape)), int(bad[0]))
            raise FormError(
                f"term {term.label}: Table probs sum to {sums[bad[0]]:.9g}, not 1, over the "
                f"left variables for {where}"
            )
        return p

    def given(self, term: TermInfo) -> Any | None:
        if self.probs is None:
            return None
        with np.errstate(divide="ignore"):
            return {"log_probs": _frozen(np.log(self._checked_probs(term)))}

    def statistics(self, term: TermInfo, columns: dict[str, Any]) -> np.ndarray:
        positions = range(len(term.variables))
        rows = len(columns[term.left[0].name])
        flat, size, shape = flat_config(term, positions, columns, rows)
        return np.bincount(flat, minlength=size).astype(float).reshape(shape)

    def merge(self, term: TermInfo, old: np.ndarray, new: np.ndarray) -> np.ndarray:
        return old + new

    def estimate(self, term: TermInfo, stats: np.ndarray) -> Any:
        n_left = len(term.left)
        left_size = int(np.prod(stats.shape[:n_left]))
        counts = stats.reshape(left_size, -1)
        totals = counts.sum(axis=0)
        if self.alpha == 0 and np.any(totals == 0):
            missing = int(np.flatnonzero(totals == 0)[0])
            where = config_label(term, range(n_left, len(term.variables)), missing)
            raise DataError(
                f"term {term.label}: no data for {where} and alpha=0; give alpha > 0 to fall "
                "back to the uniform distribution there"
            )
        probs = (counts + self.alpha) / (totals + self.alpha * left_size)
        with np.errstate(divide="ignore"):
            return {"log_probs": _frozen(np.log(probs.reshape(stats.shape)))}

    def log_prob(
        self, theta: Any, term: TermInfo, values: Sequence[Any], layout: Layout
    ) -> jnp.ndarray:
        return take(theta["log_probs"], range(len(values)), values, layout)

    def supports_numpy(self, term: TermInfo) -> bool:
        return True

    def log_spread(self, theta: Any, term: TermInfo) -> float:
        return _spread_of(np.asarray(theta["log_probs"]))

    def log_prob_numpy(
        self, theta: Any, term: TermInfo, values: Sequence[Any], layout: Layout
    ) -> np.ndarray:
        return take_numpy(theta["log_probs"], range(len(values)), values, layout)

    def describe(self) -> str:
        return "Table" if self.probs is not None else f"Table(learned, alpha={self.alpha:g})"
