"""The uniform distribution over the values (or the interval) of the left variables."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import jax.numpy as jnp
import numpy as np

from bayesprog.errors import FormError
from bayesprog.forms.base import Form, Layout, TermInfo
from bayesprog.variables import Angle, Discrete, Real

__all__ = ["Uniform"]


@dataclass(frozen=True)
class Uniform(Form):
    """P(L | R) = 1 / |L| whatever R: 1/n for a Discrete variable, 1/(2π) per radian for an
    Angle, 1/(high − low) per unit on [low, high] for a Real (default: the span of its grid
    cells), 0 outside."""

    low: float | None = None
    high: float | None = None

    def check(self, term: TermInfo) -> None:
        for v in term.left:
            if isinstance(v, Real):
                low, high = self._bounds(v, term)
                if not (math.isfinite(low) and math.isfinite(high) and high > low):
                    raise FormError(f"term {term.label}: Uniform on {v.name} needs low < high")
            elif not isinstance(v, Discrete | Angle):
                raise FormError(
                    f"term {term.label}: Uniform cannot describe {type(v).__name__} {v.name}"
                )
        if (self.low is not None or self.high is not None) and not any(
            isinstance(v, Real) for v in term.left
        ):
            raise FormError(f"term {term.label}: Uniform low/high only apply to a Real variable")

    def _bounds(self, v: Real, term: TermInfo) -> tuple[float, float]:
        if self.low is not None and self.high is not None:
            return float(self.low), float(self.high)
        if v.grid is None:
            raise FormError(
                f"term {term.label}: Uniform on Real {v.name} needs low and high, or a grid"
            )
        g = np.asarray(v.grid)
        widths = np.exp(v.log_cell_widths())
        return float(g[0] - widths[0] / 2), float(g[-1] + widths[-1] / 2)

    def log_prob(
        self, theta: Any, term: TermInfo, values: Sequence[Any], layout: Layout
    ) -> jnp.ndarray:
        return self._log_density(term, values, jnp)

    def _log_density(self, term: TermInfo, values: Sequence[Any], xp: Any) -> Any:
        """log P(values) with ``xp`` (jax.numpy or numpy) for the bounds test."""
        total = xp.zeros(())
        for v, x in zip(term.left, values, strict=False):
            if isinstance(v, Discrete):
                total = total - math.log(v.size)
            elif isinstance(v, Angle):
                total = total - math.log(2 * math.pi)
            else:
                low, high = self._bounds(v, term)
                inside = (x >= low) & (x <= high)
                total = total + xp.where(inside, -math.log(high - low), -xp.inf)
        return total

    def supports_numpy(self, term: TermInfo) -> bool:
        return True

    def log_spread(self, theta: Any, term: TermInfo) -> float:
        return 0.0  # a constant, or −inf outside [low, high]

    def log_prob_numpy(
        self, theta: Any, term: TermInfo, values: Sequence[Any], layout: Layout
    ) -> np.ndarray:
        return self._log_density(term, values, np)

    def sample(self, theta: Any, term: TermInfo, u: Any, values: Sequence[Any]) -> Any:
        v = term.left[0]
        low, high = (-math.pi, math.pi) if isinstance(v, Angle) else self._bounds(v, term)
        return low + u[0] * (high - low)

    def describe(self) -> str:
        if self.low is not None:
            return f"Uniform[{self.low:g}, {self.high:g}]"
        return "Uniform"
