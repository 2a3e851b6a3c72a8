"""The conditional normal distribution of a Real variable (ProBT's CondGaussian)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from bayesprog.errors import DataError, FormError
from bayesprog.forms.base import (
    Form,
    Layout,
    TermInfo,
    config_label,
    flat_config,
    single_left,
    take,
    take_numpy,
)
from bayesprog.variables import Discrete, Real

__all__ = ["Gaussian", "gaussian_logpdf"]

_LOG_SQRT_2PI = 0.5 * math.log(2.0 * math.pi)


def gaussian_logpdf(x: jax.Array, mean: jax.Array, std: jax.Array) -> jax.Array:
    """log N(x; mean, std²), per unit of x."""
    z = (x - mean) / std
    return -0.5 * z * z - jnp.log(std) - _LOG_SQRT_2PI


def _frozen(a: np.ndarray) -> np.ndarray:
    """Parameters are never mutated: read-only numpy arrays (JAX takes them as they are)."""
    a = np.asarray(a, dtype=float)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class Gaussian(Form):
    """P(L | R) = N(L; μ(R), σ(R)²) for one Real left variable.

    ``mean``/``std`` are either arrays indexed by the values of the Discrete right-hand
    variables (shape: their value counts in term order; a scalar broadcasts), callables
    of the right-hand values (a Discrete one as its value index, a Real one as its value),
    or both None: learned per Discrete right-hand configuration as in thesis eq. 5.23–5.24,
    μ = Σ O / n and σ² = Σ O² / n − μ² (kept as count, mean and sum of squared deviations
    so that :meth:`merge` is exact incremental learning).  A learned σ is floored at
    ``min_std``; a configuration without data is refused.
    """

    mean: Any = None
    std: Any = None
    min_std: float = 0.0

    def check(self, term: TermInfo) -> None:
        left = single_left(term, "Gaussian")
        if not isinstance(left, Real):
            raise FormError(
                f"term {term.label}: Gaussian needs a Real left variable, but {left.name} is "
                f"{type(left).__name__}" + (" (use AngleMixture for angles)"
                                            if type(left).__name__ == "Angle" else "")
            )
        if (self.mean is None) != (self.std is None):
            raise FormError(f"term {term.label}: give both mean and std, or neither to learn them")
        callables = callable(self.mean) or callable(self.std)
        if not callables:
            for v in term.right:
                if not isinstance(v, Discrete):
                    raise FormError(
                        f"term {term.label}: a Gaussian indexed by its right-hand variables needs "
                        f"them Discrete, but {v.name} is {type(v).__name__}; give mean/std as "
                        "functions of it"
                    )
        if self.mean is not None:
            self._checked("mean", self.mean, term)
            self._checked("std", self.std, term)

    def _checked(self, what: str, value: Any, term: TermInfo) -> Any:
        if callable(value):
            return value
        shape = tuple(term.variables[p].size for p in term.discrete_right())
        try:
            arr = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            raise FormError(f"term {term.label}: Gaussian {what} is not numeric") from None
        if arr.shape != () and arr.shape != shape:
            raise FormError(
                f"term {term.label}: Gaussian {what} has shape {arr.shape}, expected {shape} "
                "(the value counts of the Discrete right-hand variables) or a scalar"
            )
        if not np.all(np.isfinite(arr)):
            raise FormError(f"term {term.label}: Gaussian {what} contains NaN or inf")
        if what == "std" and np.any(arr <= 0):
            raise FormError(f"term {term.label}: Gaussian std must be > 0")
        return _frozen(np.array(np.broadcast_to(arr, shape)))

    def given(self, term: TermInfo) -> Any | None:
        if self.mean is None:
            return None
        theta = {}
        for what, value in (("mean", self.mean), ("std", self.std)):
            if not callable(value):
                theta[what] = self._checked(what, value, term)
        return theta

    def statistics(self, term: TermInfo, columns: dict[str, Any]) -> dict[str, np.ndarray]:
        x = np.asarray(columns[term.left[0].name], dtype=float)
        positions = term.discrete_right()
        if not positions:  # one configuration: plain sums, no grouping
            n = float(x.size)
            mean = float(np.sum(x)) / n if x.size else 0.0
            d = x - mean
            m2 = float(np.sum(d * d))
            return {"n": np.asarray(n), "mean": np.asarray(mean), "m2": np.asarray(m2)}
        flat, size, shape = flat_config(term, positions, columns, len(x))
        n = np.bincount(flat, minlength=size).astype(float)
        total = np.bincount(flat, weights=x, minlength=size)
        mean = np.divide(total, n, out=np.zeros(size), where=n > 0)
        m2 = np.bincount(flat, weights=(x - mean[flat]) ** 2, minlength=size)
        return {"n": n.reshape(shape), "mean": mean.reshape(shape), "m2": m2.reshape(shape)}

    def merge(self, term: TermInfo, old: dict, new: dict) -> dict:
        # Chan et al.'s pairwise update of (n, mean, M2): exact for any split of the data.
        n = old["n"] + new["n"]
        safe = np.where(n > 0, n, 1.0)
        delta = new["mean"] - old["mean"]
        mean = old["mean"] + delta * new["n"] / safe
        m2 = old["m2"] + new["m2"] + delta**2 * old["n"] * new["n"] / safe
        return {"n": n, "mean": np.where(n > 0, mean, 0.0), "m2": m2}

    def estimate(self, term: TermInfo, stats: dict) -> Any:
        n = stats["n"].reshape(-1)
        positions = term.discrete_right()
        if np.any(n == 0):
            where = config_label(term, positions, int(np.flatnonzero(n == 0)[0]))
            raise DataError(
                f"term {term.label}: no data for {term.left[0].name} when {where}; the mean and "
                "std there cannot be learned (give them, or add data)"
            )
        std = np.sqrt(stats["m2"].reshape(-1) / n)
        if self.min_std <= 0 and np.any(std == 0):
            where = config_label(term, positions, int(np.flatnonzero(std == 0)[0]))
            raise DataError(
                f"term {term.label}: {term.left[0].name} has zero spread when {where} (fewer than "
                "two distinct values); give min_std > 0"
            )
        std = np.maximum(std, self.min_std).reshape(np.shape(stats["n"]))
        return {"mean": _frozen(np.array(stats["mean"], dtype=float)), "std": _frozen(std)}

    def _params(self, theta: Any, term: TermInfo, values: Sequence[Any], layout: Layout):
        out = []
        for what, value in (("mean", self.mean), ("std", self.std)):
            if callable(value):
                out.append(value(*values[len(term.left):]))
            else:
                out.append(take(theta[what], term.discrete_right(), values, layout))
        return out

    def log_prob(
        self, theta: Any, term: TermInfo, values: Sequence[Any], layout: Layout
    ) -> jnp.ndarray:
        mean, std = self._params(theta, term, values, layout)
        return gaussian_logpdf(values[0], mean, std)

    def supports_numpy(self, term: TermInfo) -> bool:
        return not (callable(self.mean) or callable(self.std))

    def log_prob_numpy(
        self, theta: Any, term: TermInfo, values: Sequence[Any], layout: Layout
    ) -> np.ndarray:
        positions = term.discrete_right()
        mean = take_numpy(theta["mean"], positions, values, layout)
        std = take_numpy(theta["std"], positions, values, layout)
        z = (values[0] - mean) / std
        return -0.5 * z * z - np.log(std) - _LOG_SQRT_2PI

    def sample(self, theta: Any, term: TermInfo, u: Any, values: Sequence[Any]) -> Any:
        layout = Layout((False,) * len(values), ())
        mean, std = self._params(theta, term, values, layout)
        return mean + std * jax.scipy.special.ndtri(u[0])

    def describe(self) -> str:
        if self.mean is None:
            return "Gaussian(learned)"
        return "Gaussian"
