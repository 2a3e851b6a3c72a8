"""Mixtures of Gaussians in angle space (thesis §4.3.1.3–4.3.1.4), as a parametric form."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from bayesprog.angles import angle_diff, mixture_logpdf
from bayesprog.errors import DataError, FormError
from bayesprog.forms.base import (
    Form,
    Layout,
    TermInfo,
    check_discrete,
    config_label,
    flat_config,
    single_left,
    take,
    take_numpy,
)
from bayesprog.variables import Angle

__all__ = ["AngleMixture"]


_LOG_SQRT_2PI = 0.5 * math.log(2.0 * math.pi)


def mixture_logpdf_numpy(x: Any, weights: Any, means: Any, sigmas: Any) -> np.ndarray:
    """:func:`bayesprog.angles.mixture_logpdf` in numpy: log Σ_k w_k η(σ_k)
    exp(−dist_AS(μ_k, x)² / 2σ_k²) (eq. 4.3, 4.5, 4.7), components on the last axis."""
    from scipy.special import erf

    x = np.asarray(x)[..., None]
    d = np.mod(x - means + np.pi, 2.0 * np.pi) - np.pi
    log_eta = -_LOG_SQRT_2PI - np.log(sigmas) - np.log(erf(np.pi / (math.sqrt(2.0) * sigmas)))
    with np.errstate(divide="ignore"):
        lp = np.log(weights) + (log_eta - 0.5 * (d / sigmas) ** 2)
    top = np.max(lp, axis=-1, keepdims=True)
    top = np.where(np.isfinite(top), top, 0.0)
    return np.log(np.sum(np.exp(lp - top), axis=-1)) + top[..., 0]


@dataclass(frozen=True, eq=False)
class AngleMixture(Form):
    """P(A | R) = P_MOG(A; θ(R)) = Σ_k w_k η(σ_k) exp(−dist_AS(μ_k, A)² / 2σ_k²) per radian
    (eq. 4.3, 4.5, 4.7), one mixture per configuration of the Discrete right-hand variables.

    Given: ``weights``, ``means`` (radians), ``sigmas`` (radians) of shape (value counts of
    the right-hand variables..., k).  Learned: EM in angle space (eq. 4.12–4.14), the
    algorithm of :func:`bayesprog.angles.fit_mixture` run by a fused kernel over each
    configuration's angles (:mod:`bayesprog.forms._angle_em`).  EM has
    no finite sufficient statistic, so the statistics are the angles themselves and
    :meth:`merge` refits on the union: ``update`` equals ``identify`` on all the data.
    """

    k: int = 1
    weights: Any = None
    means: Any = None
    sigmas: Any = None
    min_sigma: float = math.radians(0.5)
    max_iter: int = 200
    tol: float = 1e-8
    n_init: int = 1
    seed: int = 0

    def check(self, term: TermInfo) -> None:
        left = single_left(term, "AngleMixture")
        if not isinstance(left, Angle):
            raise FormError(
                f"term {term.label}: AngleMixture needs an Angle left variable, but {left.name} "
                f"is {type(left).__name__}"
            )
        check_discrete(term, term.right, "AngleMixture")
        if isinstance(self.k, bool) or not isinstance(self.k, int) or self.k < 1:
            raise FormError(f"term {term.label}: AngleMixture k must be an integer >= 1")
        given = [p is not None for p in (self.weights, self.means, self.sigmas)]
        if any(given) and not all(given):
            raise FormError(
                f"term {term.label}: give weights, means and sigmas together, or none to learn"
            )
        if all(given):
            self.given(term)

    def given(self, term: TermInfo) -> Any | None:
        if self.weights is None:
            return None
        shape = (*(v.size for v in term.right), self.k)
        out = {}
        for what in ("weights", "means", "sigmas"):
            try:
                arr = np.broadcast_to(np.asarray(getattr(self, what), dtype=float), shape)
            except (TypeError, ValueError):
                raise FormError(
                    f"term {term.label}: AngleMixture {what} must broadcast to shape {shape} "
                    "(right-hand value counts..., k)"
                ) from None
            if not np.all(np.isfinite(arr)):
                raise FormError(f"term {term.label}: AngleMixture {what} contains NaN or inf")
            out[what] = arr
        if np.any(out["sigmas"] <= 0) or np.any(out["weights"] < 0):
            raise FormError(f"term {term.label}: AngleMixture needs sigmas > 0 and weights >= 0")
        if np.any(np.abs(out["weights"].sum(axis=-1) - 1) > 1e-6):
            raise FormError(f"term {term.label}: AngleMixture weights must sum to 1 over k")
        return {w: jnp.asarray(a) for w, a in out.items()}

    def statistics(self, term: TermInfo, columns: dict[str, Any]) -> tuple[np.ndarray, ...]:
        x = np.asarray(columns[term.left[0].name], dtype=float)
        positions = tuple(range(1, len(term.variables)))
        flat, size, _ = flat_config(term, positions, columns, len(x))
        order = np.argsort(flat, kind="stable")
        counts = np.bincount(flat, minlength=size)
        return tuple(np.split(x[order], np.cumsum(counts)[:-1]))

    def merge(self, term: TermInfo, old: tuple, new: tuple) -> tuple:
        return tuple(np.concatenate([a, b]) for a, b in zip(old, new, strict=True))

    def estimate(self, term: TermInfo, stats: tuple) -> Any:
        counts = np.array([len(s) for s in stats])
        positions = tuple(range(1, len(term.variables)))
        if np.any(counts == 0):
            where = config_label(term, positions, int(np.flatnonzero(counts == 0)[0]))
            raise DataError(
                f"term {term.label}: no angles of {term.left[0].name} when {where}; its mixture "
                "cannot be learned (give it, or add data)"
            )
        few = np.flatnonzero(counts < self.k)
        if few.size:
            where = config_label(term, positions, int(few[0]))
            raise DataError(
                f"term {term.label}: {int(counts[few[0]])} angles of {term.left[0].name} when "
                f"{where}, fewer than the k={self.k} components of its mixture (give at least "
                f"{self.k}, or a smaller k)"
            )
        from bayesprog.forms._angle_em import fit_groups

        fit = fit_groups(
            list(stats), self.k, max_iter=self.max_iter, tol=self.tol,
            min_sigma=self.min_sigma, n_init=self.n_init, seed=self.seed,
        )
        shape = (*(v.size for v in term.right), self.k)
        return {
            "weights": jnp.asarray(fit.weights.reshape(shape)),
            "means": jnp.asarray(fit.means.reshape(shape)),
            "sigmas": jnp.asarray(fit.sigmas.reshape(shape)),
        }

    def _params(self, theta: Any, term: TermInfo, values: Sequence[Any], layout: Layout):
        positions = tuple(range(1, len(term.variables)))
        return [take(theta[w], positions, values, layout) for w in ("weights", "means", "sigmas")]

    def log_prob(
        self, theta: Any, term: TermInfo, values: Sequence[Any], layout: Layout
    ) -> jnp.ndarray:
        w, mu, sigma = self._params(theta, term, values, layout)
        return mixture_logpdf(values[0], w, mu, sigma)

    def supports_numpy(self, term: TermInfo) -> bool:
        return True

    def log_prob_numpy(
        self, theta: Any, term: TermInfo, values: Sequence[Any], layout: Layout
    ) -> np.ndarray:
        positions = tuple(range(1, len(term.variables)))
        w, mu, sigma = (take_numpy(theta[n], positions, values, layout)
                        for n in ("weights", "means", "sigmas"))
        return mixture_logpdf_numpy(values[0], w, mu, sigma)

    def sample(self, theta: Any, term: TermInfo, u: Any, values: Sequence[Any]) -> Any:
        layout = Layout((False,) * len(values), ())
        w, mu, sigma = self._params(theta, term, values, layout)
        c = jnp.minimum(jnp.sum(jnp.cumsum(w) < u[0]), self.k - 1)
        # The distance to the mean is a normal truncated to (-π, π) (eq. 4.5): invert its CDF
        # restricted to that window.
        s = sigma[c]
        lo = jax.scipy.stats.norm.cdf(-jnp.pi / s)
        d = s * jax.scipy.stats.norm.ppf(lo + u[1] * (1.0 - 2.0 * lo))
        return angle_diff(0.0, mu[c] + d)

    def describe(self) -> str:
        state = "learned" if self.weights is None else "given"
        return f"AngleMixture(k={self.k}, {state})"
